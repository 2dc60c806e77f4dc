"""The catenary model: mesh and matrices with boundary conditions, dropper lengths, statics.

Initial equilibrium (the dropper-length problem): the contact wire is first held at its
requested height at every dropper and support; the reactions there are the dropper forces and
the steady-arm forces. The messenger wire, held at its supports, then carries its weight, its
clamps and those dropper forces. A dropper's unstretched length is the distance between its
two clamps minus its elastic stretch. The full nonlinear static problem (tension-only droppers,
slack allowed) is then solved with these lengths; it reproduces the requested profile to
round-off, and :attr:`StaticState.presag_error_m` reports how far it is.

Supports: in the static state the steady arm (and a sprung messenger support) carries the force
that holds the wire at its design height; that force stays constant in the dynamics, so a
hinged arm adds only its mass (plus its vertical spring, if any) to the dynamic model.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .fe import CW, MW, SW, Assembled, FloatArray, IntArray, Mesh, assemble, build_mesh
from .line import GRAVITY_M_S2, Line, require_positive

_T = TypeVar("_T")


@dataclass(frozen=True)
class DropperDesign:
    """Result of the dropper-length problem for every dropper of the model."""

    length_m: FloatArray
    """Unstretched dropper length [m]."""
    force_n: FloatArray
    """Dropper tension in the requested static state [N]."""
    cw_support_force_n: FloatArray
    """Upward force of the steady arm at every support in the static state [N]."""
    mw_support_force_n: FloatArray
    """Upward force of the messenger support at every support in the static state [N]."""
    end_force_n: FloatArray
    """Upward reactions at the wire ends, shape (2 ends, 2 wires) [N]."""


@dataclass(frozen=True)
class StaticState:
    """Nonlinear static equilibrium of the catenary (optionally with point loads)."""

    displacement_m: FloatArray
    """All DOFs (constrained ones are 0)."""
    dropper_force_n: FloatArray
    slack: npt.NDArray[np.bool_]
    presag_error_m: float
    """Largest |CW height - requested height| over droppers and supports [m]."""
    iterations: int


@dataclass(frozen=True)
class CatenaryModel:
    """Everything the static and dynamic solvers need, restricted to the free DOFs."""

    line: Line
    mesh: Mesh
    free: IntArray
    """Free DOFs (sorted global indices)."""
    mass: sp.csr_matrix
    stiffness: sp.csr_matrix
    """Wires and support springs, no droppers (free DOFs)."""
    damping: sp.csr_matrix
    """Rayleigh alpha M + beta K (K of the wires) plus end dashpots (free DOFs); the droppers'
    part, if the line puts beta on them, is :meth:`dropper_damping_matrix`."""
    constant_force_n: FloatArray
    """Gravity and the constant support forces (free DOFs)."""
    dropper_mw: IntArray
    """Free-DOF index of each dropper's upper clamp (on the messenger, or on a stitch wire)."""
    dropper_cw: IntArray
    dropper_rest_elongation_m: FloatArray
    """e0 = H - L0: the dropper elongation is e0 + w_MW - w_CW."""
    design: DropperDesign
    static: StaticState

    @property
    def dropper_stiffness_n_m(self) -> float:
        return self.line.dropper_stiffness_n_m

    @property
    def dropper_damping_n_s_m(self) -> float:
        """Viscous coefficient of every dropper from the Rayleigh term: beta k_d with
        ``rayleigh_beta_on == "wires_and_taut_droppers"``, else 0."""
        if self.line.rayleigh_beta_on == "wires_and_taut_droppers":
            return self.line.rayleigh_beta_s * self.line.dropper_stiffness_n_m
        return 0.0

    def dropper_incidence(self) -> sp.csr_matrix:
        """A (free DOFs x droppers): A^T x is the droppers' elongation from x (MW minus CW)."""
        nd = self.dropper_mw.size
        return sp.csr_matrix(
            (
                np.concatenate([np.ones(nd), -np.ones(nd)]),
                (np.concatenate([self.dropper_mw, self.dropper_cw]), np.tile(np.arange(nd), 2)),
            ),
            shape=(self.free.size, nd),
        )

    def dropper_damping_matrix(self) -> sp.csr_matrix:
        """The droppers' part of the assembled damping matrix, c_d A A^T (zero by default)."""
        a = self.dropper_incidence()
        out = (self.dropper_damping_n_s_m * (a @ a.T)).tocsr()
        out.eliminate_zeros()
        return out

    def to_free(self, global_dofs: IntArray) -> IntArray:
        """Positions of global DOFs in the free-DOF vector (raises if one is constrained)."""
        pos = np.searchsorted(self.free, global_dofs)
        if np.any(pos >= self.free.size) or np.any(self.free[np.minimum(pos, self.free.size - 1)] != global_dofs):
            raise ValueError("a requested DOF is constrained")
        return pos.astype(np.int64)

    def expand(self, free_values: FloatArray) -> FloatArray:
        """Free-DOF vector (or (..., n_free) array) to all DOFs, constrained ones 0."""
        out = np.zeros((*free_values.shape[:-1], self.mesh.n_dofs))
        out[..., self.free] = free_values
        return out

    def dropper_elongation_m(self, x_free: FloatArray) -> FloatArray:
        return self.dropper_rest_elongation_m + x_free[..., self.dropper_mw] - x_free[..., self.dropper_cw]

    def static_with_loads(self, point_loads: list[tuple[float, float]]) -> StaticState:
        """Static state with extra upward point loads (x [m], force [N]) on the contact wire."""
        force = self.constant_force_n.copy()
        for x, f in point_loads:
            idx, shape = self.contact_vector(x)
            force[idx] += f * shape
        return solve_static(self, force)

    def contact_vector(self, x_m: float) -> tuple[IntArray, FloatArray]:
        """Free-DOF indices and Hermite weights of the contact-wire displacement at x."""
        from .fe import hermite_shape

        x = self.mesh.x_m
        e = int(np.clip(np.searchsorted(x, x_m, side="right") - 1, 0, x.size - 2))
        h = x[e + 1] - x[e]
        weights = hermite_shape((x_m - x[e]) / h, h)
        d = self.mesh.dof
        gdofs = np.array([d(e, CW, 0), d(e, CW, 1), d(e + 1, CW, 0), d(e + 1, CW, 1)])
        pos = np.searchsorted(self.free, gdofs)
        pos_c = np.minimum(pos, self.free.size - 1)
        keep = self.free[pos_c] == gdofs
        return pos_c[keep].astype(np.int64), weights[keep]


