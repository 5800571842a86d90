"""Own implementations of the two OpenCV lens models (forward and inverse).

Kannala-Brandt (cv2.fisheye):  theta = atan2(r, z) (extended past 90 deg),
    theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8),
    x' = theta_d x/r, y' = theta_d y/r,  u = fx (x' + alpha y') + cx, v = fy y' + cy
Mei / CMei (cv2.omnidir):  Xs = X/|X|, x = xs/(zs+xi), y = ys/(zs+xi),
    radial k1 k2 + tangential p1 p2 (OpenCV order D = [k1, k2, p1, p2]),
    u = fx xd + s yd + cx, v = fy yd + cy
Inverses are solved numerically (Newton / fixed point); nothing is taken from OpenCV
except for the cross-checks in checks.py.
"""
import numpy as np


class KBLens:
    model = "fisheye"

    def __init__(self, fx, fy, cx, cy, D, theta_max_deg, skew=0.0, w=512, h=512):
        self.fx, self.fy, self.cx, self.cy, self.skew = fx, fy, cx, cy, skew
        self.D = np.asarray(D, float)
        self.theta_max = np.radians(theta_max_deg)
        self.w, self.h = w, h
        # domain where theta_d(theta) is strictly increasing (model invertible)
        t = np.linspace(0, np.pi, 200001)
        dd = self._dthetad(t)
        bad = np.nonzero(dd <= 1e-3)[0]
        self.theta_lim = t[bad[0] - 1] if len(bad) else np.pi
        self.theta_lim = min(self.theta_lim, self.theta_max + np.radians(8))
        assert self.theta_lim > self.theta_max, "distortion not monotonic over the field"
        self.thetad_lim = self.thetad(self.theta_lim)

    @property
    def K(self):
        return np.array([[self.fx, self.skew * self.fx, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def thetad(self, t):
        k1, k2, k3, k4 = self.D
        t2 = t * t
        return t * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _dthetad(self, t):
        k1, k2, k3, k4 = self.D
        t2 = t * t
        return 1 + 3 * k1 * t2 + 5 * k2 * t2**2 + 7 * k3 * t2**3 + 9 * k4 * t2**4

    def project(self, d):
        d = np.asarray(d, float)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        r = np.hypot(x, y)
        th = np.arctan2(r, z)
        td = self.thetad(th)
        s = np.where(r > 1e-15, td / np.maximum(r, 1e-300), 1.0 / np.maximum(z, 1e-300))
        xp, yp = x * s, y * s
        u = self.fx * (xp + self.skew * yp) + self.cx
        v = self.fy * yp + self.cy
        return np.stack([u, v], -1)

    def unproject(self, uv):
        uv = np.asarray(uv, float)
        yp = (uv[..., 1] - self.cy) / self.fy
        xp = (uv[..., 0] - self.cx) / self.fx - self.skew * yp
        td = np.hypot(xp, yp)
        valid = td < self.thetad_lim
        tdc = np.minimum(td, self.thetad_lim)
        th = tdc.copy()
        for _ in range(30):
            th = th - (self.thetad(th) - tdc) / self._dthetad(th)
            th = np.clip(th, 0, self.theta_lim)
        st = np.sin(th)
        s = np.where(td > 1e-15, st / np.maximum(td, 1e-300), 1.0)
        d = np.stack([xp * s, yp * s, np.cos(th)], -1)
        return d, valid, th


class MeiLens:
    model = "omnidir"

    def __init__(self, fx, fy, cx, cy, xi, D, theta_max_deg, skew=0.0, w=512, h=512):
        self.fx, self.fy, self.cx, self.cy, self.skew, self.xi = fx, fy, cx, cy, skew, xi
        self.D = np.asarray(D, float)
        self.theta_max = np.radians(theta_max_deg)
        self.w, self.h = w, h
        # Mei lifting is defined while cos(theta) > -1/xi; keep a margin
        self.theta_lim = min(np.arccos(-1.0 / xi) if xi > 1 else np.pi / 2 + 0.0,
                             self.theta_max + np.radians(8))
        self.r2_lim = (np.sin(self.theta_lim) / (np.cos(self.theta_lim) + xi)) ** 2

    @property
    def K(self):
        return np.array([[self.fx, self.skew, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def _distort(self, x, y):
        k1, k2, p1, p2 = self.D
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 * r2
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return xd, yd

    def project(self, d):
        d = np.asarray(d, float)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        den = d[..., 2] + self.xi
        x, y = d[..., 0] / den, d[..., 1] / den
        xd, yd = self._distort(x, y)
        return np.stack([self.fx * xd + self.skew * yd + self.cx, self.fy * yd + self.cy], -1)

    def unproject(self, uv):
        uv = np.asarray(uv, float)
        yd = (uv[..., 1] - self.cy) / self.fy
        xd = (uv[..., 0] - self.cx - self.skew * yd) / self.fx
        # Newton on the 2x2 distortion map, started at the distorted point
        k1, k2, p1, p2 = self.D
        x, y = xd.copy(), yd.copy()
        for _ in range(25):
            fx_, fy_ = self._distort(x, y)
            ex, ey = fx_ - xd, fy_ - yd
            r2 = x * x + y * y
            rad = 1 + k1 * r2 + k2 * r2 * r2
            drad = 2 * k1 + 4 * k2 * r2  # d rad / d(r2)
            a = rad + x * drad * 2 * x + 2 * p1 * y + p2 * 6 * x
            b = x * drad * 2 * y + 2 * p1 * x + p2 * 2 * y
            c = y * drad * 2 * x + p1 * 2 * x + 2 * p2 * y
            e = rad + y * drad * 2 * y + p1 * 6 * y + 2 * p2 * x
            det = a * e - b * c
            x = x - (e * ex - b * ey) / det
            y = y - (-c * ex + a * ey) / det
        r2 = x * x + y * y
        valid = r2 < self.r2_lim
        r2c = np.minimum(r2, self.r2_lim)
        xi = self.xi
        mu = (xi + np.sqrt(np.maximum(1 + r2c * (1 - xi * xi), 0))) / (1 + r2c)
        d = np.stack([mu * x, mu * y, mu - xi], -1)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        th = np.arccos(np.clip(d[..., 2], -1, 1))
        valid &= th <= self.theta_lim
        return d, valid, th
