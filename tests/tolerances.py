"""Every tolerance the tests use, with why it is that number.

Errors are mean absolute differences in 8-bit sRGB gray levels inside the
object mask (what a viewer of an 8-bit frame sees), unless named otherwise.
"""

# A light exactly at a dataset position must reproduce that image: float32
# accumulation of one weight-1 image; relative error of a few float32 ulps.
EXACT_REL = 1e-5

# float16 store against float32: half has an 11-bit significand (rel. 4.9e-4).
F16_REL = 1e-3

# Analytic sphere + wall, 5-degree sampling, light between samples at the
# light radius: interpolation error of a smooth cosine lobe sampled every
# 5 degrees (measured 1.2-1.4 levels); bound with margin for other midpoints.
ANALYTIC_BETWEEN_5DEG = 2.0

# Same, near light at 1/3 of the light radius, depth method, on the sphere
# (the wall's cast-shadow edge is a discontinuity: excluded here).  Measured
# 2.8 to 5.1 over the three test lights at 5 degrees (the light is 0.05 m from
# the sphere: directions from P spread over ~100 degrees of the light sphere);
# halving the step must cut it by at least CONVERGENCE_FACTOR: the terminator
# (the kink of max(0, n.l)) and the highlight make the convergence first
# order overall (measured 2.0 to 3.5 from 10 to 5 degrees), so 1.6.
ANALYTIC_NEAR_5DEG_SPHERE = 6.5
CONVERGENCE_FACTOR = 1.6

# Physically based sample (12-degree sampling, 48 spp dataset, 128 spp truth,
# a block of 4 missing lights): measured per method (between: nearest 7.9-11.4,
# barycentric 4.2-5.4, depth 4.2-5.3; near at R/3: depth 19.3-27.0 against
# barycentric 60-69 (a near light lights the floor beside the object unlike any
# dataset light, and that interreflection is not in the dataset); directional
# 8.8; area 9.4).  Bounds sit ~30% above the worst measurement so that a
# regenerated sample (new noise) passes and a broken method does not.
SAMPLE_BETWEEN = {"nearest": 15.0, "barycentric": 7.0, "depth": 7.0}
# The environment truth (a fisheye probe of a sky and two lobes; Mitsuba's
# envmap of the same field): 11.6 levels, its mean colour in the mask within
# 5.5% per channel (11% of the map's energy lies outside the sampled region
# and is projected onto its edge; the dataset's lights are at 0.6 m, the map
# at infinity).  A wrong probe orientation or solid angle moves the mean by
# far more than 10%.
SAMPLE_ENVIRONMENT = 15.0
SAMPLE_ENVIRONMENT_MEAN = 0.10
SAMPLE_NEAR = 35.0
SAMPLE_NEAR_GAIN = 2.0   # depth at least this much better than barycentric (measured 2.3-3.2)
SAMPLE_DIRECTIONAL = 11.5
SAMPLE_AREA = 12.5
# the camera of the renderer against the dataset's K (issue: better than 0.5 px)
CAMERA_PX = 0.5

# Golden composite frames (8-bit levels): the pipeline is deterministic, so
# differences come only from float summation order across numba/numpy builds
# (a level at a rounding boundary): threshold 1, 0.1% may exceed it, none by
# more than 3.
GOLDEN = {"threshold": 1, "fail_fraction": 0.001, "hard": 3,
          # composite against Mitsuba's render of the scene with the object, barycentric,
          # 12-degree sample (measured when the golden frames were made), mean 8-bit levels
          "truth_object": 12.0, "truth_active": 6.0,
          # mask computed from the two datasets against the renderer's mask (intersection over
          # union; measured 0.955: the silhouette's antialiased edge pixels are where they differ)
          "computed_mask_iou": 0.9}

# Light detection on synthetic probes (640x640, Gaussian lobes of 0.8 deg, noise
# 0.002): measured mean 0.007 deg, max 0.009 deg (the targets are 0.5
# and 1.5 with the true calibration: we hold those); relative intensity within
# 7% (target 10%); clipped lights estimated from their glow.
PROBE = {"mean_deg": 0.5, "max_deg": 1.5, "rel_intensity": 0.10, "rel_intensity_saturated": 0.20}

