"""A photometric-stereo capture made in the tests: a Lambertian sphere seen orthographically under
distant lights on a cone in front of it (as a dome holds them), each light with its own RGB
intensity, stored as a DiLiGenT-style folder of 16-bit PNGs, so every unit-light image is known."""

import numpy as np

from vidcomp.io import write_image

SIZE = 48


def sphere_normals(size=SIZE):
    """Unit normals of a sphere filling the frame, DiLiGenT's frame (z towards the camera); NaN off it."""
    c = (np.arange(size) + 0.5) / size * 2 - 1
    x, y = np.meshgrid(c, -c)
    z2 = 1 - x * x - y * y
    n = np.stack([x, y, np.sqrt(np.clip(z2, 0, None))], -1)
    n[z2 <= 0.02] = np.nan
    return n


def cone_directions(rings=(15, 30, 45), per_ring=(6, 10, 14)):
    """Unit directions in DiLiGenT's frame on rings about the viewing axis (towards the camera)."""
    out = [[0.0, 0.0, 1.0]]
    for theta, n in zip(rings, per_ring):
        t = np.radians(theta)
        for k in range(n):
            p = 2 * np.pi * (k + 0.5 * (theta == 30)) / n
            out.append([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
    return np.array(out)


def shading(dirs, albedo=(0.5, 0.4, 0.3)):
    """(N, H, W, 3) unit-light Lambertian images, 0 off the sphere."""
    n = np.nan_to_num(sphere_normals())
    return np.clip(np.einsum("hwc,nc->nhw", n, dirs), 0, None)[..., None] * np.array(albedo)


def make_capture(root, *, dirs=None, intensities=None, scale=0.8, noise=0.0):
    """A DiLiGenT-style folder; returns (directions, intensities, unit-light images).

    ``scale``: the unit-light images' peak (above 1 / intensity the stored samples clip at 65535);
    ``noise``: standard deviation of Gaussian noise added to the stored values (of full scale 1).
    """
    dirs = cone_directions() if dirs is None else dirs
    rng = np.random.default_rng(1)
    inten = rng.uniform(0.8, 1.6, (len(dirs), 3)) if intensities is None else intensities
    unit = shading(dirs) * scale
    root.mkdir(parents=True, exist_ok=True)
    names = []
    for k in range(len(dirs)):
        name = f"{k + 1:03d}.png"
        stored = unit[k] * inten[k] + noise * rng.standard_normal(unit[k].shape)
        write_image(root / name, np.clip(stored, 0, 1), pixel_format="uint16", transfer="linear")
        names.append(name)
    (root / "filenames.txt").write_text("\n".join(names) + "\n")
    np.savetxt(root / "light_directions.txt", dirs, fmt="%.6f")
    np.savetxt(root / "light_intensities.txt", inten, fmt="%.6f")
    write_image(root / "mask.png", np.repeat(np.isfinite(sphere_normals()[..., :1]), 3, axis=2).astype(np.float32),
                transfer="srgb")
    return dirs, inten, unit
