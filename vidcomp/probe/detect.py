"""Light sources in a fisheye radiance map (paper section 3.3), done properly.

Per frame:

1. luminance (Rec. 709 weights) of the linear frame; pixels outside the image
   circle are not image;
2. low-pass filter (Gaussian, ``sigma`` pixels) and a threshold well above the
   frame's robust background (median + ``k`` MAD, and a fraction of the peak);
3. connected components of the thresholded image; within a component, local
   maxima at least ``min_separation`` degrees apart are separate lights (a
   watershed splits the component between them), so two lights a few degrees
   apart stay two;
4. each light's pixel is the centroid of its pixels weighted by their
   radiance above the local background (the median of a ring around it); its
   intensity is that excess radiance integrated over the pixels' solid angles
   (so the relative strengths of two lights come out right); a component
   with clipped pixels is flagged ``saturated`` and its intensity is
   estimated from the unclipped glow by fitting a radially symmetric Gaussian
   (``log L = a - r^2 / (2 s^2)``) to it;
5. a component much larger than a point source's glow (``extended_deg``) is a
   window or a lamp shade: it is reported as a grid of directional lights
   that sample it, each with its own integrated intensity, never as one point
   at its centroid (docs/formats.md 3.1).

Directions come from the lens model's own inverse and are rotated by ``R``
into the scene frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from skimage.segmentation import watershed

from .._jit import make_jit
from ..errors import InputError

__all__ = ["Detection", "LightDetector"]

jit = make_jit("probe/detect.py")

LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)
# more detections than this in one frame are not a scene's lights but a damaged frame: a decoder conceals
# lost data as blocks of garbage (4 flipped bytes in an H.264 probe: about 850).  A window split into a
# grid (docs/formats.md 3.1) is well below it: 86 in all in the independent probes' busiest frame.
MAX_LIGHTS = 256


@dataclass
class Detection:
    """One detected light.

    pixel : (u, v) centroid in the probe image;  direction : (3,) unit, scene frame
    intensity : (3,) RGB, probe units (linear radiance x steradians)
    saturated : bool;  extended : bool (a sample of an extended source);  area_px : int
    floor : float                     a clipped light's least luminance intensity: its pixels' light as
                                      recorded, the clipped ones at the clipping level
    """
    pixel: tuple
    direction: np.ndarray
    intensity: np.ndarray
    saturated: bool = False
    extended: bool = False
    area_px: int = 0
    ident: int = -1
    floor: float = 0.0

    def to_json(self, gain: float = 1.0) -> dict:
        """A ``directional`` light entry (docs/formats.md 3.1), intensity times ``gain``, with :meth:`extras`."""
        return {"type": "directional", "direction": [round(float(x), 6) for x in self.direction],
                "intensity": [round(float(x) * gain, 6) for x in self.intensity], **self.extras()}

    def extras(self) -> dict:
        """The keys a light entry carries beyond its light: ``pixel``, and ``saturated``, ``extended`` and
        ``id`` where they apply."""
        d = {"pixel": [round(float(self.pixel[0]), 2), round(float(self.pixel[1]), 2)]}
        if self.saturated:
            d["saturated"] = True
        if self.extended:
            d["extended"] = True
        if self.ident >= 0:
            d["id"] = int(self.ident)
        return d


@dataclass
class LightDetector:
    """Detects lights in frames of one probe (state: the lens's per-pixel maps, built once).

    Parameters
    ----------
    lens : Lens
    sigma : float, pixels             low-pass filter
    k_mad : float                     threshold: median + k_mad * 1.4826 MAD of the in-circle luminance ...
    peak_fraction : float             ... and at least this fraction of the frame's brightest pixel
    min_separation_deg : float        local maxima closer than this are one light
    extended_deg : float              components whose equivalent diameter exceeds this are extended sources
    saturation : float                encoded values at or above this (0..1) are clipped
    round_sources : bool              clipped lights' glows fitted as round sources of the best-fitting angular
                                      radius (:func:`_glow_amplitudes`); False: as points, up to 4 x faster
    max_lights : int                  a frame with more lights than this is not a scene but damage (see
                                      :meth:`detect`): detection stops there, so its cost stays bounded
    device : str                      'cpu' (OpenCV), or a torch device ('cuda', 'cpu' through torch is
                                      'torch-cpu'): the low-pass filter, threshold and labelling run there
                                      through kornia (vidcomp/backend/kornia_detect.py), the rest here
    """
    lens: object
    sigma: float = 1.5
    k_mad: float = 12.0
    peak_fraction: float = 0.05
    min_separation_deg: float = 2.0
    extended_deg: float = 8.0
    saturation: float = 0.995
    max_lights: int = MAX_LIGHTS
    round_sources: bool = True
    device: str = "cpu"               # 'cpu': OpenCV; a torch device: filter, threshold, labels through kornia
    _maps: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.device != "cpu":
            try:
                from ..backend import kornia_detect  # noqa: F401  (torch and kornia: the gpu extra)
            except ImportError:
                raise InputError("--device", "the probe detector on a torch device needs torch and kornia: "
                                             "pip install 'vidcomp[gpu]'") from None

    def inside(self, h, w):
        """(H, W) bool: the pixels of an H x W frame the detector looks at (inside the image circle)."""
        return self._prepare(h, w)["inside"]

    def _prepare(self, h, w):
        if "dirs" in self._maps:
            return self._maps
        (cu, cv), cr = self.lens.image_circle()
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        inside = (u - cu) ** 2 + (v - cv) ** 2 <= (cr - 1.0) ** 2
        dirs = self.lens.unproject(np.stack([u, v], -1))
        omega = self.lens.solid_angle_map()
        ok = inside & np.all(np.isfinite(dirs), -1) & np.isfinite(omega)
        omega = np.where(ok, omega, 0.0)
        # pixels per degree at the centre, for separations given in degrees
        c = np.array([[cu, cv], [cu + 1.0, cv]])
        dc = self.lens.unproject(c)
        deg_per_px = math.degrees(math.acos(np.clip(dc[0] @ dc[1], -1, 1))) or 1.0
        self._maps = {"inside": ok, "inside_sub": ok[::4, ::4], "dirs": dirs, "omega": omega,
                      "deg_per_px": deg_per_px}
        return self._maps

    def detect(self, frame, clipped=None) -> list:
        """Lights in one frame.

        Parameters
        ----------
        frame : (H, W, 3) float32, linear radiance
        clipped : (H, W) bool or None, pixels whose encoded value was clipped

        Returns
        -------
        list of Detection (directions in the scene frame), brightest first.  More than ``max_lights``
        of them (a decoder's concealed damage) ends the search: the list then has ``max_lights + 1``
        entries, in no particular order, and means "not a scene's lights".
        """
        h, w = frame.shape[:2]
        m = self._prepare(h, w)
        inside = m["inside"]
        if frame.shape[2] >= 3:
            lum = cv2.transform(np.ascontiguousarray(frame[..., :3], np.float32), LUMA[None, :])
        else:
            lum = np.ascontiguousarray(frame[..., 0], np.float32)
        lum[~inside] = 0.0
        if not inside.any():
            return []
        device = "cpu" if self.device == "torch-cpu" else self.device
        if self.device != "cpu":
            from ..backend.kornia_detect import labels_on_device, smooth_on_device
            smooth_t, smooth = smooth_on_device(lum, self.sigma, device)
        else:
            smooth = cv2.GaussianBlur(lum, (0, 0), self.sigma)
        # robust background level on a 1-in-16 sub-sample (a light covers a tiny fraction of the frame)
        vals = smooth[::4, ::4][m["inside_sub"]]
        med = float(np.median(vals))
        mad = float(np.median(np.abs(vals - med))) * 1.4826
        peak = float(smooth.max())
        # a fraction of the peak, up to the saturation level: an HDR probe's brightest light can be a
        # thousand times a dim one, which a fraction of its own peak would lose
        thr = max(med + self.k_mad * max(mad, 1e-6 * max(peak, 1e-12)), self.peak_fraction * min(peak, 1.0))
        if peak <= thr or peak <= 0:
            return []
        if self.device != "cpu":
            n, labels, stats = labels_on_device(smooth_t, thr, inside)
        else:
            fg = ((smooth > thr) & inside).astype(np.uint8)
            # label on the bounding box of the foreground only (lights cover a sliver of the frame)
            pts = cv2.findNonZero(fg)
            bx, by, bw_, bh_ = cv2.boundingRect(pts)
            n, sub_labels, stats, _ = cv2.connectedComponentsWithStats(fg[by:by + bh_, bx:bx + bw_], connectivity=8)
            stats[:, 0] += bx
            stats[:, 1] += by
            labels = np.zeros((h, w), np.int32)
            labels[by:by + bh_, bx:bx + bw_] = sub_labels
        sep_px = max(1, int(round(self.min_separation_deg / m["deg_per_px"])))
        out = []
        for lab in range(1, n):
            if len(out) > self.max_lights:
                break  # damage, not lights: the search stops
            x0, y0, bw, bh, area = stats[lab]
            pad = 3 * sep_px + 4
            ys, ye = max(0, y0 - pad), min(h, y0 + bh + pad)
            xs, xe = max(0, x0 - pad), min(w, x0 + bw + pad)
            comp = labels[ys:ye, xs:xe] == lab
            # local background: median of a ring around the component
            ring = cv2.dilate(comp.astype(np.uint8), np.ones((5, 5), np.uint8), iterations=2).astype(bool) & ~comp
            ring &= inside[ys:ye, xs:xe]
            bgv = float(np.median(lum[ys:ye, xs:xe][ring])) if ring.any() else med
            diameter_deg = 2 * math.sqrt(area / math.pi) * m["deg_per_px"]
            core = comp & clipped[ys:ye, xs:xe] if clipped is not None else np.zeros_like(comp)
            sat = bool(core.any())
            sm = np.where(comp, smooth[ys:ye, xs:xe], 0).astype(np.float32)
            # extended: wide, and as wide at half its peak.  The glows of point lights (a close pair, a
            # bright light's glare) can make a wide component; their tops stay narrow, a window's does not
            top = (sm >= 0.5 * float(sm.max())) | core
            top_deg = 2 * math.sqrt(top.sum() / math.pi) * m["deg_per_px"]
            if diameter_deg > self.extended_deg and top_deg > self.extended_deg:
                out.extend(self._extended(frame, lum, comp, (ys, xs), bgv, m, self.max_lights + 1 - len(out)))
                continue
            if sat:  # clipped lights: one peak per clipped core (their glows may merge, their cores do not)
                peaks = _core_peaks(core, sm, sep_px)
            else:
                r = max(1, sep_px // 2)
                dil = cv2.dilate(sm, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1)))
                cand = _one_per_plateau((sm >= dil) & (sm > thr))
                peaks = _distinct_peaks(sm, cand, limit=self.max_lights + 1) if len(cand) > 1 else cand
            if len(peaks) > 1:
                markers = np.zeros(comp.shape, np.int32)
                for k, (py, px) in enumerate(peaks, 1):
                    markers[py, px] = k
                parts = watershed(-sm, markers, mask=comp)
                # each light's centroid from a disk about its peak, half way to the nearest other: the
                # watershed region also holds the other light's glow, which would pull the centroid over
                gy, gx = np.mgrid[0:comp.shape[0], 0:comp.shape[1]]
                regions = []
                for k, (py, px) in enumerate(peaks, 1):
                    near = min(math.hypot(py - qy, px - qx) for j, (qy, qx) in enumerate(peaks, 1) if j != k)
                    disk = (gy - py) ** 2 + (gx - px) ** 2 <= (0.5 * near) ** 2
                    regions.append((parts == k) & disk)
            else:
                regions = [comp]
            for reg in regions:
                if _single_pixel(lum[ys:ye, xs:xe], reg, bgv):
                    continue  # a hot or stuck pixel: no light reaches one pixel alone through the optics
                det = self._measure(frame, lum, reg, (ys, xs), bgv, m,
                                    None if clipped is None else clipped[ys:ye, xs:xe])
                if det is not None:
                    out.append(det)
        if len(out) > self.max_lights:
            return out[:self.max_lights + 1]
        if sum(not d.extended for d in out) >= 2:
            _intensities_from_glows(lum, np.zeros((h, w), bool) if clipped is None else clipped, inside, out, med,
                                    m["omega"], self.lens if self.round_sources else None)
        out.sort(key=lambda d: -float(d.intensity.sum()))
        return out

    def _measure(self, frame, lum, reg, origin, bgv, m, clipped):
        ys, xs = origin
        yy, xx = np.nonzero(reg)
        Y, X = yy + ys, xx + xs
        excess_l = np.maximum(lum[Y, X] - bgv, 0.0)
        if excess_l.sum() <= 0:
            return None
        wgt = excess_l * m["omega"][Y, X]
        cu = float((X * wgt).sum() / wgt.sum())
        cv_ = float((Y * wgt).sum() / wgt.sum())
        excess = np.maximum(frame[Y, X, :3] - bgv, 0.0)
        inten = (excess * m["omega"][Y, X, None]).sum(axis=0)
        sat = clipped is not None and bool(clipped[yy, xx].any())
        floor = float(inten @ LUMA) if sat else 0.0
        if sat:
            glow = self._from_glow(frame, lum, X, Y, cu, cv_, bgv, clipped[yy, xx], m)
            if glow is not None and float(glow @ LUMA) > floor:
                inten = glow
        direction = self.lens.to_scene(_bilinear(m["dirs"], cu, cv_))
        return Detection((cu, cv_), direction / np.linalg.norm(direction), np.asarray(inten, np.float64), sat,
                         False, int(len(Y)), floor=floor)

    def _from_glow(self, frame, lum, X, Y, cu, cv_, bgv, clip, m):
        """Integrated intensity of a clipped light from a Gaussian fitted to its unclipped glow."""
        ok = ~clip & (lum[Y, X] > bgv)
        if ok.sum() < 6:
            return None
        r2 = (X[ok] - cu) ** 2 + (Y[ok] - cv_) ** 2
        ln = np.log(lum[Y[ok], X[ok]] - bgv)
        A = np.stack([np.ones_like(r2), r2], 1)
        (a, b), *_ = np.linalg.lstsq(A, ln, rcond=None)
        if not b < 0:
            return None
        s2 = -1.0 / (2.0 * b)
        total_l = math.exp(a) * 2 * math.pi * s2 * float(m["omega"][int(round(cv_)), int(round(cu))])
        # colour from the unclipped glow
        rgb = np.maximum(frame[Y[ok], X[ok], :3] - bgv, 0).sum(0)
        lsum = float(rgb @ LUMA) or 1.0
        return rgb / lsum * total_l

    def _extended(self, frame, lum, comp, origin, bgv, m, limit):
        """An extended source as a grid of directional lights, cells ~extended_deg/2 wide (at most ``limit``:
        past that the frame is damage, see :meth:`detect`)."""
        ys, xs = origin
        cell = max(2, int(round(self.extended_deg / 2 / m["deg_per_px"])))
        yy, xx = np.nonzero(comp)
        out = []
        for gy in range(yy.min(), yy.max() + 1, cell):
            for gx in range(xx.min(), xx.max() + 1, cell):
                sub = comp[gy:gy + cell, gx:gx + cell]
                if np.count_nonzero(sub) < max(2, cell * cell // 4):
                    continue
                det = self._measure(frame, lum, sub, (ys + gy, xs + gx), bgv, m, None)
                if det is not None:
                    det.extended = True
                    out.append(det)
                    if len(out) >= limit:
                        return out
        return out


# A region whose excess over the background sits in at most this many pixels at a quarter of its peak or
# more is a hot or stuck pixel: a light's image is spread by the lens (a core of a pixel or more in sigma
# puts over 5 pixels above a quarter of the peak).
HOT_PIXELS_MAX = 2


def _single_pixel(lum, reg, bgv) -> bool:
    """The region's light is in one or two pixels: a hot pixel, not a light."""
    excess = np.maximum(lum[reg] - bgv, 0.0)
    top = float(excess.max()) if excess.size else 0.0
    return top <= 0 or int(np.count_nonzero(excess >= 0.25 * top)) <= HOT_PIXELS_MAX


def _core_peaks(core, sm, sep_px):
    """One peak per clipped core of a saturated component.

    A core is a separate light when it lies at least 1.5 ``sep_px`` from every larger kept core and
    holds a tenth of the largest core's pixels (compression breaks a moving light's core into a large
    piece and specks beside it: those are the same light).
    """
    n, lab, stats, cents = cv2.connectedComponentsWithStats(core.astype(np.uint8), connectivity=8)
    if n <= 2:
        return np.argwhere(sm == sm.max())[:1]
    order = sorted(range(1, n), key=lambda k: -stats[k, cv2.CC_STAT_AREA])
    largest = stats[order[0], cv2.CC_STAT_AREA]
    kept = []
    for k in order:
        c = cents[k]
        if stats[k, cv2.CC_STAT_AREA] < max(2, 0.1 * largest):
            continue
        if all(math.hypot(c[0] - q[0], c[1] - q[1]) >= 1.5 * sep_px for q in kept):
            kept.append(c)
    return np.array([[int(round(c[1])), int(round(c[0]))] for c in kept]).reshape(-1, 2)


# The glows' joint fit: each light adds the rings from GLOW_GAP_PX to GLOW_GAP_PX + GLOW_RINGS pixels outside
# its clipped core (all of an unclipped light's), and the shared profile has knots every pixel out to
# GLOW_REACH_PX, past which a light adds nothing there (its far glow is in the background level)
GLOW_GAP_PX = 1
GLOW_RINGS = 8
GLOW_REACH_PX = 48
GLOW_ITERATIONS = 1000
# each light's background: the median of the ring BACKGROUND_GAP_PX to BACKGROUND_GAP_PX + BACKGROUND_RINGS
# pixels outside its fitted rings (pixels nearer another light's left out)
BACKGROUND_GAP_PX = 3
BACKGROUND_RINGS = 6
INTEGRAL_PX = 8  # an unclipped light's intensity: the light within this many pixels of it
# the lights' angular radius in the glows' fit (degrees): the one that fits best, found by descending from
# SOURCE_RADIUS_START in these steps, within 0 (points) to SOURCE_RADIUS_MAX
SOURCE_RADIUS_START = 1.0
SOURCE_RADIUS_STEPS = (0.5, 0.25)
SOURCE_RADIUS_MAX = 4.0
FOOTPRINT_SAMPLES = 160  # samples of a footprint (_footprint), at most


def _disk(shape, center, radius):
    """Bounds (y0, y1, x0, x1) of the square around ``center`` (u, v) reaching ``radius``, and its pixels'
    distances from the centre."""
    h, w = shape
    cu, cv_ = center
    y0, y1 = max(0, int(cv_ - radius - 1)), min(h, int(cv_ + radius + 2))
    x0, x1 = max(0, int(cu - radius - 1)), min(w, int(cu + radius + 2))
    yy, xx = np.mgrid[y0:y1, x0:x1]
    return (y0, y1, x0, x1), yy, xx, np.hypot(xx - cu, yy - cv_)


def _local_backgrounds(lum, clipped, points, radii, fallback):
    """Each light's background level: the median of a ring outside ``radii`` (its fitted pixels), pixels
    nearer another light's centre left out."""
    out = []
    for j, (d, r_fit) in enumerate(zip(points, radii)):
        lo = r_fit + BACKGROUND_GAP_PX
        (y0, y1, x0, x1), yy, xx, r = _disk(lum.shape, d.pixel, lo + BACKGROUND_RINGS)
        sel = (r >= lo) & (r <= lo + BACKGROUND_RINGS) & ~clipped[y0:y1, x0:x1]
        for k, o in enumerate(points):
            if k != j:
                sel &= np.hypot(xx - o.pixel[0], yy - o.pixel[1]) > radii[k] + BACKGROUND_GAP_PX
        out.append(float(np.median(lum[y0:y1, x0:x1][sel])) if sel.sum() >= 8 else fallback)
    return np.array(out)


def _fitted_rings(cores):
    """The radii (inner, outer lists) of the rings each light gives the joint fit, from its clipped core's
    radius (0: unclipped, fitted from its centre)."""
    lo = [core + GLOW_GAP_PX if core > 0 else 0.0 for core in cores]
    return lo, [r + GLOW_RINGS for r in lo]


def _footprint(lens, pixel, radius_deg):
    """(S, 2) pixels sampling, evenly over its tangent plane, a disk of ``radius_deg`` about the direction seen
    at ``pixel`` (u, v), shifted so that their mean is ``pixel``: the image of a round source there.  A
    fisheye draws one elongated along the image circle and, with its distortion, shortened radially; 0 is a
    point.  About two samples a square pixel, at most FOOTPRINT_SAMPLES."""
    pixel = np.asarray(pixel, np.float64)
    if radius_deg <= 0:
        return pixel[None, :]
    d = lens.unproject(pixel[None, :])[0]
    if not np.all(np.isfinite(d)):
        return pixel[None, :]
    a = np.cross(d, [0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.cross(d, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    t = math.tan(math.radians(radius_deg))
    edge = lens.project(np.stack([d + t * a, d + t * b]))  # how many pixels the radius spans either way
    span = float(np.nanmax(np.linalg.norm(edge - pixel, axis=1), initial=1.0))
    n = int(min(FOOTPRINT_SAMPLES, max(16, math.ceil(2 * math.pi * span * span))))
    k = np.arange(n) + 0.5  # a sunflower spiral: even over the disk's area, no jagged edge
    rad, ang = np.sqrt(k / n), k * (math.pi * (3 - math.sqrt(5)))
    pix = lens.project(d + t * (rad[:, None] * np.cos(ang)[:, None] * a + rad[:, None] * np.sin(ang)[:, None] * b))
    pix = pix[np.all(np.isfinite(pix), axis=1)]
    if len(pix) == 0:
        return pixel[None, :]
    return pix - pix.mean(0) + pixel


def _glow_basis(px, py, footprints, reach):
    """Per light, the pixels of (px, py) (float64) its glow reaches (indices, (P_j,)) and there the hat functions of a
    radial profile (a knot every pixel, K = reach + 2) averaged over its footprint's samples ((P_j, K)): a
    source's glow is the profile of a point spread over the source."""
    k_n = reach + 2
    out = []
    for fp in footprints:
        centre = fp.mean(0)
        spread = float(np.max(np.hypot(*(fp - centre).T)))
        cols = np.flatnonzero(np.hypot(px - centre[0], py - centre[1]) < reach + spread)
        part = np.zeros((len(cols), k_n))
        _hat_sums(px[cols], py[cols], np.ascontiguousarray(fp[:, 0], np.float64),
                  np.ascontiguousarray(fp[:, 1], np.float64), float(reach), part)
        out.append((cols, part))
    return out


@jit
def _hat_sums(px, py, fx, fy, reach, out):
    """out[p, k] += the hat function of knot k at the distance from pixel p to each footprint sample, over
    the samples' number (their mean)."""
    share = 1.0 / len(fx)
    for s in range(len(fx)):
        for p in range(len(px)):
            d = math.sqrt((px[p] - fx[s]) ** 2 + (py[p] - fy[s]) ** 2)
            if d < reach:
                k = int(d)
                t = d - k
                out[p, k] += (1.0 - t) * share
                out[p, k + 1] += t * share


def _fit_glow(basis, wgt, target, amp=None):
    """Amplitudes (the first 1) and a shared profile for ``basis`` (:func:`_glow_basis`: per light, its
    pixels and hat functions there) by alternating least squares: ``target`` (P,) is the pixels' excess
    times their weights ``wgt`` (P,).  From equal amplitudes, or from ``amp`` (J,), until they settle, at
    most GLOW_ITERATIONS rounds.  Returns (amplitudes (J,), weighted residual), or None.

    Both steps are solved through their normal equations, assembled once from the Gram blocks
    ``B_j' B_l`` of the pairs of lights whose pixels meet: each round then costs nothing in the number of
    pixels, and lights far apart cost nothing together."""
    n_l = len(basis)
    weighted = [(cols, part * wgt[cols, None]) for cols, part in basis]
    pj, pl, blocks = [], [], []
    for j in range(n_l):
        for k in range(j, n_l):
            _, ij, ik = np.intersect1d(weighted[j][0], weighted[k][0], assume_unique=True, return_indices=True)
            if len(ij):
                pj.append(j)
                pl.append(k)
                blocks.append(weighted[j][1][ij].T @ weighted[k][1][ik])
    pj, pl, blocks = np.array(pj), np.array(pl), np.array(blocks)  # blocks (B, K, K)
    off = pj != pl
    proj = np.array([part.T @ target[cols] for cols, part in weighted])  # (J, K)
    amp = np.ones(n_l) if amp is None else np.array(amp, np.float64)  # a copy: the caller's stays
    settled = False
    for round_ in range(GLOW_ITERATIONS + 1):
        c = amp[pj] * amp[pl]
        M = np.tensordot(c, blocks, 1)
        M += np.tensordot(c[off], blocks[off], 1).T  # the blocks below the diagonal
        rhs = amp @ proj
        g = _ridge_solve(M, rhs)
        if settled or round_ == GLOW_ITERATIONS:
            break
        v = blocks @ g @ g
        cc = np.zeros((n_l, n_l))
        cc[pj, pl] = v
        cc[pl, pj] = v
        new = _ridge_solve(cc, proj @ g)
        if not (np.all(np.isfinite(new)) and new[0] > 0):
            return None
        new = new / new[0]
        settled = bool(np.all(np.abs(new - amp) <= 1e-6 * np.abs(new)))
        amp = new
    if not np.all(amp > 0):
        return None
    return amp, float(target @ target - 2 * g @ rhs + g @ M @ g)


def _ridge_solve(M, b):
    """M x = b for a symmetric positive semi-definite M, by Cholesky with a ridge of 1e-12 of its mean
    diagonal: the profile's knots that no pixel reaches (zero rows) come out 0."""
    ridge = 1e-12 * max(float(np.trace(M)) / len(M), 1e-300)
    try:
        c = np.linalg.cholesky(M + ridge * np.eye(len(M)))
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(M, b, rcond=1e-12)[0]
    return np.linalg.solve(c.T, np.linalg.solve(c, b))


def _glow_amplitudes(lum, clipped, points, cores, back, lens=None):
    """Each light's amplitude in one glow profile that all of them share, fitted to their pixels together.

    Every light of a probe is spread by the same optics, so outside the clipped cores the frame's excess
    over the background is ``sum_j a_j (g * F_j)(x)``: one radial profile g (piecewise linear, a knot
    every pixel) spread over each light's footprint F_j and scaled by its energy a_j.  Fitted by
    alternating least squares (:func:`_fit_glow`), each pixel weighted by the inverse of its shot noise,
    over each light's own background ``back`` (:func:`_local_backgrounds`: a room is not even).  Where
    two lights' glows overlap (a close pair) each pixel's light is shared out between them, which
    comparing each glow alone cannot do.

    The footprint is the image of a round source of one angular radius (:func:`_footprint`; a bulb or a
    lamp is not a point), which a fisheye draws elongated near its image circle, so there the same glow
    is wider.  The radius is the one whose fit leaves the least residual, found by descending from
    ``SOURCE_RADIUS_START`` in ``SOURCE_RADIUS_STEPS``; without a lens, points.  Returns the amplitudes (J,), the
    first light's 1, or None when the pixels do not determine them.
    """
    h, w = lum.shape
    reach = GLOW_REACH_PX
    lo, hi = _fitted_rings(cores)
    idx = []
    for d, r_lo, r_hi in zip(points, lo, hi):
        (y0, y1, x0, x1), yy, xx, r = _disk((h, w), d.pixel, r_hi)
        sel = (r >= r_lo) & (r <= r_hi) & ~clipped[y0:y1, x0:x1]
        idx.append(yy[sel] * w + xx[sel])
    pix = np.unique(np.concatenate(idx))
    if len(pix) < 4 * len(points):
        return None
    py, px = (c.astype(np.float64) for c in np.divmod(pix, w))
    dist = np.stack([np.hypot(px - d.pixel[0], py - d.pixel[1]) for d in points])  # (J, P)
    e = lum.reshape(-1)[pix] - back[np.argmin(dist, axis=0)]
    scale = max(float(np.max(e)), 1e-12)
    wgt = 1.0 / np.sqrt(np.maximum(e, 0.0) / scale + 1e-3)
    target = e * wgt
    fits = {}

    def fit(radius):
        if radius not in fits:
            fps = [_footprint(lens, d.pixel, radius) if lens is not None else np.asarray(d.pixel, float)[None]
                   for d in points]
            near = [f for r, f in sorted(fits.items(), key=lambda rf: abs(rf[0] - radius)) if f is not None]
            fits[radius] = _fit_glow(_glow_basis(px, py, fps, reach), wgt, target,
                                     near[0][0] if near else None)  # from the nearest radius's amplitudes
        return fits[radius]

    def residual(radius):
        f = fit(radius)
        return np.inf if f is None else f[1]

    best = SOURCE_RADIUS_START if lens is not None else 0.0
    residual(best)
    if lens is not None:  # descend from a lamp's usual size, by half a degree, then a quarter
        for step in SOURCE_RADIUS_STEPS:
            moved = True
            while moved:
                moved = False
                for radius in (best - step, best + step):
                    if 0.0 <= radius <= SOURCE_RADIUS_MAX and residual(radius) < residual(best):
                        best, moved = radius, True
                        break
    return None if fits.get(best) is None else fits[best][0]


def _core_radius(clipped, det, limit=40):
    cu, cv_ = det.pixel
    h, w = clipped.shape
    y0, y1 = max(0, int(cv_) - limit), min(h, int(cv_) + limit + 1)
    x0, x1 = max(0, int(cu) - limit), min(w, int(cu) + limit + 1)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    near = np.hypot(xx - cu, yy - cv_) <= limit / 2
    return math.sqrt(float((clipped[y0:y1, x0:x1] & near).sum()) / math.pi)


def _disk_energy(lum, omega, det, others, radius, back):
    """The light in the disk of ``radius`` pixels about ``det``'s centroid over its background ``back``,
    integrated over solid angle (pixels nearer another light's centroid left out)."""
    (y0, y1, x0, x1), yy, xx, r = _disk(lum.shape, det.pixel, radius)
    sel = r <= radius
    for o in others:
        sel &= np.hypot(xx - o.pixel[0], yy - o.pixel[1]) > r
    return float(((lum[y0:y1, x0:x1] - back) * omega[y0:y1, x0:x1])[sel].sum())


def _intensities_from_glows(lum, clipped, inside, dets, bgv, omega, lens=None):
    """The intensities of a frame's point lights, measured alike (docs/method.md 5).

    An unclipped light's is the light in a disk of ``INTEGRAL_PX`` pixels about it, over its own
    background: every light of a probe is spread by the same optics, so a disk of one size holds the
    same share of each light's energy, where the pixels its detection kept would hold more of a bright
    light's than of a dim one's.  A clipped light's is scaled from the brightest unclipped one's (or,
    with none, from the one with the smallest clipped core, whose Gaussian fit is least wrong) by their
    glows: outside the clipped cores two lights' glows differ only by the ratio of their energies in the
    image, whatever the PSF's shape (:func:`_glow_amplitudes` fits that ratio for all the frame's lights
    at once), and the ratio of the solid angles a pixel sees at each turns image energy into intensity
    (a fisheye's pixel sees less sky away from its axis).
    """
    points = [d for d in dets if not d.extended]
    if len(points) < 2:
        return
    cores = [_core_radius(clipped, d) if d.saturated else 0.0 for d in points]
    clipped = clipped | ~inside  # pixels outside the image circle are no measurement, as clipped ones are not
    back = _local_backgrounds(lum, clipped, points, [max(r, INTEGRAL_PX) for r in _fitted_rings(cores)[1]], bgv)
    for j, d in enumerate(points):
        if not d.saturated:
            e = _disk_energy(lum, omega, d, [o for o in points if o is not d], INTEGRAL_PX, back[j])
            d_l = float(d.intensity @ LUMA)
            if e > 0 and d_l > 0:
                d.intensity = d.intensity / d_l * e
    if not any(d.saturated for d in points):
        return
    unclipped = [j for j, d in enumerate(points) if not d.saturated]
    ref = max(unclipped, key=lambda j: float(points[j].intensity @ LUMA)) if unclipped else int(np.argmin(cores))
    ref_l = float(points[ref].intensity @ LUMA)
    if not ref_l > 0:
        return
    order = [ref] + [j for j in range(len(points)) if j != ref]
    amp = _glow_amplitudes(lum, clipped, [points[j] for j in order], [cores[j] for j in order],
                           back[order], lens)
    if amp is None:
        return
    rel = {j: a * _omega_at(omega, points[j].pixel) / _omega_at(omega, points[ref].pixel)
           for a, j in zip(amp, order)}
    if points[ref].saturated:  # a clipped reference's own estimate is uncertain; none may read less than it recorded
        ref_l = max([ref_l] + [points[j].floor / rel[j] for j in order])
        points[ref].intensity = points[ref].intensity * (ref_l / float(points[ref].intensity @ LUMA))
    for j in order[1:]:
        d = points[j]
        if not d.saturated:
            continue
        d_l = float(d.intensity @ LUMA)
        colour = d.intensity / d_l if d_l > 0 else np.ones(3)
        fitted = rel[j] * ref_l
        if fitted >= d.floor:  # (less than the light it recorded: the glows did not tie it to the reference)
            d.intensity = colour * fitted


def _omega_at(omega, pixel):
    """The solid angle (sr) the pixel nearest ``pixel`` (u, v) sees."""
    h, w = omega.shape
    return float(omega[min(h - 1, max(0, int(round(pixel[1])))), min(w - 1, max(0, int(round(pixel[0]))))])


def _one_per_plateau(maxima):
    """(N, 2) row, column of one pixel per 8-connected group of local-maximum pixels.

    Neighbouring maxima are equal (each is the other's neighbourhood maximum): a plateau, one light
    whatever its size.  A decoder's concealed damage makes flat blocks of thousands of such pixels.
    """
    n, labels = cv2.connectedComponents(maxima.astype(np.uint8), connectivity=8)
    ys, xs = np.nonzero(maxima)
    _, first = np.unique(labels[ys, xs], return_index=True)
    return np.stack([ys[first], xs[first]], 1)


def _distinct_peaks(img, peaks, dip=0.8, limit=None):
    """Peaks that are separate lights: the profile to every brighter kept peak dips below ``dip`` x this one.

    The profile is sampled twice per pixel step along the segment (every pixel it crosses).  At most
    ``limit`` peaks are kept: past that the caller has a damaged frame, not lights.
    """
    peaks = np.asarray(peaks, int).reshape(-1, 2)
    order = np.argsort(-img[peaks[:, 0], peaks[:, 1]], kind="stable")
    kept = np.empty((len(peaks), 2), int)
    nk = 0
    for k in order:
        p = peaks[k]
        if nk:
            q = kept[:nk]
            steps = np.abs(q - p).max(1)
            t = np.linspace(0.0, 1.0, 2 * int(steps.max()) + 2)
            ys = np.rint(p[0] + t[None, :] * (q[:, :1] - p[0])).astype(int)
            xs = np.rint(p[1] + t[None, :] * (q[:, 1:] - p[1])).astype(int)
            if (img[ys, xs].min(1) > dip * img[p[0], p[1]]).any():
                continue
        kept[nk] = p
        nk += 1
        if limit is not None and nk >= limit:
            break
    return kept[:nk]


def _bilinear(grid, x, y):
    """Bilinear interpolation of an (H, W, 3) map at (x, y), renormalised: the lens's direction there."""
    h, w = grid.shape[:2]
    x0 = min(max(int(math.floor(x)), 0), w - 2)
    y0 = min(max(int(math.floor(y)), 0), h - 2)
    fx, fy = x - x0, y - y0
    g = grid[y0:y0 + 2, x0:x0 + 2]
    d = (g[0, 0] * (1 - fx) + g[0, 1] * fx) * (1 - fy) + (g[1, 0] * (1 - fx) + g[1, 1] * fx) * fy
    if not np.all(np.isfinite(d)):
        return np.full(3, np.nan)
    return d / np.linalg.norm(d)
