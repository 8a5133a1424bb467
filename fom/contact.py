"""Rigid, frictionless obstacles and the penalty contact law (MODEL.md §5).

Each obstacle gives the penetration pen(x) of current surface points x = (r, z) with its
first and second derivatives; the penalty energy is eps/2 <pen>^2 per unit reference
surface, so the contact pressure is eps <pen> and the reaction force on the obstacle
along z is the integral of eps <pen> d pen/dz over the surface (full 2 pi).
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Plate:
    """Flat plate z = height; side=+1 above the body (pushes down), -1 below."""

    height: float
    side: int = 1

    def penetration(self, x):
        pen = self.side * (x[..., 1] - self.height)
        d = np.zeros(x.shape)
        d[..., 1] = self.side
        return pen, d, np.zeros(x.shape + (2,))

    def moved(self, height) -> "Plate":
        return dataclasses.replace(self, height=height)


@dataclasses.dataclass(frozen=True)
class Sphere:
    """Rigid sphere of given radius centred on the axis at z = centre."""

    centre: float
    radius: float

    def penetration(self, x):
        d = x.copy()
        d[..., 1] -= self.centre
        dist = np.linalg.norm(d, axis=-1)
        n = d / dist[..., None]
        pen = self.radius - dist
        hess = -(np.eye(2) - n[..., :, None] * n[..., None, :]) / dist[..., None, None]
        return pen, -n, hess

    def moved(self, centre) -> "Sphere":
        return dataclasses.replace(self, centre=centre)


def penalty(obstacle, x, eps, smoothing=0.0, with_dp=False):
    """Contact pressure p(pen), residual density r = p d pen/dx (...,2), dr/dx (...,2,2).

    p = eps <pen> (the paper's penalty). With ``smoothing`` = s > 0 the kink at pen = 0
    is rounded over 0 < pen < s: p = eps pen^2 / (2 s) there and eps (pen - s/2) beyond,
    so p is C1 and Newton's method does not stall on points entering contact. The
    stored energy differs from the sharp law by at most eps s^2/6 per unit area; it
    vanishes as s -> 0 and the force converges with eps like the sharp law.
    """
    pen, d, hess = obstacle.penetration(x)
    on = pen > 0.0
    if smoothing > 0.0:
        ramp = pen < smoothing
        p = np.where(on, np.where(ramp, eps * pen**2 / (2.0 * smoothing), eps * (pen - 0.5 * smoothing)), 0.0)
        dp = np.where(on, np.where(ramp, eps * pen / smoothing, eps), 0.0)
    else:
        p = np.where(on, eps * pen, 0.0)
        dp = np.where(on, eps, 0.0)
    r = p[..., None] * d
    K = dp[..., None, None] * d[..., :, None] * d[..., None, :] + p[..., None, None] * hess
    if with_dp:
        return p, r, K, dp, d
    return p, r, K


def friction(p, dp, d, x, x_n, tangent_n, mu_f, slip_reg):
    """Regularised Coulomb friction (a candidate effect, off at mu_f = 0).

    The slip over the step is ds = (x - x_n) . t_n along the obstacle's tangent t_n at the
    start of the step (plate: radial; sphere: meridian tangent); the traction on the body
    is -mu_f p tanh(ds / slip_reg) t_n, so the dissipated work mu_f p tanh(ds/reg) ds is
    never negative. Returns the residual density r (..., 2) (minus the traction), its
    derivative dr/dx (..., 2, 2) and the work density over the step.
    """
    ds = np.sum((x - x_n) * tangent_n, axis=-1)
    th = np.tanh(ds / slip_reg)
    dth = (1.0 - th ** 2) / slip_reg
    r = (mu_f * p * th)[..., None] * tangent_n
    K = (mu_f * th * dp)[..., None, None] * tangent_n[..., :, None] * d[..., None, :] \
        + (mu_f * p * dth)[..., None, None] * tangent_n[..., :, None] * tangent_n[..., None, :]
    return r, K, mu_f * p * th * ds


def tangent(obstacle, x):
    """Unit tangent of the obstacle surface in the meridian plane at points x (..., 2)."""
    _, d, _ = obstacle.penetration(x)
    t = np.stack([d[..., 1], -d[..., 0]], axis=-1)
    return t / np.linalg.norm(t, axis=-1, keepdims=True)
