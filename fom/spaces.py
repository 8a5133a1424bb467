"""Finite-element spaces of the axisymmetric oocyte model and their quadrature arrays.

* displacement u = (u_r, u_z): continuous P2 on the whole section (isoparametric);
* fluid chemical potential mu: continuous P1 on the ZP;
* ooplasm pressure p: continuous P1 on the OP (Taylor-Hood P2/P1, inf-sup stable).

mu and p live on separate vertex sets: at the ZP-OP interface the two fields are
independent, which is the no-flux interface condition. The global unknown vector is
[u (node-major: u_r, u_z per P2 node), mu, p].

Everything the assembly needs is precomputed once as arrays at quadrature points
(scikit-fem supplies the basis values, gradients and the isoparametric Jacobians).
Axisymmetric "5-component" deformation gradient: index c -> (i, J) in components
(r, z, theta): (r,R) (r,Z) (z,R) (z,Z) (theta,Theta); F_thetatheta = 1 + u_r/R.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from skfem import Basis, ElementTriP1, ElementTriP2

from oomech.fom.mesh import CellMesh

#: position (i, J) in the 3x3 F of each of the five axisymmetric components
F5_INDEX = np.array([(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)])
I5 = np.array([1.0, 0.0, 0.0, 1.0, 1.0])


#: what hyper-reduction samples: whole elements or single quadrature points
SAMPLING_UNITS = ("element", "point")


def pointwise_array(a: np.ndarray) -> np.ndarray:
    """An array over (elements, points, ...) as over (elements * points, 1, ...): the
    layout of :meth:`CellBlock.pointwise` (row e * nq + q)."""
    a = np.asarray(a)
    return a.reshape((a.shape[0] * a.shape[1], 1) + a.shape[2:])


@dataclasses.dataclass(frozen=True)
class CellBlock:
    """Quadrature data of one subdomain (ZP or OP)."""

    elements: np.ndarray     # triangle indices
    R: np.ndarray            # (ne, nq) reference radius
    Z: np.ndarray            # (ne, nq)
    w: np.ndarray            # (ne, nq) 2 pi R dA weights
    Bu: np.ndarray           # (ne, nq, 12, 5) d F5 / d u_local
    Nu: np.ndarray           # (ne, nq, 6) P2 values (for u at points)
    udofs: np.ndarray        # (ne, 12) global u dofs
    Nq: np.ndarray           # (ne, nq, 3) P1 values of mu or p
    Gq: np.ndarray           # (ne, nq, 3, 2) P1 reference gradients (d/dR, d/dZ)
    qdofs: np.ndarray        # (ne, 3) global dofs of mu or p

    @property
    def shape(self):
        return self.R.shape

    def sampled(self, rows, weights) -> "CellBlock":
        """A copy keeping the element rows ``rows`` with their quadrature weights scaled by
        ``weights`` (the element sampling of hyper-reduction, e.g. ECSW)."""
        rows = np.asarray(rows, dtype=int)
        weights = np.asarray(weights, dtype=float)
        if rows.shape != weights.shape:
            raise ValueError("rows and weights must have the same shape")
        return CellBlock(self.elements[rows], self.R[rows], self.Z[rows], self.w[rows] * weights[:, None],
                         self.Bu[rows], self.Nu[rows], self.udofs[rows], self.Nq[rows], self.Gq[rows],
                         self.qdofs[rows])

    def points(self, flat, weights) -> "CellBlock":
        """A copy integrating only the quadrature points ``flat`` (index e * nq + q of
        point q of element row e), each as a one-point element of its own with its
        quadrature weight scaled by ``weights`` (the point sampling of hyper-reduction:
        EQP, or ECSW at point granularity). Rows keep the order of ``flat``."""
        flat = np.asarray(flat, dtype=int)
        weights = np.asarray(weights, dtype=float)
        ne, nq = self.shape
        if flat.shape != weights.shape:
            raise ValueError("points and weights must have the same shape")
        if flat.size and (flat.min() < 0 or flat.max() >= ne * nq):
            raise ValueError(f"point indices must lie in [0, {ne * nq - 1}]")
        e, q = np.divmod(flat, nq)

        def at(a):
            return a[e, q][:, None]

        return CellBlock(self.elements[e], at(self.R), at(self.Z), at(self.w) * weights[:, None], at(self.Bu),
                         at(self.Nu), self.udofs[e], at(self.Nq), at(self.Gq), self.qdofs[e])

    def pointwise(self) -> "CellBlock":
        """Every quadrature point as a one-point element (the same integral, term by term)."""
        n = self.R.size
        return self.points(np.arange(n), np.ones(n))


@dataclasses.dataclass(frozen=True)
class SurfaceBlock:
    """Quadrature data on the outer ZP surface (contact and fluid outflow)."""

    facets: np.ndarray       # skfem facet indices
    X: np.ndarray            # (nf, nq, 2) reference positions
    w: np.ndarray            # (nf, nq) 2 pi R dS weights
    N: np.ndarray            # (nf, nq, 3) P2 trace values (vertex, vertex, mid)
    nodes: np.ndarray        # (nf, 3) P2 nodes
    udofs: np.ndarray        # (nf, 6) global u dofs, node-major
    mu_vertices: np.ndarray  # (nf, 2) local mu indices of the facet's vertices


@dataclasses.dataclass(frozen=True)
class Spaces:
    mesh: CellMesh
    n_nodes: int                 # P2 nodes
    node_xy: np.ndarray          # (2, n_nodes)
    zp: CellBlock
    op: CellBlock
    surface: SurfaceBlock
    mu_vertices: np.ndarray      # global vertex id of each mu dof
    p_vertices: np.ndarray       # global vertex id of each p dof
    axis_nodes: np.ndarray       # P2 nodes on r = 0
    symmetry_nodes: np.ndarray   # P2 nodes on z = 0 (compression)
    intorder: int
    interface: SurfaceBlock | None = None   # the ZP-OP interface (volumes from the boundary)

    @property
    def n_u(self) -> int:
        return 2 * self.n_nodes

    @property
    def mu_offset(self) -> int:
        return self.n_u

    @property
    def p_offset(self) -> int:
        return self.n_u + len(self.mu_vertices)

    @property
    def n_dofs(self) -> int:
        return self.p_offset + len(self.p_vertices)

    def dirichlet_u(self) -> np.ndarray:
        """u_r = 0 on the axis; u_z = 0 on the symmetry plane (compression)."""
        d = [2 * self.axis_nodes]
        if self.mesh.case in ("compression", "column"):
            d.append(2 * self.symmetry_nodes + 1)
        if self.mesh.case == "column":          # confined: no radial motion anywhere
            d.append(2 * np.arange(self.n_nodes))
        return np.unique(np.concatenate(d))

    def split(self, x):
        return x[: self.n_u].reshape(-1, 2), x[self.mu_offset:self.p_offset], x[self.p_offset:]

    def sampled(self, zp_rows, zp_weights, op_rows, op_weights, unit: str = "element") -> "Spaces":
        """A copy integrating only the sampled ZP and OP elements (``unit="element"``) or
        quadrature points (``unit="point"``, :meth:`CellBlock.points`) with the given
        weights (dofs, nodes and the surface are unchanged)."""
        if unit not in SAMPLING_UNITS:
            raise ValueError(f"sampling unit must be one of {SAMPLING_UNITS}, got {unit!r}")
        if unit == "point":
            return dataclasses.replace(self, zp=self.zp.points(zp_rows, zp_weights),
                                       op=self.op.points(op_rows, op_weights))
        return dataclasses.replace(self, zp=self.zp.sampled(zp_rows, zp_weights),
                                   op=self.op.sampled(op_rows, op_weights))

    def pointwise(self) -> "Spaces":
        """A copy with every ZP and OP quadrature point as a one-point element: the same
        discrete problem, whose element residuals are the contributions of single points
        (the training columns of point sampling). Internal variables map with
        :meth:`oomech.fom.problem.State.pointwise`."""
        return dataclasses.replace(self, zp=self.zp.pointwise(), op=self.op.pointwise())


def build_spaces(cm: CellMesh, intorder: int = 4, surface_points: int = 6, zp_intorder: int | None = None) -> Spaces:
    m = cm.skfem()
    full = Basis(m, ElementTriP2(), intorder=1)
    n_nodes = full.N
    node_xy = full.doflocs
    blocks = {}
    qverts = {}
    for name, elems in (("zp", cm.zp), ("op", cm.op)):
        order = intorder if (name == "op" or zp_intorder is None) else zp_intorder
        b2 = Basis(m, ElementTriP2(), intorder=order, elements=elems)
        b1 = Basis(m, ElementTriP1(), intorder=order, elements=elems)
        xy = np.asarray(b2.global_coordinates())          # (2, ne, nq)
        R, Z = xy[0], xy[1]
        N = np.stack([np.asarray(b2.basis[a][0]) for a in range(6)], axis=-1)           # (ne,nq,6)
        G = np.stack([b2.basis[a][0].grad for a in range(6)], axis=-1)            # (2,ne,nq,6)
        G = np.moveaxis(G, 0, -1)                                                  # (ne,nq,6,2)
        ne, nq = R.shape
        Bu = np.zeros((ne, nq, 12, 5))
        Bu[:, :, 0::2, 0] = G[..., 0]
        Bu[:, :, 0::2, 1] = G[..., 1]
        Bu[:, :, 0::2, 4] = N / R[..., None]
        Bu[:, :, 1::2, 2] = G[..., 0]
        Bu[:, :, 1::2, 3] = G[..., 1]
        ed = b2.element_dofs.T                                                     # (ne, 6)
        udofs = np.empty((ne, 12), dtype=int)
        udofs[:, 0::2] = 2 * ed
        udofs[:, 1::2] = 2 * ed + 1
        Nq = np.stack([np.asarray(b1.basis[a][0]) for a in range(3)], axis=-1)
        Gq = np.moveaxis(np.stack([b1.basis[a][0].grad for a in range(3)], axis=-1), 0, -1)
        verts = np.unique(b1.element_dofs)
        qverts[name] = verts
        local = np.searchsorted(verts, b1.element_dofs.T)
        blocks[name] = (elems, R, Z, 2.0 * np.pi * R * b2.dx, Bu, N, udofs, Nq, Gq, local)
    mu_vertices, p_vertices = qverts["zp"], qverts["op"]
    n_u = 2 * n_nodes
    zp = CellBlock(*blocks["zp"][:9], blocks["zp"][9] + n_u)
    op = CellBlock(*blocks["op"][:9], blocks["op"][9] + n_u + len(mu_vertices))

    surface = _surface(m, full, cm, mu_vertices, surface_points)
    interface = _surface(m, full, cm, mu_vertices, 4, "interface") if "interface" in m.boundaries else None
    tol = 1e-9 * cm.geometry.R_out
    axis_nodes = np.nonzero(np.abs(node_xy[0]) < tol)[0]
    if cm.case == "compression":
        sym_nodes = np.nonzero(np.abs(node_xy[1]) < tol)[0]
    elif cm.case == "column":
        sym_nodes = np.nonzero(np.abs(node_xy[1] - node_xy[1].min()) < tol)[0]
    else:
        sym_nodes = np.zeros(0, int)
    return Spaces(cm, n_nodes, node_xy, zp, op, surface, mu_vertices, p_vertices,
                  axis_nodes, sym_nodes, intorder, interface)


def p2_trace_rule(npts: int):
    """Gauss points t and weights on [0, 1] and the P2 trace functions (vertex, vertex,
    mid) and their t-derivatives there: (t, w, N (npts, 3), dN (npts, 3))."""
    xg, wg = np.polynomial.legendre.leggauss(npts)
    t = 0.5 * (xg + 1.0)
    N = np.stack([(1 - t) * (1 - 2 * t), t * (2 * t - 1), 4 * t * (1 - t)], axis=-1)
    dN = np.stack([4 * t - 3, 4 * t - 1, 4 - 8 * t], axis=-1)
    return t, 0.5 * wg, N, dN


def _surface(m, full, cm, mu_vertices, npts, name="outer"):
    f = m.boundaries[name]
    verts = m.facets[:, f].T                                  # (nf, 2)
    mids = full.facet_dofs[0, f]                              # P2 mid-node per facet
    nodes = np.concatenate([verts, mids[:, None]], axis=1)    # (nf, 3)
    t, wt, N, dN = p2_trace_rule(npts)
    Xn = full.doflocs[:, nodes]                               # (2, nf, 3)
    X = np.einsum("dfa,qa->fqd", Xn, N)
    dX = np.einsum("dfa,qa->fqd", Xn, dN)
    w = 2.0 * np.pi * X[..., 0] * np.linalg.norm(dX, axis=-1) * wt
    udofs = np.empty((len(f), 6), dtype=int)
    udofs[:, 0::2] = 2 * nodes
    udofs[:, 1::2] = 2 * nodes + 1
    mu_local = np.searchsorted(mu_vertices, verts)
    Nf = np.broadcast_to(N, (len(f),) + N.shape).copy()
    return SurfaceBlock(f, X, w, Nf, nodes, udofs, mu_local)


def p2_cells(cell_mesh) -> np.ndarray:
    """The 6-node (quadratic) triangles of a :class:`oomech.fom.mesh.CellMesh` as
    (n_cells, 6) node indices, in the P2 node numbering of :func:`build_spaces`."""
    return Basis(cell_mesh.skfem(), ElementTriP2(), intorder=1).element_dofs.T
