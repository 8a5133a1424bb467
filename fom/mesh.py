"""Meridian-section meshes of the oocyte: ooplasm (OP) core and zona pellucida (ZP) shell.

Built from the specimen geometry (outer diameter D, zona thickness t_ZP), so geometry is
an input. Axisymmetric about z; coordinates (r, z) in µm, cell centre at the origin.

* ``case="compression"``: the quarter r >= 0, z >= 0 (symmetry plane z = 0).
* ``case="indentation"``: the half r >= 0 (all z).

Construction (deterministic, structured):
* the OP quarter disc is a tensor grid of the unit square mapped onto it by the
  elliptical-grid ("squircle") map, with grid lines chosen so that the arc nodes are
  equally spaced in angle on each half of the arc: ``n_eq`` cells on the half next to the
  equator (0-45 degrees from the symmetry plane) and ``n_pole`` on the half next to the
  pole (45-90 degrees);
* the ZP annulus is a structured polar grid on the same n_eq + n_pole arc divisions with m layers,
  graded through the thickness by equidistributing a density that clusters layers at the
  steep part of the inclination profile (Eq. 6, t^ = 0.628) and at the loaded surface.

The mesh carries subdomains ``zp``/``op`` and boundary facets ``outer`` (ZP surface),
``interface`` (ZP-OP), ``axis`` (r = 0) and, for compression, ``symmetry`` (z = 0).
"""
from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
from skfem import MeshTri, MeshTri2

from oomech.errors import InputError

#: (arc cells on the equator half, arc cells on the pole half, ZP layers) of each level.
#: "graded" keeps the default mesh's equator half and layers and halves the pole half:
#: under compression and indentation the mesh error sits where the ZP bulges at the
#: equator, not under the platens (docs/studies/2026-12-22-mesh-grading.md). "xcoarse"
#: (two ZP layers) is for tests of workflows on the FOM's own discrete answer, not for answers.
#: "graded-layers" doubles graded's ZP layers: at the soft large corner of the reference box
#: (c0 8 kPa, D 154 um, t_ZP 12.85 um) graded is 2.2 % of the peak force from the fine
#: mesh, graded-layers 0.6 %, and more arc cells do not help
#: (docs/studies/2026-12-24-soft-corner-fine-reference.md)
LEVELS = {"xcoarse": (4, 4, 2), "coarse": (8, 8, 4), "default": (16, 16, 8), "fine": (32, 32, 16),
          "graded": (16, 8, 8), "graded-fine": (32, 16, 16), "graded-layers": (16, 8, 16),
          "graded-layers-fine": (32, 16, 32)}
#: each level's refinement (every cell halved in both directions), for mesh-error estimates
FINER = {"xcoarse": "coarse", "coarse": "default", "default": "fine", "graded": "graded-fine",
         "graded-layers": "graded-layers-fine"}