# Lens calibration from 18 synthetic 480x480 board views (about a third are lost
# where the fisheye bends the board too much): the recovered model against the
# true one, within 60 degrees of the axis (where the boards were): measured mean
# 0.15, max 0.23 degrees; beyond 80 degrees the fit extrapolates (mean 0.85).
# Orientation from three lights: a detection error of ~0.01 degree.
CALIB = {"mean_deg_60": 0.3, "max_deg_60": 0.5, "orientation_deg": 0.1}


# ---------------------------------------------------------------------------------------------------
# Moved here from the tests (issue #19): each names what it bounds.  "ulps" are float32 units in the
# last place (relative 6e-8); a relative bound of 1e-5 covers the rounding of sums over a few hundred
# float32 terms taken in another order.
# ---------------------------------------------------------------------------------------------------

# --- shadow ratio (tests/test_shadow.py) ---
# far above the noise the regularised ratio is the plain ratio a / b: one float32 division
SHADOW_RATIO_REL = 1e-6
# two images of pure noise (sigma 0.01, 40,000 pixels): the regularised ratio's median stays within
# 0.05 of 1 and its 99th percentile below 1.3 (a plain ratio's Cauchy-like tail reaches far beyond)
SHADOW_NOISE_MEDIAN = 0.05
SHADOW_NOISE_P99 = 1.3
# estimate_noise on 3 x 100 x 100 x 3 samples of sigma 0.02 over a smooth ramp: the estimator's
# sampling error and the ramp's leakage stay within 10% of sigma
NOISE_ESTIMATE_ABS = 0.002

# --- compositing (tests/test_composite.py, tests/backend/test_torch.py) ---
# the fused kernel (and the torch composite) against the reference composite: the same formula in
# another float order, so a value at a rounding boundary lands one 8-bit level off: no pixel more
# than 1 level, under 1% of the pixels off at all
COMPOSITE_LEVELS = 1
COMPOSITE_FRACTION = 0.01
# the background's lights in another order: the superposition sums them in another order, which moves
# a level at a rounding boundary by one
BACKGROUND_ORDER_LEVELS = 1

# --- colour (tests/test_colour.py) ---
# IEC 61966-2-1's value of 0.5 encoded (0.21404) is given to 5 digits
SRGB_REFERENCE_ABS = 1e-4
# the linear segment: x / 12.92 in float32 at 0.04 (a few ulps of 3e-3)
SRGB_LINEAR_SEGMENT_ABS = 1e-7
# encode then decode, 0..4 in float32: pow() in both directions, a few ulps relative (atol near 0)
SRGB_ROUND_TRIP_REL = 1e-5
SRGB_ROUND_TRIP_ABS = 1e-7

# --- image files (tests/io/test_images.py, tests/test_cli.py) ---
# per format, write then read of values in [0, 1): EXR is written as half (11-bit significand,
# 4.9e-4 relative), TIFF as float32 (exact but for the format's conversion), PNG as 8-bit sRGB (half
# a code value, compared encoded), Radiance HDR as RGBE (8-bit mantissa with a shared exponent: ~0.4%,
# 1e-2 with margin)
IMAGE_ROUND_TRIP = {".exr": 1e-3, ".tif": 1e-7, ".png": 0.5 / 255, ".hdr": 1e-2}
# the sRGB encode of a decoded 8-bit value lands within float32 rounding of its code
ENCODED_ROUNDING = 1e-6
# `vidcomp relight` output files against the dataset image: EXR is half, TIFF float (see above)
CLI_OUTPUT_REL = 1e-3

# --- relighting against analytic truth and its invariants (tests/relight/test_methods.py) ---
# a point light at 1e4 m against the directional light: the rays from points 0.15 m apart differ by
# 1.5e-5 rad, so a shadow edge interpolated over a 5-degree triangle moves by up to ~1e-3 of the range
FAR_POINT_AS_DIRECTIONAL_REL = 1e-3
# linearity and superposition (sum of two lights, twice the intensity, one channel of an RGB light):
# the same float32 weighted sums in another grouping
SUPERPOSITION_REL = 1e-5
SUPERPOSITION_ABS = 1e-7
# the depth method near the light (1/3 of the light radius) must beat barycentric by this factor on
# the analytic sphere (the fixed-distance methods ignore the parallax of a near light)
ANALYTIC_NEAR_DEPTH_GAIN = 5
# auto, under a light at 1/3 of the light radius, must see barycentric's error above 1 gray level
# (its default tolerance), so that it moves to depth
AUTO_NEAR_BARYCENTRIC_LEVELS = 1.0
# a point light at 1e6 m (intensity 1e12) against the directional light of the same irradiance:
# direction differences of 1e-7 rad and float32 rounding of the 1e12 scale
VERY_FAR_REL = 1e-3
VERY_FAR_ABS = 1e-6
# pixels without depth use the fixed-distance (barycentric) weights: the same images and weights
# through the depth kernel's own sums
NO_DEPTH_FALLBACK_REL = 1e-5
NO_DEPTH_FALLBACK_ABS = 1e-7

