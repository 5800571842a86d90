"""The three cases: lenses, PSFs, lights (probe frame), noise, exposures."""
import numpy as np
from lenses import KBLens, MeiLens
from psfs import ConvPSF, VaryingAstigPSF, moffat_kernel, airy_kernel, exp_kernel


def sph(theta_deg, phi_deg):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


def rodrigues(axis, ang_deg):
    a = np.asarray(axis, float); a = a / np.linalg.norm(a)
    t = np.radians(ang_deg)
    Kx = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * Kx + (1 - np.cos(t)) * Kx @ Kx


def tangent_basis(c):
    c = c / np.linalg.norm(c)
    t = np.array([0.0, 0.0, 1.0]) if abs(c[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(c, t); e1 /= np.linalg.norm(e1)
    return e1, np.cross(c, e1)


def offset_dir(c, ang_deg, psi_deg):
    """Direction at angular distance ang from c, toward azimuth psi in c's tangent plane."""
    e1, e2 = tangent_basis(c)
    a, p = np.radians(ang_deg), np.radians(psi_deg)
    return np.cos(a) * c + np.sin(a) * (np.cos(p) * e1 + np.sin(p) * e2)


# ---------------------------------------------------------------- case 1
def case_moffat_sizes():
    N = 22
    lens = KBLens(fx=144.6, fy=144.3, cx=253.8, cy=257.2,
                  D=[0.012, -0.004, 0.0009, -0.0001], theta_max_deg=95.0)
    fwhm, beta, kr = 2.0, 2.2, 64
    kern, alpha = moffat_kernel(fwhm, beta, kr)
    psf = ConvPSF(kern)
    # moving light: small-circle arc about an axis 55 deg from its start, speed 2.1-3.9 deg/frame
    d0 = sph(28.0, -150.0)
    axis = offset_dir(d0, 55.0, 200.0)
    speeds = 3.0 + 0.9 * np.sin(2 * np.pi * np.arange(N) / (N - 1))
    cum = np.concatenate([[0.0], np.cumsum(speeds[:-1])])
    sin_a = np.sin(np.radians(55.0))

    def lights(f):
        dm = rodrigues(axis, cum[f] / sin_a) @ d0
        return [
            dict(index=0, intensity=1.0, radius_deg=0.5, d=dm),
            dict(index=1, intensity=0.6, radius_deg=1.5, d=sph(78.0, 40.0)),
            dict(index=2, intensity=0.3, radius_deg=1.0, d=sph(42.0, 105.0)),
            dict(index=3, intensity=0.1, radius_deg=0.7, d=sph(57.0, -35.0)),
        ]

    return dict(
        name="moffat_sizes", frames=N, lens=lens, R=np.eye(3), psf=psf,
        psf_desc=dict(kind="moffat", fwhm_px=fwhm, beta=beta, alpha_px=alpha,
                      kernel_radius_px=kr,
                      note="I(r) = (1 + (r/alpha)^2)^-beta, integrated over each kernel pixel "
                           "(8x8), truncated at the kernel radius, normalised to sum 1; "
                           "shift invariant, FFT convolution, zero outside the frame"),
        lights=lights, moving="light 0: small-circle arc, 2.1-3.9 deg/frame",
        energy_per_unit_intensity=2.4e-3, write_circle=True,
        noise=dict(full_well_e=12000.0, read_noise_e=3.0), hot_pixels=7, seed=1101,
        room=dict(c=[0.5, -0.30, 0.12, -0.10, 0.08, 0.05], tint=[1.0, 0.93, 0.82]),
    )


# ---------------------------------------------------------------- case 2
def case_airy_veil():
    N = 20
    lens = MeiLens(fx=290.2, fy=289.6, cx=256.6, cy=255.3, xi=1.2,
                   D=[-0.04, 0.006, 0.0006, -0.0004], theta_max_deg=92.5)
    R = rodrigues([0.3, -0.8, 0.5], 40.0)
    zero_px, veil_w, veil_s, kr = 2.5, 0.08, 25.0, 200
    kern = (1 - veil_w) * airy_kernel(zero_px, kr) + veil_w * exp_kernel(veil_s, kr)
    psf = ConvPSF(kern)
    mid = sph(60.0, 110.0)

    def lights(f):
        sep = 8.0 - 2.0 * f / (N - 1)          # pair separation 8 -> 6 deg
        psi = 30.0 + 4.0 * f                   # pair axis turns 4 deg/frame
        d0 = rodrigues([0, 0, 1], 4.8 * f) @ sph(12.0, 30.0)   # ~1 deg/frame on the sphere
        return [
            dict(index=0, intensity=1.0, radius_deg=0.8, d=d0),
            dict(index=1, intensity=0.8, radius_deg=1.0, d=offset_dir(mid, sep / 2, psi)),
            dict(index=2, intensity=0.4, radius_deg=1.2, d=offset_dir(mid, sep / 2, psi + 180)),
            dict(index=3, intensity=0.15, radius_deg=1.1, d=sph(85.0, -70.0)),
            dict(index=4, intensity=0.05, radius_deg=0.9, d=sph(30.0, -125.0)),
        ]

    return dict(
        name="airy_veil", frames=N, lens=lens, R=R, psf=psf,
        psf_desc=dict(kind="airy+veil", airy_first_zero_px=zero_px,
                      airy_weight=1 - veil_w, veil_weight=veil_w, veil_exp_scale_px=veil_s,
                      kernel_radius_px=kr,
                      note="(1-w) x jinc^2 (2 J1(q)/q)^2, q = 3.8317 r / first_zero, + w x "
                           "exp(-r/scale); each integrated over kernel pixels, truncated at the "
                           "kernel radius, normalised to sum 1; FFT convolution, zero outside "
                           "the frame"),
        lights=lights, moving="light 0 circles the axis at 12 deg (~1 deg/frame); pair 1-2 "
                              "about (60, 110) deg, separation 8 -> 6 deg, axis turning 4 deg/frame",
        energy_per_unit_intensity=3.0e-3, write_circle=True,
        noise=dict(full_well_e=30000.0, read_noise_e=7.0), hot_pixels=5, seed=2202,
        room=dict(c=[0.45, -0.25, -0.10, 0.15, -0.06, 0.10], tint=[0.85, 0.95, 1.0]),
    )


# ---------------------------------------------------------------- case 3
def case_astig_edge():
    N = 24
    lens = KBLens(fx=180.9, fy=181.4, cx=257.1, cy=254.6,
                  D=[-0.07, 0.012, -0.004, 0.0005], theta_max_deg=90.0)
    R = rodrigues([-0.6, 0.2, 0.77], 70.0)
    rho_edge = float(np.hypot(*(lens.project(sph(90.0, 0.0)) - [lens.cx, lens.cy])))
    psf = VaryingAstigPSF(lens.cx, lens.cy, rho_edge, sig0=1.2, sig_edge_r=2.0,
                          halo_weight=0.12, halo_gamma=3.0, halo_radius=48, halo_taper_from=32)

    def lights(f):
        a = f / (N - 1)
        return [
            dict(index=0, intensity=1.0, radius_deg=1.0, d=sph(62.0 + 18.0 * a, -40.0 + 40.0 * a)),
            dict(index=1, intensity=0.5, radius_deg=2.0, d=sph(74.0, 140.0)),
            dict(index=2, intensity=0.35, radius_deg=1.5, d=sph(18.0, -110.0)),
            dict(index=3, intensity=0.2, radius_deg=1.2, d=sph(45.0, 50.0 + 3.0 * f)),
        ]

    return dict(
        name="astig_edge", frames=N, lens=lens, R=R, psf=psf,
        psf_desc=dict(kind="varying elliptical gaussian core + lorentzian halo",
                      core_sigma_tangential_px=1.2, core_sigma_radial_px_centre=1.2,
                      core_sigma_radial_px_edge=2.0, core_kernel_radius_px=10,
                      core_sigma_radial_law="1.2 + 0.8 (rho/rho_edge)^2, rho = pixel distance "
                                            "from (cx, cy), rho_edge = radius of 90 deg",
                      rho_edge_px=rho_edge, nodes_rho=6, nodes_orientation=12,
                      halo_weight=0.12, halo_lorentz_gamma_px=3.0, halo_radius_px=48,
                      halo_taper_from_px=32,
                      note="core: scatter interpolation, bilinear in rho and in radial orientation "
                           "(mod 180 deg) between 6 x 12 node kernels (each sums to 1); halo: "
                           "1/(1+(r/gamma)^2), cosine-tapered to 0 between 32 and 48 px, sum 1, "
                           "shift invariant; total = 0.88 core + 0.12 halo; zero outside frame"),
        lights=lights, moving="light 0 moves from (62,-40) to (80,0) deg (theta,phi); light 3 "
                              "circles at 45 deg, 3 deg/frame in phi",
        energy_per_unit_intensity=3.8e-3, write_circle=False,
        noise=dict(full_well_e=8000.0, read_noise_e=2.5), hot_pixels=9, seed=3303,
        room=dict(c=[0.55, -0.20, 0.05, -0.12, 0.10, -0.08], tint=[1.0, 0.97, 0.9]),
    )


CASES = {"moffat_sizes": case_moffat_sizes, "airy_veil": case_airy_veil,
         "astig_edge": case_astig_edge}