#: the level ``simulate()``, ``oomech simulate``, a campaign spec without ``mesh`` and the
#: FOM route of a calibration take when none is named ("graded" before FOM revision 4)
DEFAULT_LEVEL = "graded-layers"
CASES = ("compression", "indentation")


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Specimen geometry in µm."""

    D: float = 142.71
    t_zp: float = 14.43
    nucleus_radius: float = 12.5

    @property
    def R_out(self) -> float:
        return 0.5 * self.D

    @property
    def R_in(self) -> float:
        return 0.5 * self.D - self.t_zp

    def check(self) -> "Geometry":
        if not (np.isfinite(self.D) and 10.0 <= self.D <= 1000.0):
            raise InputError("D", f"allowed range is [10, 1000] um, got {self.D!r}")
        if not (np.isfinite(self.t_zp) and 0.0 < self.t_zp < 0.4 * self.D):
            raise InputError("t_zp", f"allowed range is (0, 0.4 D) = (0, {0.4 * self.D:g}) um, got {self.t_zp!r}")
        return self


@dataclasses.dataclass(frozen=True)
class CellMesh:
    """A tagged triangle mesh (vertices only; higher-order nodes come from the spaces)."""

    case: str
    level: str
    geometry: Geometry
    p: np.ndarray                       # (2, n_vertices)
    t: np.ndarray                       # (3, n_triangles), counter-clockwise
    zp: np.ndarray                      # triangle indices of the ZP
    op: np.ndarray                      # triangle indices of the OP

    def skfem(self):
        """The quadratic (isoparametric) scikit-fem mesh, tags attached.

        Edges whose end vertices lie on one circle about the centre (the ZP layers, the
        ZP-OP interface and the outer surface) get their mid-nodes on that circle, so
        the curved surfaces are represented to third order, not as polygons.
        """
        m1 = MeshTri(self.p, self.t, sort_t=False)
        m = MeshTri2.from_mesh(m1)
        if self.case == "column":
            bnd = _classify_boundary(m, self)
            return m.with_subdomains({"zp": self.zp, "op": self.op}).with_boundaries(bnd)
        rad = np.hypot(self.p[0], self.p[1])
        f = m.facets
        on_circle = np.abs(rad[f[0]] - rad[f[1]]) < 1e-9 * self.geometry.R_out
        fi = np.nonzero(on_circle)[0]
        dofs = self.p.shape[1] + fi            # MeshTri2 doflocs: vertices, then facet mid-nodes
        doflocs = m.doflocs.copy()
        ang = np.arctan2(self.p[1][f[:, fi]], self.p[0][f[:, fi]]).mean(axis=0)
        doflocs[:, dofs] = rad[f[0, fi]] * np.stack([np.cos(ang), np.sin(ang)])
        m = replace(m, doflocs=doflocs)
        bnd = _classify_boundary(m, self)
        return m.with_subdomains({"zp": self.zp, "op": self.op}).with_boundaries(bnd)

    @property
    def n_vertices(self) -> int:
        return self.p.shape[1]


def thickness_grading(m: int, focus: float = 0.628, width: float = 0.08) -> np.ndarray:
    """m+1 normalised radial positions t^ in [0, 1], denser near ``focus`` and near 1."""
    x = np.linspace(0.0, 1.0, 2001)
    dens = 1.0 + 2.0 * np.exp(-(((x - focus) / width) ** 2)) + 1.5 * np.exp(-(((1.0 - x) / 0.12) ** 2))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(x))])
    return np.interp(np.linspace(0.0, cum[-1], m + 1), cum, x)


def finer(level: str) -> str:
    """The refinement of ``level`` (each halves the element size: twice the arc cells and
    ZP layers), for a mesh-refinement study."""
    if level not in FINER:
        raise InputError("mesh", f"must be one of {', '.join(FINER)} (a level with a finer one), got {level!r}")
    return FINER[level]


def refinements(level: str) -> list[str]:
    """The levels reached from ``level`` by successive refinement, nearest first."""
    out = []
    while level in FINER:
        level = FINER[level]
        out.append(level)
    return out


def build(case: str = "compression", geometry: Geometry | None = None, level: str = "default",
          n: int | None = None, m: int | None = None, n_pole: int | None = None) -> CellMesh:
    """The mesh of ``case`` at a named ``level``, or with ``n`` arc cells on the equator
    half, ``n_pole`` (default ``n``) on the pole half and ``m`` ZP layers."""
    geometry = (geometry or Geometry()).check()
    if case not in CASES:
        raise InputError("case", f"must be one of {', '.join(CASES)}, got {case!r}")
    if n is None or m is None:
        if level not in LEVELS:
            raise InputError("mesh", f"must be one of {', '.join(LEVELS)}, got {level!r}")
        n, n_pole, m = LEVELS[level]
    n_pole = n if n_pole is None else n_pole
    for name, v in (("n", n), ("n_pole", n_pole), ("m", m)):
        if not (isinstance(v, (int, np.integer)) and v >= 1):
            raise InputError(f"mesh.{name}", f"must be a positive integer, got {v!r}")
    p, t, zp, op = _quarter(geometry, int(n), int(n_pole), int(m))
    if case == "indentation":
        p, t, zp, op = _mirror(p, t, zp, op)
    return CellMesh(case, level, geometry, p, t, zp, op)


def column(radius: float = 10.0, height: float = 14.43, base: float = 2.0, nr: int = 2, nz: int = 16) -> CellMesh:
    """A confined-compression column for verification (Terzaghi): ZP on 0 <= z <= height,
    a thin ooplasm layer on -base <= z <= 0 which, confined and incompressible, acts as
    the rigid impermeable base. Boundaries: ``outer`` = top (z = height), ``symmetry`` =
    bottom (z = -base), ``axis`` (r = 0), ``interface`` (z = 0). Geometry D = height."""
    r = np.linspace(0.0, radius, nr + 1)
    z_op = np.linspace(-base, 0.0, 3)
    z_zp = np.linspace(0.0, height, nz + 1)
    zs = np.concatenate([z_op, z_zp[1:]])
    R, Z = np.meshgrid(r, zs, indexing="ij")
    ids = np.arange(R.size).reshape(R.shape)
    tris, in_zp = [], []
    for i in range(nr):
        for j in range(len(zs) - 1):
            v00, v10, v01, v11 = ids[i, j], ids[i + 1, j], ids[i, j + 1], ids[i + 1, j + 1]
            tris += [(v00, v10, v11), (v00, v11, v01)]
            in_zp += [zs[j] >= 0.0] * 2
    p = np.stack([R.ravel(), Z.ravel()])
    t = _ccw(p, np.array(tris, dtype=int).T)
    in_zp = np.array(in_zp)
    geo = Geometry(D=float(height), t_zp=float(height) * 0.39)
    return CellMesh("column", f"column-{nr}x{nz}", geo, p, t, np.nonzero(in_zp)[0], np.nonzero(~in_zp)[0])


def _quarter(geo: Geometry, n: int, n_pole: int, m: int):
    Ri, Ro = geo.R_in, geo.R_out
    # OP: tensor grid, coordinates sqrt(2) sin(alpha) so that arc nodes are equiangular on
    # each half: X = 1 (i = n_pole) is the equator half, the node at j lies at angle
    # alpha_j from the symmetry plane; Y = 1 (j = n) is the pole half, the node at i at
    # angle alpha_i from the axis
    a_eq = np.sqrt(2.0) * np.sin(np.linspace(0.0, np.pi / 4.0, n + 1))
    a_pole = np.sqrt(2.0) * np.sin(np.linspace(0.0, np.pi / 4.0, n_pole + 1))
    X, Y = np.meshgrid(a_pole, a_eq, indexing="ij")               # (i, j)
    r = Ri * X * np.sqrt(1.0 - Y**2 / 2.0)
    z = Ri * Y * np.sqrt(1.0 - X**2 / 2.0)
    op_id = np.arange((n_pole + 1) * (n + 1)).reshape(n_pole + 1, n + 1)
    pts = [np.stack([r.ravel(), z.ravel()])]
    tris_op = []
    for i in range(n_pole):
        for j in range(n):
            v00, v10, v01, v11 = op_id[i, j], op_id[i + 1, j], op_id[i, j + 1], op_id[i + 1, j + 1]
            if (i + j) % 2 == 0:
                tris_op += [(v00, v10, v11), (v00, v11, v01)]
            else:
                tris_op += [(v00, v10, v01), (v10, v11, v01)]
    # arc of the OP from angle 0 (on z = 0) to pi/2 (on the axis)
    arc = [op_id[n_pole, j] for j in range(n + 1)] + [op_id[i, n] for i in range(n_pole - 1, -1, -1)]
    if n_pole == n:                 # one spacing (the same floating-point nodes as one linspace)
        ang = np.linspace(0.0, np.pi / 2.0, 2 * n + 1)
    else:
        ang = np.concatenate([np.linspace(0.0, np.pi / 4.0, n + 1), np.linspace(np.pi / 4.0, np.pi / 2.0, n_pole + 1)[1:]])
    na = ang.size
    rho = Ri + geo.t_zp * thickness_grading(m)
    nv = pts[0].shape[1]
    ring = np.empty((m + 1, na), dtype=int)
    ring[0] = arc
    layer_pts = []
    for k in range(1, m + 1):
        ring[k] = nv + np.arange(na)
        nv += na
        layer_pts.append(np.stack([rho[k] * np.cos(ang), rho[k] * np.sin(ang)]))
    pts = np.concatenate(pts + layer_pts, axis=1)
    # snap exact boundary values
    pts[0, np.abs(pts[0]) < 1e-12 * Ro] = 0.0
    pts[1, np.abs(pts[1]) < 1e-12 * Ro] = 0.0
    tris_zp = []
    for k in range(m):
        for i in range(na - 1):
            v00, v10, v01, v11 = ring[k, i], ring[k, i + 1], ring[k + 1, i], ring[k + 1, i + 1]
            if (i + k) % 2 == 0:
                tris_zp += [(v00, v10, v11), (v00, v11, v01)]
            else:
                tris_zp += [(v00, v10, v01), (v10, v11, v01)]
    t = np.array(tris_op + tris_zp, dtype=int).T
    t = _ccw(pts, t)
    n_op = len(tris_op)
    return pts, t, np.arange(n_op, t.shape[1]), np.arange(n_op)


def _ccw(p, t):
    x, y = p[0][t], p[1][t]
    area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    if np.any(np.abs(area2) < 1e-14 * np.max(np.abs(p)) ** 2):
        raise RuntimeError("degenerate triangle in mesh construction")
    t = t.copy()
    flip = area2 < 0
    t[1, flip], t[2, flip] = t[2, flip].copy(), t[1, flip].copy()
    return t


def _mirror(p, t, zp, op):
    """Reflect the quarter in z = 0 and merge the shared nodes."""
    nv = p.shape[1]
    on_plane = np.nonzero(p[1] == 0.0)[0]
    others = np.setdiff1d(np.arange(nv), on_plane)
    new_index = np.arange(nv)
    mirror_index = np.empty(nv, dtype=int)
    mirror_index[on_plane] = on_plane
    mirror_index[others] = nv + np.arange(others.size)
    p2 = np.concatenate([p, p[:, others] * np.array([[1.0], [-1.0]])], axis=1)
    t2 = mirror_index[t][[0, 2, 1]]                 # reflection reverses orientation
    nt = t.shape[1]
    t_all = np.concatenate([new_index[t], t2], axis=1)
    return p2, t_all, np.concatenate([zp, zp + nt]), np.concatenate([op, op + nt])


def _classify_boundary(m, cm: CellMesh):
    geo = cm.geometry
    f = m.boundary_facets()
    if cm.case == "column":
        mid = m.p[:, m.facets[:, f]].mean(axis=1)
        zmax, zmin = m.p[1].max(), m.p[1].min()
        tol = 1e-9 * (zmax - zmin)
        inner = np.nonzero(m.f2t[1] >= 0)[0]
        midi = m.p[:, m.facets[:, inner]].mean(axis=1)
        return {"outer": f[np.abs(mid[1] - zmax) < tol], "symmetry": f[np.abs(mid[1] - zmin) < tol],
                "axis": f[np.abs(mid[0]) < tol], "interface": inner[np.abs(midi[1]) < tol]}
    mid = m.p[:, m.facets[:, f]].mean(axis=1)
    vrad = np.hypot(m.p[0], m.p[1])[m.facets[:, f]]
    tol = 1e-9 * geo.R_out
    out = {
        "outer": f[np.all(np.abs(vrad - geo.R_out) < tol, axis=0)],
        "axis": f[np.abs(mid[0]) < tol],
    }
    if cm.case == "compression":
        out["symmetry"] = f[np.abs(mid[1]) < tol]
    # ZP-OP interface: facets shared by one ZP and one OP triangle
    f2t = m.f2t
    inner = np.nonzero(f2t[1] >= 0)[0]
    is_zp = np.zeros(m.t.shape[1], dtype=bool)
    is_zp[cm.zp] = True
    mixed = inner[is_zp[f2t[0, inner]] != is_zp[f2t[1, inner]]]
    out["interface"] = mixed
    return out