# --- kernels (tests/relight/kernels/) and the torch backend ---
# pixels whose ray meets a shared edge (or vertex) may name the triangle across it (with the same
# weights): at most 0.1% of the pixels may name other corners
EDGE_TIE_FRACTION = 0.999
# depth weights of the same points in another layout / thread count: the walk restarts at each
# segment and reaches the same triangle by another path: float32 rounding of the barycentric solve
# (absolute: relative to the largest weight)
DEPTH_WEIGHTS_REL = 1e-6
DEPTH_WEIGHTS_ABS = 1e-7
# the weights' sums (the light's total weight at the pixel), including the pixels that name the
# neighbouring triangle
DEPTH_WEIGHT_SUM_REL = 1e-5
# the device's weights (every triangle tested at once, float32) against the CPU kernel's walk
DEVICE_WEIGHTS_REL = 1e-5
DEVICE_WEIGHTS_ABS = 1e-6
# torch against numpy: float32 sums of the same float16 images in another order: relative 1e-5;
# at most one 8-bit level
TORCH_REL = 1e-4

# --- property-based checks (tests/relight/test_properties.py) ---
# scaling a light by any intensity in [0, 1e6]: float32 rounding of the scaled sum; the absolute part
# only admits denormal results (intensities near 0)
PROPERTY_SCALE_REL = 1e-5
PROPERTY_SCALE_ABS = 1e-30
# a light at a dataset position reproduces its image (48x36 dataset, values up to ~1): the weight is
# 1 to rounding (the light is located on the triangulated sphere in float64, the weight in float32)
DATASET_POSITION_REL = 1e-5
DATASET_POSITION_ABS = 1e-6
# a light stepped 2e-6 radii across a triangle edge: the image may change by the step's share of the
# two vertices' images (1e-6 of them), bounded at 1e-3 of their peak for rounding at the edge
EDGE_CONTINUITY_REL = 1e-3

# --- triangulation (tests/relight/test_triangulation.py) ---
# the sampled region (cell centres 5..85 degrees in azimuth and elevation on 10-degree cells) covers a
# bit less than a quarter of the sphere: the fraction of random directions located inside it
QUARTER_COVERAGE = (0.18, 0.25)
# a direction 15 degrees below the lowest row projects onto that row's edge (elevation 5 degrees):
# the great-circle arc between two vertices sags below their elevation by a fraction of a degree
PROJECTION_ELEVATION_DEG = 0.5
# the projection against a brute-force nearest boundary point: the brute force samples each 5-10
# degree arc every ~0.002 degrees, so it is within 1e-4 rad of the true nearest point
NEAREST_BOUNDARY_RAD = 1e-4
# a facet hit counts as inside when its barycentric weights are >= -1e-9: float64 rounding of the
# solve for a point on an edge
FACET_INSIDE_ABS = 1e-9

# --- environment lighting (tests/relight/test_environment.py) ---
# a spot of 0.8 degrees in the map against the directional light: the lobe and the block reduction
# (5-degree blocks) blur the direction within a 10-degree triangle: mean error under 2% of the mean
ENVIRONMENT_SPOT_REL = 0.02
# the map's lights plus a directional light against the sum of the two pictures: the environment's
# many lights are summed in another grouping
ENVIRONMENT_SUM_REL = 1e-4
ENVIRONMENT_SUM_ABS = 1e-6