def _solve_dirichlet(
    k: sp.csr_matrix, f: FloatArray, dofs: IntArray, prescribed_dofs: IntArray, values: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Solve K u = f on ``dofs`` with u fixed at ``prescribed_dofs``.

    Returns u on ``dofs`` and the reactions at the prescribed DOFs.
    """
    is_p = np.isin(dofs, prescribed_dofs)
    order = {d: i for i, d in enumerate(dofs)}
    p_local = np.array([order[d] for d in prescribed_dofs], dtype=np.int64)
    kk = k[dofs][:, dofs].tocsc()
    u = np.zeros(dofs.size)
    u[p_local] = values
    f_idx = np.flatnonzero(~is_p)
    kff = kk[f_idx][:, f_idx]
    rhs = f[dofs][f_idx] - kk[f_idx][:, p_local] @ values
    u[f_idx] = spla.spsolve(kff.tocsc(), rhs)
    reactions = kk[p_local] @ u - f[dofs][p_local]
    return u, np.asarray(reactions).ravel()


def layout_field(line: Line, span: int) -> str:
    """The field that lays out the droppers of model span ``span`` (1..n_spans in the line; an
    anchor span copies the first or last): ``dropper_positions_m``, or ``spans[i]`` of a line of
    spans that differ."""
    if line.spans is None:
        return "dropper_positions_m"
    return f"spans[{min(max(span, 1), line.n_spans) - 1}]"


def _line_first(mesh: Mesh, droppers: IntArray) -> IntArray:
    """``droppers`` with those of the line before those of the anchor spans (an error names one in the line)."""
    return droppers[np.argsort(~mesh.dropper_in_line[droppers], kind="stable")]


def _where_dropper(line: Line, mesh: Mesh, d: int) -> str:
    """Model dropper ``d`` in the line's terms: its position and span, or the anchor span it is in."""
    span = int(mesh.dropper_span[d])
    x = mesh.x_m[mesh.dropper_nodes[d]]
    if span < 1:
        return f"the dropper at x = {x:.3f} m (in an anchor span before span 1, a copy of span 1)"
    if span > line.n_spans:
        return f"the dropper at x = {x:.3f} m (in an anchor span after span {line.n_spans}, a copy of it)"
    return f"the dropper at x = {x:.3f} m (span {span})"


def design_droppers(line: Line, mesh: Mesh, asm: Assembled) -> tuple[DropperDesign, FloatArray, FloatArray]:
    """Dropper lengths that give the requested contact-wire profile (module docstring).

    Returns the design, and the CW and MW displacements of that state (all nodes).
    """
    nodes = np.arange(mesh.n_nodes)
    k, g = asm.stiffness, asm.gravity_n
    dof = mesh.dof
    # Contact wire held at droppers, supports and ends.
    cw_dofs = np.sort(np.concatenate([dof(nodes, CW, 0), dof(nodes, CW, 1)]))
    held_nodes = np.concatenate([mesh.dropper_nodes, mesh.support_nodes, mesh.end_nodes])
    target = line.presag_profile_m(mesh.x_m[held_nodes])
    u_cw, r_cw = _solve_dirichlet(k, g, cw_dofs, dof(held_nodes, CW), target)
    nd, ns = mesh.dropper_nodes.size, mesh.support_nodes.size
    dropper_force = r_cw[:nd]
    bad = _line_first(mesh, np.flatnonzero(dropper_force <= 0))
    if bad.size:
        span = int(mesh.dropper_span[bad[0]])
        layout = line.layout[min(max(span, 1), line.n_spans) - 1]
        field = layout_field(line, span)
        free_sag_m = (
            line.contact.mass_per_length_kg_m * GRAVITY_M_S2 * layout.length_m**2 / (8 * line.contact.tension_n)
        )
        if layout.contact_wire_presag_m > 0:  # the pre-sag asks for more than the wire's own sag
            field = "contact_wire_presag_m" if line.spans is None else f"{field}.contact_wire_presag_m"
        raise ValueError(
            f"{field}: {_where_dropper(line, mesh, int(bad[0]))} would have to push the contact wire "
            f"({dropper_force[bad[0]]:.1f} N) to give the requested pre-sag of {layout.contact_wire_presag_m:g} m "
            f"(the contact wire hanging free over the {layout.length_m:g} m span sags q L^2 / (8 T) = "
            f"{free_sag_m:.3f} m; droppers only pull)"
        )
    # Messenger wire (with the stitch wires hanging from it) held at supports and ends, loaded by
    # the dropper forces.
    mw_dofs = np.concatenate([dof(nodes, MW, 0), dof(nodes, MW, 1)])
    if mesh.stitch_nodes is not None:
        mw_dofs = np.concatenate([mw_dofs, dof(mesh.stitch_nodes, SW)])
    mw_dofs = np.sort(mw_dofs)
    top = mesh.dropper_top_dofs()
    f_mw = g.copy()
    np.add.at(f_mw, top, -dropper_force)
    mw_held = np.concatenate([mesh.support_nodes, mesh.end_nodes])
    u_mw, r_mw = _solve_dirichlet(k, f_mw, mw_dofs, dof(mw_held, MW), np.zeros(mw_held.size))
    w_mw = np.zeros(mesh.n_dofs)
    w_mw[mw_dofs] = u_mw
    w_cw = np.zeros(mesh.n_dofs)
    w_cw[cw_dofs] = u_cw
    dn = mesh.dropper_nodes
    length = line.system_height_m + w_mw[top] - w_cw[dof(dn, CW)] - dropper_force / line.dropper_stiffness_n_m
    short = _line_first(mesh, np.flatnonzero(length <= 0))
    if short.size:
        on_stitch = (
            np.zeros(mesh.dropper_nodes.size, dtype=bool) if mesh.dropper_on_stitch is None else mesh.dropper_on_stitch
        )
        messenger_short = short[~on_stitch[short]]
        d = int(messenger_short[0] if messenger_short.size else short[0])
        if not messenger_short.size:  # only droppers hanging from the stitch wire: its tension, not the height
            assert line.stitch_wire is not None
            raise ValueError(
                f"stitch_wire.tension_n: the stitch wire sags too far at {line.stitch_wire.tension_n:g} N: "
                f"{_where_dropper(line, mesh, d)}, hanging from it, would need a length of {length[d]:.3f} m "
                f"(system_height_m {line.system_height_m} m)"
            )
        raise ValueError(
            f"system_height_m: {line.system_height_m} m is too small for the messenger sag: "
            f"{_where_dropper(line, mesh, d)} would need a length of {length[d]:.3f} m"
        )
    design = DropperDesign(
        length_m=length,
        force_n=dropper_force,
        cw_support_force_n=r_cw[nd : nd + ns],
        mw_support_force_n=r_mw[:ns],
        end_force_n=np.stack([r_mw[ns:], r_cw[nd + ns :]], axis=1),
    )
    return design, w_cw, w_mw


def build_model(line: Line, element_length_m: float = 0.5) -> CatenaryModel:
    """Mesh, assemble, find the dropper lengths and solve the static state."""
    require_positive(element_length_m, "element_length_m")
    shortest = min(line.span_lengths_m)
    if element_length_m > shortest:
        raise ValueError(f"element_length_m: {element_length_m} m is longer than a span ({shortest} m)")
    mesh = build_mesh(line, element_length_m)
    dof = mesh.dof
    asm = assemble(mesh, line)
    design, _, _ = design_droppers(line, mesh, asm)

    n = mesh.n_dofs
    constant = asm.gravity_n.copy()
    constant[dof(mesh.support_nodes, CW)] += design.cw_support_force_n
    constrained = [mesh.inactive_dofs()]
    if line.mw_support_stiffness_n_m is None:
        constrained.append(dof(mesh.support_nodes, MW))
    else:
        constant[dof(mesh.support_nodes, MW)] += design.mw_support_force_n
    end_w = np.stack([dof(mesh.end_nodes, MW), dof(mesh.end_nodes, CW)], axis=1)
    dashpot = np.zeros(n)
    if line.end_condition == "pinned":
        constrained.append(end_w.ravel())
    else:
        constant[end_w.ravel()] += design.end_force_n.ravel()
        for wire, props in ((MW, line.messenger), (CW, line.contact)):
            dashpot[end_w[:, wire]] = np.sqrt(props.tension_n * props.mass_per_length_kg_m)
    free = np.setdiff1d(np.arange(n), np.concatenate(constrained))
    m = asm.mass[free][:, free].tocsr()
    kb = asm.stiffness[free][:, free].tocsr()
    c = (line.rayleigh_alpha_1_s * m + line.rayleigh_beta_s * kb + sp.diags(dashpot[free])).tocsr()

    pos = {int(d): i for i, d in enumerate(free)}
    dropper_mw = np.array([pos[int(d)] for d in mesh.dropper_top_dofs()], dtype=np.int64)
    dropper_cw = np.array([pos[int(d)] for d in dof(mesh.dropper_nodes, CW)], dtype=np.int64)
    partial = CatenaryModel(
        line=line,
        mesh=mesh,
        free=free,
        mass=m,
        stiffness=kb,
        damping=c,
        constant_force_n=constant[free],
        dropper_mw=dropper_mw,
        dropper_cw=dropper_cw,
        dropper_rest_elongation_m=line.system_height_m - design.length_m,
        design=design,
        static=StaticState(np.zeros(n), design.force_n, np.zeros(design.force_n.size, bool), 0.0, 0),
    )
    static = solve_static(partial, partial.constant_force_n)
    return read_only(CatenaryModel(**{**partial.__dict__, "static": static}))


def read_only(obj: _T) -> _T:
    """``obj`` with every array in it (its dataclass fields', nested, and its sparse matrices')
    made read-only: a model is shared (``models.dynamics.cached_model``: every run on the same
    line uses it), so a caller writing into it would change every later run."""
    if isinstance(obj, np.ndarray):
        obj.setflags(write=False)
    elif sp.issparse(obj):
        for name in ("data", "indices", "indptr"):
            part = getattr(obj, name, None)
            if isinstance(part, np.ndarray):
                part.setflags(write=False)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            read_only(getattr(obj, f.name))
    return obj


def solve_static(model: CatenaryModel, force_free: FloatArray, max_iterations: int = 50) -> StaticState:
    """Nonlinear static state with tension-only droppers (active-set Newton, exact per set).

    Solves K x + sum_j a_j k_d max(0, e0_j + a_j^T x) = f, a_j = e_MW(j) - e_CW(j).
    """
    k_d = model.dropper_stiffness_n_m
    nf = model.free.size
    nd = model.dropper_mw.size
    cols = np.arange(nd)
    a = sp.csr_matrix(
        (
            np.concatenate([np.ones(nd), -np.ones(nd)]),
            (np.concatenate([model.dropper_mw, model.dropper_cw]), np.tile(cols, 2)),
        ),
        shape=(nf, nd),
    )
    e0 = model.dropper_rest_elongation_m
    taut = np.ones(nd, dtype=bool)
    for iteration in range(1, max_iterations + 1):  # noqa: B007 (reported below)
        a_t = a[:, taut]
        jac = (model.stiffness + k_d * (a_t @ a_t.T)).tocsc()
        x = spla.spsolve(jac, force_free - k_d * (a_t @ e0[taut]))
        e = model.dropper_elongation_m(x)
        new_taut = e > 0
        if np.array_equal(new_taut, taut):
            break
        taut = new_taut
    else:
        raise RuntimeError(f"static solution: the slack-dropper set did not settle in {max_iterations} iterations")
    full = model.expand(x)
    mesh, line = model.mesh, model.line
    check_nodes = np.concatenate([mesh.dropper_nodes, mesh.support_nodes])
    err = np.abs(full[mesh.dof(check_nodes, CW)] - line.presag_profile_m(mesh.x_m[check_nodes]))
    return StaticState(
        displacement_m=full,
        dropper_force_n=k_d * np.maximum(e, 0.0),
        slack=~new_taut,
        presag_error_m=float(err.max()) if err.size else 0.0,
        iterations=iteration,
    )
