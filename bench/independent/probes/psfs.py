"""Pixel-space PSFs, each normalised to sum 1 (energy preserving)."""
import numpy as np
import cv2
from scipy.signal import fftconvolve
from scipy.special import j1


def _kernel(profile, radius, ss=8):
    """Integrate a radial (or 2-D) profile over each kernel pixel with ss x ss samples."""
    n = 2 * radius + 1
    o = (np.arange(ss) + 0.5) / ss - 0.5
    g = np.arange(n) - radius
    X = (g[None, :, None, None] + o[None, None, None, :])
    Y = (g[:, None, None, None] + o[None, None, :, None])
    X, Y = np.broadcast_arrays(X, Y)
    k = profile(X, Y).mean(axis=(2, 3))
    return k / k.sum()


def moffat_kernel(fwhm, beta, radius):
    alpha = fwhm / (2 * np.sqrt(2 ** (1 / beta) - 1))
    return _kernel(lambda x, y: (1 + (x * x + y * y) / alpha**2) ** (-beta), radius), alpha


def airy_kernel(first_zero_px, radius):
    k = 3.8317059702075125 / first_zero_px
    def prof(x, y):
        q = k * np.hypot(x, y)
        qs = np.where(q < 1e-8, 1e-8, q)
        return np.where(q < 1e-8, 1.0, (2 * j1(qs) / qs) ** 2)
    return _kernel(prof, radius, ss=8)


def exp_kernel(scale, radius):
    return _kernel(lambda x, y: np.exp(-np.hypot(x, y) / scale), radius, ss=4)


def lorentz_kernel(gamma, radius, taper_from):
    def prof(x, y):
        r = np.hypot(x, y)
        t = np.clip((r - taper_from) / (radius - taper_from), 0, 1)
        return 1.0 / (1 + (r / gamma) ** 2) * 0.5 * (1 + np.cos(np.pi * t))
    return _kernel(prof, radius, ss=4)


def elliptical_gauss_kernel(sig_r, sig_t, psi, radius):
    c, s = np.cos(psi), np.sin(psi)
    def prof(x, y):
        a = x * c + y * s      # along the radial direction psi
        b = -x * s + y * c     # tangential
        return np.exp(-0.5 * (a * a / sig_r**2 + b * b / sig_t**2))
    return _kernel(prof, radius, ss=6)


class ConvPSF:
    """Shift-invariant PSF applied by FFT convolution (zero outside the frame)."""

    def __init__(self, kernel):
        self.kernel = kernel / kernel.sum()

    def apply(self, img):
        return fftconvolve(img, self.kernel, mode="same")


class VaryingAstigPSF:
    """(1 - wh) x elliptical Gaussian core varying with image radius + wh x Lorentzian halo.

    The core is applied by *scatter* interpolation between node PSFs: the image is split into
    weighted copies w_k(x) img(x) (bilinear weights in image radius rho and in the radial
    orientation psi mod pi, summing to 1 at every pixel), each copy is convolved with its node
    kernel, and the results are summed. Each source pixel therefore spreads exactly its own
    energy, so the PSF is energy preserving and does not move centroids.
    """

    def __init__(self, cx, cy, rho_edge, sig0, sig_edge_r, halo_weight, halo_gamma,
                 halo_radius, halo_taper_from, h=512, w=512, n_rho=6, n_psi=12, kr=10):
        self.cx, self.cy, self.rho_edge = cx, cy, rho_edge
        self.sig0, self.sig_edge_r = sig0, sig_edge_r
        self.wh = halo_weight
        self.halo = lorentz_kernel(halo_gamma, halo_radius, halo_taper_from)
        self.kr = kr
        self.rho_nodes = np.linspace(0, rho_edge, n_rho)
        self.psi_nodes = np.arange(n_psi) * np.pi / n_psi
        self.kernels = {}
        for i, rn in enumerate(self.rho_nodes):
            sr = self.sig_r(rn)
            for j, pn in enumerate(self.psi_nodes):
                self.kernels[i, j] = elliptical_gauss_kernel(sr, sig0, pn, kr)
        vv, uu = np.mgrid[0:h, 0:w].astype(float)
        rho = np.hypot(uu - cx, vv - cy)
        psi = np.mod(np.arctan2(vv - cy, uu - cx), np.pi)
        fr = np.clip(rho / rho_edge * (n_rho - 1), 0, n_rho - 1 - 1e-9)
        i0 = np.floor(fr).astype(int); ar = fr - i0
        fp = psi / np.pi * n_psi
        j0 = np.floor(fp).astype(int) % n_psi; ap = fp - np.floor(fp)
        self.weights = {}
        for di, wr in ((0, 1 - ar), (1, ar)):
            for dj, wp in ((0, 1 - ap), (1, ap)):
                ii, jj = i0 + di, (j0 + dj) % n_psi
                ww = wr * wp
                for i in np.unique(ii):
                    for j in np.unique(jj[ii == i]):
                        m = (ii == i) & (jj == j)
                        W = self.weights.setdefault((i, j), np.zeros((h, w)))
                        W[m] += ww[m]
        tot = sum(self.weights.values())
        assert np.allclose(tot, 1.0)

    def sig_r(self, rho):
        return self.sig0 + (self.sig_edge_r - self.sig0) * (rho / self.rho_edge) ** 2

    def apply(self, img, bbox=None):
        h, w = img.shape
        if bbox is None:
            y0, y1, x0, x1 = 0, h, 0, w
        else:
            x0, y0, x1, y1 = bbox
            p = self.kr + 1
            x0, y0, x1, y1 = max(0, x0 - p), max(0, y0 - p), min(w, x1 + p), min(h, y1 + p)
        sub = img[y0:y1, x0:x1]
        out_core = np.zeros_like(sub)
        for key, W in self.weights.items():
            Ws = W[y0:y1, x0:x1]
            if not Ws.any():
                continue
            src = sub * Ws
            if not src.any():
                continue
            out_core += cv2.filter2D(src, -1, self.kernels[key], borderType=cv2.BORDER_CONSTANT)
        core = np.zeros_like(img)
        core[y0:y1, x0:x1] = out_core
        return (1 - self.wh) * core + self.wh * fftconvolve(img, self.halo, mode="same")