# --- datasets (tests/dataset/) ---
# the sphere fitted through positions on a sphere of 0.6 m (float64 least squares; positions written
# by json from float64)
SPHERE_FIT_M = 1e-6
# the float16 store's absolute floor (for values near 0, where F16_REL gives nothing)
F16_ABS = 1e-6
# PCA with all but one component (N - 1 of N) reproduces an image: the dropped component carries the
# rounding of the mean's removal only; 1e-4 of the peak for float32 accumulation over the pixels
PCA_ALL_COMPONENTS_REL = 1e-4
# superposition in PCA space against the sum of the reconstructed images: float32 sums in another order
PCA_SUPERPOSITION_REL = 1e-4
PCA_SUPERPOSITION_ABS = 1e-6
# the sample relit from a 64-component PCA against the full dataset (gray levels)
PCA_64_LEVELS = 1.0
# an 8-bit code is the nearest in linear light: its error is at most half the gap to the neighbouring
# codes, plus float32 rounding of the scale (relative to the scale)
STACK8_NEAREST_SLACK = 1e-6
# the kernels on a Stack8 against the kernels on its decoded floats: the same values, decoded inside the
# kernel (superposition) or gathered per pixel (depth kernel: its own summation order)
STACK8_SUPERPOSE_REL = 1e-6
STACK8_SUPERPOSE_ABS = 1e-7
STACK8_DEPTH_REL = 1e-5
STACK8_DEPTH_ABS = 1e-6
# PCA of a Stack8 against PCA of its decoded values (same values, chunked float32 covariance)
STACK8_PCA_REL = 1e-5
STACK8_PCA_ABS = 1e-6
# the 8-bit store is a quarter of the float32 source: 3.9 leaves room for the .npy header and manifest
STORE8_SIZE_RATIO = 3.9
# each image is off by at most half a code of its own scale (its peak), i.e. 0.45% of the peak at the
# top code and less below it; a relit pixel is a weighted mean of such values, so under 1 gray level
# on average
STORE8_LEVELS = 1.0
# the background dataset's light positions against the object dataset's (spec 2: matched within 1 mm)
BACKGROUND_POSITION_M = 1e-3

# --- the sample's auto method (tests/test_samples.py) ---
# per truth case, the tolerance (gray levels) auto is given and must hold on every pixel against the
# depth method; the first three overshot (by up to 3%) before auto kept its estimate 3 standard errors
# below the tolerance
AUTO_CASE_LEVELS = {"area": 5.0, "between_1": 10.0, "directional": 20.0, "between_0": 1.0, "near_0": 3.0}

# --- probe (tests/probe/) ---
# composite from synthetic probe frames against composite from the true lights (mean 8-bit levels over
# all pixels and frames): detection errors of ~0.01 degree and 7% in intensity
PROBE_COMPOSITE_LEVELS = 1.0
# the shipped probe video: measured 1.0 gray level (mean over all pixels and frames): the clipped key
# light's glow fit is 3-15% low
PROBE_SAMPLE_LEVELS = 3.0
# A light hidden for one frame is held at its constant-velocity prediction: for a light moving 1.4
# degrees a frame on a straight line, the prediction is off by the path's curvature on the sphere and the
# velocity's estimate from two detections (each ~0.01 degree): well under the 1.4 degrees a hold at the
# last position would be off.
TRACK_HOLD_DEG = 0.3
# fisheye / omnidir project then unproject, 0..94 degrees: float64 round trip of the polynomial's
# inverse (solved iteratively by OpenCV to ~1e-8 rad)
LENS_ROUND_TRIP_DEG = 1e-6
# the principal point unprojects to the axis: float64 rounding only
LENS_CENTRE_ABS = 1e-12
# omnidir at 99 degrees (a 200-degree field): float64 round trip of the unified model
LENS_OMNIDIR_ABS = 1e-9
# the rotation fitted to five exact direction pairs (Kabsch, float64): rounding of the SVD
ROTATION_FIT_ABS = 1e-9
ROTATION_RESIDUAL = 1e-6

# 16-bit PNG round trip of a linear value: half a code in 65535, relative to the brightest value
# (the unit-light image is the stored one divided by an intensity of 0.8 to 1.6: up to 1.25 codes).
IMPORT_16BIT_REL = 2.0 / 65535

# rbf against barycentric.  A made capture with noise (sigma 2 % of full scale) relit between its
# light rings: rbf averages 9 noisy neighbours where barycentric reads 3 (measured 0.0084 against
# 0.0093 mean absolute error, 1.11x): rbf must be at least 5 % better.
RBF_NOISE_GAIN = 1.05
# The DiLiGenT ball, every 4th light held out (bench/real.py): measured 2.29 against 3.85 levels
# (1.68x; 13 of the 24 lights lie past the sampled region's edge, where barycentric projects and
# rbf extrapolates one spacing): rbf must be at least 1.4x better.
RBF_REAL_GAIN = 1.4
# Clipped samples left out against kept, on the made capture's pixels near clipped samples: measured
# 0.00212 against 0.00232 (a Lambertian sphere's clipped tops are only just above the clip level; on
# the ball, 2.29 against 2.52 levels): leaving them out must not be worse.
RBF_CLIPPED_GAIN = 1.0

