"""Derived fields and observables of a solution vector (physics only; no file formats).

* element-mean J of ZP and OP (reference and deformed plots, Figs. 2c/3c);
* the deformed fibre angle along the scan line perpendicular to the load (MODEL.md §7),
  theta_def = acos((1/N) sum_i (m^i . e_R) / lambda_f^i), m^i = F M^i;
* the deformed outline of a tracked nucleus sector (radius 12.5 µm at the loaded pole).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from skfem import Basis, ElementTriP2, MeshTri

from oomech import schema
from oomech.errors import InputError
from oomech.fom import fibres, forms
from oomech.fom import mesh as mesh_mod
from oomech.fom.spaces import Spaces, build_spaces, p2_cells


def element_J(spaces: Spaces, x) -> np.ndarray:
    """Volume-weighted element mean of J, indexed by triangle."""
    nel = spaces.mesh.t.shape[1]
    J = np.empty(nel)
    for blk in (spaces.zp, spaces.op):
        _, F = forms.deformation_gradient(blk.Bu, x[blk.udofs])
        Jq = forms.volume_map(F)[0]
        J[blk.elements] = np.sum(Jq * blk.w, axis=1) / np.sum(blk.w, axis=1)
    return J


def nodal_mu(spaces: Spaces, x) -> np.ndarray:
    """mu on the P2 nodes of the ZP (vertices exact, mid-nodes linear), NaN elsewhere."""
    mu = np.full(spaces.n_nodes, np.nan)
    mu[spaces.mu_vertices] = x[spaces.mu_offset:spaces.p_offset]
    return mu


@dataclasses.dataclass(frozen=True)
class ScanLine:
    t_hat: np.ndarray         # normalised reference thickness coordinate
    theta_ref: np.ndarray     # degrees, reference inclination (Eq. 6)
    theta_def: np.ndarray     # degrees, deformed mean angle to e_R

    def radial_zone(self, limit=45.0):
        """Thickness fraction in which fibres are closer to radial than ``limit``."""
        return float(np.mean(self.theta_ref < limit)), float(np.mean(self.theta_def < limit))


def scan_line(spaces: Spaces, params, x, max_angle_deg=6.0) -> ScanLine:
    """theta_def at the ZP quadrature points next to the plane perpendicular to the load
    (the equator z = 0, within ``max_angle_deg`` of it), sorted through the thickness."""
    zp = spaces.zp
    geo = spaces.mesh.geometry
    sp = params.solver()
    ang = np.degrees(np.abs(np.arctan2(zp.Z, zp.R)))
    sel = ang < max_angle_deg
    R, Z = zp.R[sel], zp.Z[sel]
    _, F = forms.deformation_gradient(zp.Bu, x[zp.udofs])
    F = F[sel]
    t_hat = np.clip((np.hypot(R, Z) - geo.R_in) / geo.t_zp, 0.0, 1.0)
    fam = fibres.fibre_families(int(sp["N"]))
    theta = fibres.inclination_from_params(t_hat, sp)
    frame = fibres.spherical_frame_axisym(R, Z)
    M = fibres.fibre_directions(theta, frame, fam)
    m = np.einsum("pij,pnj->pni", F, M)
    lam = np.linalg.norm(m, axis=-1)
    e_R = frame[:, 2, :]
    c = np.mean(np.abs(np.einsum("pni,pi->pn", m, e_R)) / lam, axis=-1)
    order = np.argsort(t_hat)
    return ScanLine(t_hat[order], np.degrees(theta[order]), np.degrees(np.arccos(np.clip(c[order], -1, 1))))


def nucleus_outline(spaces: Spaces, x, n=64):
    """Reference and deformed outline (2, n) of the tracked nucleus sector: a disc of
    radius ``geometry.nucleus_radius`` on the axis touching the ZP at the loaded pole."""
    geo = spaces.mesh.geometry
    rn = geo.nucleus_radius
    zc = geo.R_in - rn
    phi = np.linspace(-np.pi / 2, np.pi / 2, n)
    pts = np.stack([rn * np.cos(phi), zc + rn * np.sin(phi)])
    pts[0] = np.maximum(pts[0], 0.0)
    # point location on the straight-sided mesh (same P2 dof numbering; the nucleus lies
    # in the OP, where only the element edges on the ZP interface are curved)
    cm = spaces.mesh
    basis = Basis(MeshTri(cm.p, cm.t, sort_t=False), ElementTriP2())
    P = basis.probes(pts)
    u = x[: spaces.n_u].reshape(-1, 2)
    return pts, pts + np.stack([P @ u[:, 0], P @ u[:, 1]])


def states_of(spaces: Spaces, ds) -> list:
    """The FE state vector at each ``step_time`` of a run Dataset with fields (``u_r``,
    ``u_z``, ``mu``, ``p``; :mod:`oomech.schema`), in the layout of ``spaces``."""
    S = spaces
    if S.n_nodes != ds.sizes["node"]:
        raise ValueError(f"the run has {ds.sizes['node']} nodes, the mesh {S.n_nodes}")
    out = []
    for k in range(ds.sizes["step_time"]):
        x = np.zeros(S.n_dofs)
        x[0:S.n_u:2] = ds.u_r.values[k]
        x[1:S.n_u:2] = ds.u_z.values[k]
        x[S.mu_offset:S.p_offset] = ds.mu.values[k]
        x[S.p_offset:] = ds.p.values[k]
        out.append(x)
    return out


def field_snapshot(spaces: Spaces, x):
    """(point data, cell data) of one state for a field export: displacement (3 components,
    um), the nodal fluid chemical potential, element J and the zona indicator."""
    S = spaces
    u = x[: S.n_u].reshape(-1, 2)
    zona = np.isin(np.arange(S.mesh.t.shape[1]), S.mesh.zp).astype(float)
    return ({"displacement": np.column_stack([u, np.zeros(S.n_nodes)]), "mu": np.nan_to_num(nodal_mu(S, x))},
            {"J": element_J(S, x), "zona": zona})


@dataclasses.dataclass(frozen=True)
class RunFields:
    """A run's field snapshots on its rebuilt mesh (:func:`run_fields`)."""
    mesh: object              # fom.mesh.CellMesh
    spaces: Spaces
    states: list              # FE state vector per step_time
    cells: np.ndarray         # P2 triangles (6 nodes each) for an export
    snapshots: list           # (point data, cell data) per state (:func:`field_snapshot`)


def run_fields(ds) -> RunFields:
    """The fields of a run Dataset saved with ``fields=True``: its mesh rebuilt from the
    case, geometry and mesh level it records, the state at every step, and one export
    snapshot per state. InputError when the run has no fields or another mesh."""
    if "u_r" not in ds:
        raise InputError("run", "the run has no field snapshots; rerun 'oomech simulate' with --fields")
    cm = mesh_mod.build(ds.attrs["case"], schema.geometry_of(ds), ds.attrs["mesh_level"])
    S = build_spaces(cm)
    try:
        xs = states_of(S, ds)
    except ValueError as exc:
        raise InputError("run", f"mesh of the run does not match the rebuilt mesh ({exc}; different oomech "
                                f"version?)") from None
    return RunFields(cm, S, xs, p2_cells(cm), [field_snapshot(S, x) for x in xs])
