"""Volumes from a pixelised median-plane image, as the experiments measured them (Eq. 1).

The region of a domain in the median plane (both sides of the axis) is rasterised on
square pixels of area a_p = h^2; each pixel, revolved about the vertical centre line,
is a torus of volume 2 pi r_k a_p, and summing over the full plane counts every torus
twice: V ~ pi a_p sum_k r_k (Stracuzzi et al., Eq. 1).
"""
from __future__ import annotations

import numpy as np
from matplotlib.path import Path as MPath


def rasterise(outline, pixel_size: float, origin=(0.0, 0.0)):
    """Pixels of the median-plane image inside a closed outline (2, n) of the half plane
    r >= 0, mirrored to r < 0. Returns pixel-centre radii |x| of the pixels inside."""
    h = float(pixel_size)
    r, z = np.asarray(outline, dtype=float)
    full = np.concatenate([np.stack([r, z], 1), np.stack([-r[::-1], z[::-1]], 1)])
    path = MPath(full)
    x0, z0 = origin
    xs = x0 + h * (np.arange(np.floor((full[:, 0].min() - x0) / h) - 1, np.ceil((full[:, 0].max() - x0) / h) + 1) + 0.5)
    zs = z0 + h * (np.arange(np.floor((full[:, 1].min() - z0) / h) - 1, np.ceil((full[:, 1].max() - z0) / h) + 1) + 0.5)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    inside = path.contains_points(np.column_stack([X.ravel(), Z.ravel()]))
    return np.abs(X.ravel()[inside])


def torus_volume(radii, pixel_size: float) -> float:
    """Eq. 1: V = pi a_p sum r_k."""
    return float(np.pi * pixel_size**2 * np.sum(radii))


def region_volume(outline, pixel_size: float, origin=(0.0, 0.0), hole=None) -> float:
    """Volume of the domain bounded by ``outline`` (minus ``hole``) by Eq. 1."""
    v = torus_volume(rasterise(outline, pixel_size, origin), pixel_size)
    if hole is not None:
        v -= torus_volume(rasterise(hole, pixel_size, origin), pixel_size)
    return v