# The independently rendered probes (../shared/data/probes; bench/probes.md).  Per frame, from the PNG
# frames: moving_fisheye 0.009 mean / 0.035 max degrees, pairs_omnidir 0.042 / 0.073; tracked the same
# (directions are each frame's own).  Bounds: twice the measured mean, 0.1 degree for the max.
PROBE_INDEPENDENT_MEAN_DEG = {"moving_fisheye": 0.02, "pairs_omnidir": 0.085}
PROBE_INDEPENDENT_MAX_DEG = 0.1
# Their pair-ratio error (each light's detected / true intensity ratio to the frame's brightest, minus 1),
# clipped lights tied to unclipped ones by their glows: measured 0.032 on both, 0.062 and 0.036 with each
# light's glow taken for a point's (the data's lights are disks 1 degree in radius).  Bound 0.05, the
# target of the glow fit on independent PSFs.
PROBE_INDEPENDENT_RATIO = 0.05
# Round sources 1.5 degrees in radius at 10, 45 and 80 degrees from a fisheye's axis (test_detect.py):
# the clipped light at 80 degrees against the one at 10 measured 0.005 off with the footprints fitted,
# 0.036 with each glow a point's (bound 0.02); the dim unclipped one 0.027 and 0.036 (bound 0.05).
PROBE_ROUND_SOURCES = {"edge": 0.02, "dim": 0.05}

# Depth from two light surfaces (vidcomp depth), analytic sphere before a wall: outer lights every
# 9 degrees at 0.6 m, inner every 15 degrees at 0.35 m, exact images.  The depth signal is weak
# (the log ratio of prediction to image moves ~1 % per centimetre), so the barycentric
# interpolation of the outer images over 9-degree facets (biased by ~0.1 % inside a facet) and
# the 5x5 window over the sphere's curvature leave millimetres.  Measured, Lambert / Phong:
# coverage 0.893 / 0.893, median 2.07 / 2.12 mm, 95th percentile 10.5 / 10.8 mm, in-range wall
# pixels 95th percentile 6.4 mm; no pixel found outside the searched range.  Bounds ~40 % above.
DEPTH_ANALYTIC_COVERAGE = 0.8
DEPTH_ANALYTIC_MEDIAN_MM = 3.5
DEPTH_ANALYTIC_P95_MM = 15.0
# The rendered sample (12-degree outer and 15-degree inner sampling, 48 spp, a gold anisotropic
# sphere whose highlights the outer facets do not resolve, interreflections): measured coverage
# 0.642 at the default confidence, median 4.94 mm, 95th percentile 16.0 mm.  Its near-light
# truths relit with the recovered depth (filled) against the renderer's depth: see
# DEPTH_SAMPLE_RELIT_RATIO.  Bounds with margin for a regenerated sample's noise (0.574 are found
# without the corroborated pixels).
DEPTH_SAMPLE_COVERAGE = 0.40
DEPTH_SAMPLE_MEDIAN_MM = 6.5
DEPTH_SAMPLE_P95_MM = 18.0
# ... relit: near lights (R/3) by the depth method with the recovered depth, filled for relighting
# (vidcomp.shape.relighting_depth), against the renderer's depth: measured 0.969, 1.020, 1.044 times
# the error (19.3-27.0 levels).  Bound 1.2.
DEPTH_SAMPLE_RELIT_RATIO = 1.2
# The light one bounce off the visible surfaces (vidcomp.shape._bounce) against the exact form-factor
# integral over a V-groove's face: the depth map's 4x4 pixel patches, each one point with a mean normal
# and its projected area, measured 1.1-1.2 % low at four points 0.16-0.29 m from the fold.  Bound 5 %.
BOUNCE_FORM_FACTOR = 0.05

# Lights triangulated from two synthetic probes 0.3 m apart (tests/probe/test_triangulate.py), lights 0.45
# to 0.7 m away: a direction error e moves the point ~r^2 e / b along the ray; the detector's ~0.02 degree
# on these probes gives ~0.6 mm.  Intensities: each view's reading (within the PROBE rel_intensity of truth)
# times its squared distance, two views' geometric mean.  Measured: 0.70 mm and 4.5 % at most (tracked or
# not).  Bounds about 3x and 2x: a light placed on the light surface instead is centimetres off.
TRIANGULATE = {"position_m": 0.002, "rel_intensity": 0.10}
