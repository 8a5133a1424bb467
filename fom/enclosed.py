"""Volumes enclosed by the deformed cell surfaces, from the surfaces alone.

By the divergence theorem in the meridian plane, the volume of the body of revolution
swept by a region Omega is

    V = int_Omega 2 pi r dA = pi * oint r^2 dz      (boundary traversed counter-clockwise),

and the axis (r = 0) and the symmetry plane (dz = 0) add nothing. So the volume inside
the outer ZP surface and the OP volume (inside the ZP-OP interface) follow from the
deformed P2 traces of those two curves, and V_ZP is their difference. On a facet the
deformed position x(t) = sum_a N_a(t) (X_a + u_a) is quadratic in t, so r^2 dz/dt is a
polynomial of degree 5 and 3 Gauss points integrate it exactly: the result equals the
FOM's 2 pi int J R dA (:meth:`oomech.fom.problem.CellProblem.volumes`) to round-off
(tested), while touching only O(sqrt n) dofs -- what a hyper-reduced model needs.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.fom.spaces import p2_trace_rule

_T, _W, _N, _DN = p2_trace_rule(3)


@dataclasses.dataclass(frozen=True)
class Curve:
    """One closed-by-symmetry boundary curve: P2 facet nodes (vertex, vertex, mid), their
    reference positions and the sign that orients each facet counter-clockwise."""

    nodes: np.ndarray        # (nf, 3) P2 node ids
    X: np.ndarray            # (nf, 3, 2) reference node positions
    sign: np.ndarray         # (nf,) +1 or -1

    def volume(self, u_nodes) -> float:
        """pi oint r^2 dz of the curve displaced by ``u_nodes`` ((n_nodes, 2))."""
        x = self.X + u_nodes[self.nodes]
        r = np.einsum("qa,fa->fq", _N, x[..., 0])
        dz = np.einsum("qa,fa->fq", _DN, x[..., 1])
        return float(np.pi * np.sum(self.sign[:, None] * _W * r * r * dz))


def _curve(block, node_xy) -> Curve:
    X = np.moveaxis(node_xy[:, block.nodes], 0, -1)               # (nf, 3, 2)
    t = X[:, 1] - X[:, 0]
    mid = X[:, 2]
    # the enclosed region (around the centre) lies left of a counter-clockwise facet
    left = -t[:, 1] * mid[:, 0] + t[:, 0] * mid[:, 1]
    return Curve(block.nodes, X, np.where(left < 0.0, 1.0, -1.0))


@dataclasses.dataclass(frozen=True)
class EnclosedVolumes:
    """The volumes of ZP and OP from the outer surface and the ZP-OP interface."""

    outer: Curve
    interface: Curve
    reference: tuple          # (V_ZP0, V_OP0) in µm³

    @property
    def u_dofs(self) -> np.ndarray:
        """The displacement dofs the volumes depend on."""
        nodes = np.unique(np.concatenate([self.outer.nodes.ravel(), self.interface.nodes.ravel()]))
        return np.sort(np.concatenate([2 * nodes, 2 * nodes + 1]))

    def current(self, u_nodes) -> tuple:
        v_all, v_op = self.outer.volume(u_nodes), self.interface.volume(u_nodes)
        return v_all - v_op, v_op

    def volumes(self, x, n_u: int) -> list:
        """[(V_ZP, V_ZP0), (V_OP, V_OP0)] at the unknowns x, the format of
        :meth:`oomech.fom.problem.CellProblem.volumes`."""
        cur = self.current(np.asarray(x)[:n_u].reshape(-1, 2))
        return [(cur[0], self.reference[0]), (cur[1], self.reference[1])]


def enclosed_volumes(spaces) -> EnclosedVolumes | None:
    """The boundary form of the volumes of ``spaces`` (None where the outer surface and the
    interface do not enclose the parts with the axis and the symmetry plane alone, e.g.
    the confined column)."""
    if spaces.interface is None or spaces.mesh.case not in ("compression", "indentation"):
        return None
    outer, inner = _curve(spaces.surface, spaces.node_xy), _curve(spaces.interface, spaces.node_xy)
    zero = np.zeros((spaces.n_nodes, 2))
    ev = EnclosedVolumes(outer, inner, (0.0, 0.0))
    return dataclasses.replace(ev, reference=ev.current(zero))
