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
          # 12-degree sample (measured: see the session note), mean 8-bit levels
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
