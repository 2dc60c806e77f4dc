"""Pantograph-catenary dynamics: generalized-alpha stepping with slack droppers and contact.

The equations are linear apart from two kinds of one-sided elements: tension-only droppers and
the penalty contact of each pantograph head with the contact wire. Every step is solved exactly:

* the effective matrix S = c_M M + c_C C + c_K (K + K_droppers), with every dropper taut, is
  constant; it is factorised once (banded Cholesky, LAPACK ``dpbtrf``);
* a slack dropper j adds the correction force a_j k_d min(0, e_j), a contact the force c_p
  lambda_p (c_p: Hermite weights at the contact point). With S^-1 A (all droppers) computed once
  and S^-1 c_p from four cached columns per contact-wire element, the step reduces to a small
  piecewise-linear problem in the slack droppers and contact forces, solved by an active-set
  iteration that ends when the sets stop changing (a semismooth Newton method, exact for
  piecewise-linear equations);
* one banded solve per step gives the response without the corrections;
* optionally only a window of wire moving with the train is stepped, its edges absorbing
  (:attr:`SimulationSettings.window_behind_m`, ``window_ahead_m``; docs/catenary.md).

The step itself is compiled (:mod:`models.catenary_kernel`), the model laid out for it by
:mod:`models.catenary_stepper`; here are the settings, the result and :func:`simulate`.

Time origin and start (:attr:`SimulationSettings.pantograph_start`): by default t = 0 when the
leading pantograph is at ``run_from_m``, and each pantograph comes onto the wire there (the
trailing ones on a wire the leading one has set moving); with ``"all_on_wire"`` every
pantograph is on the wire at t = 0, the leading one at ``run_from_m`` and the others behind it
by their offsets, all in coupled static equilibrium with the wire. Each is in contact until
``run_to_m``; the run ends when the last one leaves. :func:`section_settings` sets the window
from an analysis section and run-in/run-out distances.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from .catenary import CatenaryModel, build_model
from .catenary_stepper import _pantograph_equilibrium, _Stepper
from .fe import CW, FloatArray, IntArray
from .integrators import GeneralizedAlpha
from .line import Line, Wire, is_real, require, require_positive
from .pantograph import Train
from .records import SteppedRows, derived

PantographStart = Literal["enter_at_run_from", "all_on_wire"]

MIN_WINDOW_EDGE_M = 20.0
"""Shortest distance from a pantograph to an edge of the stepping window (the contact's S^-1
columns, exact to round-off over about 8 m, must lie inside the block)."""

WINDOW_BUILD_UP_SPANS = 11.0
"""Spans of travel in which the wave field ahead of a pantograph builds up on the EN 50318 line at
300 km/h (docs/lives.md, "Along the line"; 8 at 250 km/h, so the rule below is conservative
there): the memory of the wire that the documented stepping window keeps."""


def fastest_wave_speed_m_s(line: Line) -> float:
    """The faster string wave speed sqrt(T / rho) of the messenger and the contact wire."""
    return max(line.messenger.wave_speed_m_s, line.contact.wave_speed_m_s)


def below_wave_speed(line: Line, speed_m_s: float, field: str, who: str = "the train") -> None:
    """``ValueError`` naming ``field`` for a speed at or above the contact wire's wave speed
    c = sqrt(T / rho): in the load's frame, T w'' - rho w_tt = -F delta(x - v t) has the effective
    tension T (1 - v^2 / c^2), so the string's deflection under the load grows as
    1 / (1 - v^2 / c^2) and past c there is no steady response at all; what a run gives there
    depends on the damping and the mesh, not on the line. EN 50119 keeps the line speed within
    70 % of c."""
    c = line.contact.wave_speed_m_s
    require(
        speed_m_s < c,
        field,
        f"{who} runs at {3.6 * speed_m_s:.1f} km/h ({speed_m_s:.2f} m/s), {100 * speed_m_s / c:.2f} % of the contact "
        f"wire's wave speed sqrt(T / rho) = {3.6 * c:.1f} km/h ({c:.2f} m/s): at or above it the wire's response "
        "has no bound (EN 50119 keeps the line speed within 70 % of it)",
    )


MAX_WINDOW_BENDING_LENGTH_M = 1.0
"""The longest bending length sqrt(EI / T) of a wire the stepping window takes [m]. Its edges are
string dashpots (Z = sqrt(T rho)), which absorb string waves, not bending ones. Measured on the
EN 50318 line extended to 30 spans at 300 km/h, the window against the full line, contact force,
largest difference at a step, with the contact wire's EI: 195 / 1e3 / 3e3 N m^2 (bending length
0.10 / 0.22 / 0.39 m) 2e-8 / 1e-8 / 6e-7 N, 1e4 (0.71 m) 0.02 N, 1e5 (2.2 m) 22 N, beyond the
window's documented 15 N. Catalogue wires at working tensions (kN) are below 0.11 m; a wire is
refused below T = EI / (1 m)^2 (215 N for AC-150)."""


def window_takes(line: Line, field: str) -> None:
    """``ValueError`` naming ``field`` where a wire is too stiff in bending for the window's
    string-dashpot edges (:data:`MAX_WINDOW_BENDING_LENGTH_M`)."""
    for name, wire in (("messenger", line.messenger), ("contact", line.contact)):
        length = float(np.sqrt(wire.bending_stiffness_nm2 / wire.tension_n))
        require(
            length <= MAX_WINDOW_BENDING_LENGTH_M,
            field,
            f"the stepping window's edges absorb string waves only; the {name} wire's bending length "
            f"sqrt(EI / T) = {length:.2f} m exceeds {MAX_WINDOW_BENDING_LENGTH_M:g} m, so its bending waves would "
            "reflect there (a catalogue wire's at a working tension of some kN is about 0.1 m; T >= EI / (1 m)^2 is "
            "needed); step the whole line",
        )


def window_lengths_m(line: Line, speed_m_s: float) -> tuple[float, float]:
    """The documented stepping window (behind the last pantograph, ahead of the leading one) [m].

    Each side 2 (c - v) T_b, with c the faster string wave speed sqrt(T / rho) of the two wires
    and T_b = ``WINDOW_BUILD_UP_SPANS`` mean spans / v the build-up time: in T_b the fastest waves
    get (c - v) T_b ahead of (or, reflected, back to) the pantograph, and they must go out and
    come back (docs/catenary.md, "Stepping window"). The reference line: 617 m at 300 km/h,
    1004 m at 250, 1585 m at 200; the same length-independent rule at every speed, so a long
    line costs a constant time per span. A wire too stiff in bending for the window's edges is
    refused (:func:`window_takes`)."""
    window_takes(line, "line")
    c = fastest_wave_speed_m_s(line)
    require(
        0.0 < speed_m_s < c,
        "speed_m_s",
        f"the stepping window needs a train slower than the wires' waves ({c:.1f} m/s), got {speed_m_s:g} m/s",
    )
    build_up_s = WINDOW_BUILD_UP_SPANS * line.length_m / line.n_spans / speed_m_s
    length = max(2.0 * (c - speed_m_s) * build_up_s, MIN_WINDOW_EDGE_M)
    return length, length


MAX_CONTACT_STIFFNESS_N_M = 1.0e7
"""The stiffest contact spring taken [N/m] (a bound of plausibility: 1e308 left the contact
problem unsettled, a RuntimeError mid-run; 1e7, 200 times the validated 50 000, runs)."""


@dataclass(frozen=True)
class SimulationSettings:
    """Numerical settings of a catenary run (SI units)."""

    time_step_s: float = 1.0e-3
    spectral_radius: float = 0.7
    element_length_m: float = 0.5
    contact_stiffness_n_m: float = 50_000.0
    """The one-sided contact spring [N/m]: part of the validated model (with the 7.2 kg head a
    13.3 Hz mode, inside the statistics' 20 Hz band), not a penalty to raise: the EN 50318 ranges
    hold for about 2e4-1e5 N/m only (contact loss from 1e5; docs/catenary.md, *Contact stiffness
    and convergence*)."""
    run_from_m: float | None = None
    """Where pantographs come into contact; default: the first support of the line."""
    run_to_m: float | None = None
    """Where they leave; default: the last support of the line."""
    skip_quiet_wire: bool = True
    """Do not step the wire ahead of the waves, which is still at rest (:func:`quiet_front`)."""
    pantograph_start: PantographStart = "enter_at_run_from"
    """``"enter_at_run_from"`` (default, unchanged): the leading pantograph is at ``run_from_m`` at
    t = 0 and every pantograph comes onto the wire when it reaches ``run_from_m``, in static
    equilibrium against the wire as it is then (a trailing one starts from rest on a wire the
    leading one has already set moving). ``"all_on_wire"``: at t = 0 every pantograph is on the
    wire at its own start, the leading one at ``run_from_m`` and the others behind it by their
    offsets (on the modelled wire, anchor spans included), the wire and all pantographs in
    coupled static equilibrium;
    with a run-in distance before the analysis section (:func:`section_settings`) this is the
    start the issue describes codes as using (a pantograph starting in static contact, EN 50318
    leaving the length of the run-in to the user as long as the analysis section is clear of
    the initial transient)."""
    window_behind_m: float | None = None
    """Step only the wire from this far behind the last pantograph (default None: the whole wire
    behind it, today's exact model). The block's trailing edge absorbs (the static pull of the wire
    left behind held constant, plus a dashpot sqrt(T rho) per wire, as ``end_condition="absorbing"``);
    the wire behind it keeps its last position, at rest. See docs/catenary.md, "Stepping window"."""
    window_ahead_m: float | None = None
    """Step only the wire up to this far ahead of the leading pantograph (default None: as far as
    the waves have got), with an absorbing leading edge; the wire beyond stays at rest."""

    def __post_init__(self) -> None:
        require_positive(self.time_step_s, "time_step_s")
        require(self.time_step_s <= 0.01, "time_step_s", f"must be <= 0.01 s, got {self.time_step_s}")
        GeneralizedAlpha(self.spectral_radius)
        require_positive(self.element_length_m, "element_length_m")
        require_positive(self.contact_stiffness_n_m, "contact_stiffness_n_m")
        require(
            self.contact_stiffness_n_m <= MAX_CONTACT_STIFFNESS_N_M,
            "contact_stiffness_n_m",
            f"must be <= {MAX_CONTACT_STIFFNESS_N_M:g} N/m (the validated model takes 50 000; beyond this the contact "
            f"problem does not settle in a step), got {self.contact_stiffness_n_m:g}",
        )
        require(
            isinstance(self.skip_quiet_wire, bool | np.bool_),
            "skip_quiet_wire",
            f"must be True or False, got {self.skip_quiet_wire!r}",
        )
        require(
            self.pantograph_start in ("enter_at_run_from", "all_on_wire"),
            "pantograph_start",
            f"must be 'enter_at_run_from' or 'all_on_wire', got {self.pantograph_start!r}",
        )
        for name in ("window_behind_m", "window_ahead_m"):
            value = getattr(self, name)
            if value is not None:
                require(
                    bool(is_real(value) and np.isfinite(value) and value >= MIN_WINDOW_EDGE_M),
                    name,
                    f"must be None or a length >= {MIN_WINDOW_EDGE_M:g} m, got {value!r}",
                )

    def start_positions_m(self, line: Line, train: Train) -> FloatArray:
        """Where each pantograph's contact point is at t = 0 (front to back): the leading one at
        ``run_from_m``, the others behind it by their offsets."""
        start, _ = self.run_window_m(line)
        starts = start - np.asarray(train.pantograph_offsets_m)
        if self.pantograph_start == "all_on_wire":
            lo = line.model_extent_m[0]
            require(
                starts[-1] >= lo,
                "run_from_m",
                f"with pantograph_start='all_on_wire' the last pantograph starts {train.pantograph_offsets_m[-1]:g} m "
                f"behind run_from_m, at {starts[-1]:g} m, which must lie on the modelled wire (>= {lo:g} m)",
            )
        return starts

    def run_window_m(self, line: Line) -> tuple[float, float]:
        for name in ("run_from_m", "run_to_m"):
            value = getattr(self, name)
            require(value is None or is_real(value), name, f"must be None or a position [m], got {value!r}")
        start = 0.0 if self.run_from_m is None else float(self.run_from_m)
        end = line.length_m if self.run_to_m is None else float(self.run_to_m)
        lo, hi = line.model_extent_m
        require(
            lo <= start < hi,
            "run_from_m",
            f"must lie on the modelled wire [{lo}, {hi}) m, got {start}",
        )
        require(start < end <= hi, "run_to_m", f"must lie in ({start}, {hi}] m, got {end}")
        return start, end


ROW_HISTORIES = (
    "mw_height_m",
    "mw_velocity_m_s",
    "cw_height_m",
    "cw_velocity_m_s",
    "dropper_force_n",
    "support_uplift_m",
)
"""The histories of :class:`CatenaryResult` kept as :class:`models.records.SteppedRows`."""


@dataclass(frozen=True)
class CatenaryResult:
    """Histories of a pantograph-catenary run (SI units, heights upwards).

    Contact-wire heights are measured from its design height at the supports; messenger-wire
    heights from the same datum, so a dropper's clamps sit at ``mw_height_m`` and
    ``cw_height_m``. Only the droppers and supports of the line are reported (not those of the
    anchor spans).

    The per-dropper and per-support histories are :class:`models.records.SteppedRows`: each row
    stored only over the steps it can move in (with a stepping window, while the block holds
    it), so the record grows with the line, not its square. They read as the dense
    (rows, n_steps) arrays (``np.asarray``, indexing, numpy functions); ``.row(i, lo, hi)``
    reads part of one row without them. Dense arrays given here are stored whole.
    """

    time_s: FloatArray
    pantograph_position_m: FloatArray
    """Shape (n_pantographs, n_steps)."""
    contact_force_n: FloatArray
    """Shape (n_pantographs, n_steps); NaN while a pantograph is not on the wire."""
    dropper_x_m: FloatArray
    dropper_span: IntArray
    """Span number 1..n_spans."""
    dropper_length_m: FloatArray
    """Unstretched lengths from the dropper-length problem."""
    dropper_static_force_n: FloatArray
    mw_height_m: SteppedRows
    """Upper clamp height of every dropper (on the messenger, or on its stitch wire for a stitch
    dropper), shape (n_droppers, n_steps)."""
    mw_velocity_m_s: SteppedRows
    cw_height_m: SteppedRows
    cw_velocity_m_s: SteppedRows
    dropper_force_n: SteppedRows
    """Tension-only spring force of every dropper (the FEM's), shape (n_droppers, n_steps)."""
    support_x_m: FloatArray
    support_uplift_m: SteppedRows
    """Contact-wire uplift at every support of the line from its static position without the
    pantographs (EN 50318's uplift at the steady arm; the wire's design height, 0, to round-off):
    its n_spans + 1 supports, or the n_spans - 1 inside it with ``anchor_spans=0``, whose end
    supports are the wires' pinned ends, held rigidly (``support_x_m`` says which).

    Shape (n_supports, n_steps).
    """
    speed_m_s: float
    time_step_s: float
    static_presag_error_m: float
    wall_s: dict[str, float] = field(default_factory=dict)
    """Wall time of each stage: build, static, dynamics."""

    def __post_init__(self) -> None:
        for name in ROW_HISTORIES:
            value = getattr(self, name)
            if not isinstance(value, SteppedRows):
                object.__setattr__(self, name, SteppedRows.from_dense(value))


def _dropper_force(k_d: float, x_mw: FloatArray, x_cw: FloatArray, rest_m: FloatArray) -> FloatArray:
    """k_d max(x_mw + e0 - x_cw, 0): a dropper's spring force from its clamps' displacements
    (computed in place: one array the size of the record, not four)."""
    out = x_mw + rest_m
    out -= x_cw
    np.maximum(out, 0.0, out=out)
    out *= k_d
    return out


@functools.lru_cache(maxsize=4)
def cached_model(line: Line, element_length_m: float) -> CatenaryModel:
    """:func:`models.catenary.build_model`, kept for the next run on the same line in this process
    (ensemble members and study cases share the line's model and its factorised matrices)."""
    return build_model(line, element_length_m)


def simulate(
    line_or_model: Line | CatenaryModel,
    train: Train,
    settings: SimulationSettings | None = None,
    progress: Callable[[float], None] | None = None,
) -> CatenaryResult:
    """Run the pantographs of ``train`` along the line and record the histories.

    ``progress(fraction)`` is called now and then during the time stepping (it may raise to
    abort the run).
    """
    settings = SimulationSettings() if settings is None else settings
    require(
        isinstance(line_or_model, Line | CatenaryModel),
        "line",
        f"must be a Line (or a CatenaryModel built from one), got {type(line_or_model).__name__}",
    )
    require(isinstance(train, Train), "train", f"must be a Train, got {type(train).__name__}")
    require(
        isinstance(settings, SimulationSettings),
        "settings",
        f"must be a SimulationSettings or None, got {type(settings).__name__}",
    )
    below_wave_speed(
        line_or_model.line if isinstance(line_or_model, CatenaryModel) else line_or_model, train.speed_m_s, "speed_m_s"
    )
    t0 = time.perf_counter()
    if isinstance(line_or_model, CatenaryModel):
        model = line_or_model
    else:
        model = cached_model(line_or_model, settings.element_length_m)
    t_build = time.perf_counter()
    line, mesh = model.line, model.mesh
    run_from, run_to = settings.run_window_m(line)
    speed = train.speed_m_s
    offsets = np.asarray(train.pantograph_offsets_m)
    dt = settings.time_step_s
    n_steps = int(np.ceil((run_to - run_from + offsets[-1]) / (speed * dt))) + 1
    time_s = np.arange(n_steps, dtype=np.float64) * dt
    positions = run_from + speed * time_s[None, :] - offsets[:, None]
    if settings.pantograph_start == "enter_at_run_from":
        on_wire = (positions >= run_from) & (positions <= run_to)
    else:  # each on the wire from its own start
        settings.start_positions_m(line, train)
        on_wire = positions <= run_to
    k_c = settings.contact_stiffness_n_m
    k_d = model.dropper_stiffness_n_m
    x = _initial_static(model, train, positions[:, 0], on_wire[:, 0], k_c)
    t_static = time.perf_counter()

    windowed = settings.window_behind_m is not None or settings.window_ahead_m is not None
    require(
        not (windowed and line.stitch_wire is not None),
        "window_behind_m",
        "the stepping window is not available on a line with stitch wires (its edges cut the two main "
        "wires' beam elements only); step the whole line",
    )
    if windowed:
        window_takes(line, "window_behind_m" if settings.window_behind_m is not None else "window_ahead_m")
    stepper = _Stepper(model, train, settings)
    in_line = np.flatnonzero(mesh.dropper_in_line)
    sup_nodes = mesh.support_nodes[mesh.line_support]
    sup_idx = model.to_free(mesh.dof(sup_nodes, CW))
    active = quiet_front(model, train, time_s, run_from) if settings.skip_quiet_wire else None
    contact_force, rec = stepper.run(
        x,
        positions,
        on_wire,
        np.concatenate([model.dropper_mw[in_line], model.dropper_cw[in_line], sup_idx]),
        active_dofs=active,
        progress=progress,
        window_m=(settings.window_behind_m, settings.window_ahead_m),
    )
    t_dyn = time.perf_counter()

    nd = in_line.size
    parts = (np.arange(nd), np.arange(nd, 2 * nd), np.arange(2 * nd, rec.x.shape[0]))
    x_mw, x_cw, x_sup = (rec.x.take(p) for p in parts)
    e0, h = model.dropper_rest_elongation_m[in_line], line.system_height_m
    force = derived(functools.partial(_dropper_force, k_d), x_mw, x_cw, per_row=(e0,))
    static_sup = model.static.displacement_m[model.free][sup_idx]
    return CatenaryResult(
        time_s=time_s,
        pantograph_position_m=positions,
        contact_force_n=contact_force,
        dropper_x_m=mesh.x_m[mesh.dropper_nodes[in_line]],
        dropper_span=mesh.dropper_span[in_line],
        dropper_length_m=model.design.length_m[in_line],
        dropper_static_force_n=model.static.dropper_force_n[in_line],
        mw_height_m=derived(lambda a: a + h, x_mw),
        mw_velocity_m_s=rec.v.take(parts[0]),
        cw_height_m=x_cw,
        cw_velocity_m_s=rec.v.take(parts[1]),
        dropper_force_n=force,
        support_x_m=mesh.x_m[sup_nodes],
        support_uplift_m=derived(lambda a, s: a - s, x_sup, per_row=(static_sup,)),
        speed_m_s=speed,
        time_step_s=dt,
        static_presag_error_m=model.static.presag_error_m,
        wall_s={"build": t_build - t0, "static": t_static - t_build, "dynamics": t_dyn - t_static},
    )


def section_settings(
    section_m: tuple[float, float],
    run_in_m: float,
    run_out_m: float,
    base: SimulationSettings | None = None,
) -> SimulationSettings:
    """Settings that start every pantograph on the wire in coupled static equilibrium at least
    ``run_in_m`` before the analysis section (the leading one exactly, the others further back by
    their offsets) and keep each in contact until ``run_out_m`` past its end
    (``pantograph_start="all_on_wire"``; the other settings from ``base``)."""
    require(np.shape(section_m) == (2,), "section_m", f"must be (start, end) [m], got {section_m!r}")
    start, end = section_m
    for name, value in (("section_m", start), ("section_m", end), ("run_in_m", run_in_m), ("run_out_m", run_out_m)):
        require(is_real(value) and bool(np.isfinite(value)), name, f"must be finite numbers [m], got {value!r}")
    require(end > start, "section_m", f"end must exceed start, got {section_m}")
    require(run_in_m >= 0.0, "run_in_m", f"must be >= 0 m, got {run_in_m}")
    require(run_out_m >= 0.0, "run_out_m", f"must be >= 0 m, got {run_out_m}")
    require(base is None or isinstance(base, SimulationSettings), "base", f"must be SimulationSettings, got {base!r}")
    return dataclasses.replace(
        base or SimulationSettings(),
        run_from_m=start - run_in_m,
        run_to_m=end + run_out_m,
        pantograph_start="all_on_wire",
    )


SIGNAL_SPEED_MARGIN = 1.1
"""Factor on :func:`stepped_signal_speed_m_s`'s estimate in the quiet front: the estimate is 2-3 %
above the Hermite mesh's acoustic branch under generalized-alpha (a Bloch analysis, rho_inf =
0.7), but its optical branch, at the grid scale, runs up to 30 % faster (198 against 152 m/s on
the EN 50318 contact wire at 0.5 m and 1 ms) while losing 0.25-1.3 % a step."""


def stepped_signal_speed_m_s(wire: Wire, element_length_m: float, time_step_s: float) -> float:
    """How fast a disturbance travels along a tensioned beam as the mesh and the step carry it
    [m/s], estimated: the group velocity d omega / d k of rho omega^2 = T k^2 + EI k^4 up to the
    mesh's shortest wave, k = pi / h, each reduced by the implicit step's dispersion, 1 / (1 +
    (omega dt / 2)^2) (the trapezoidal rule's d Omega / d omega, Omega = (2 / dt) atan(omega dt /
    2); generalized-alpha's is alike at the frequencies that travel). On the EN 50318 wires at a
    0.5 m mesh and a 1 ms step this is 139-152 m/s, below 1.5 times the string speed sqrt(T /
    rho); it is above it on finer meshes with shorter steps (0.4 m and 0.5 ms or less) and on a
    stiff wire (EI = 1e5 N m^2: 830 m/s)."""
    k = np.geomspace(1e-6 * np.pi / element_length_m, np.pi / element_length_m, 4097)
    t, ei, rho = wire.tension_n, wire.bending_stiffness_nm2, wire.mass_per_length_kg_m
    omega = np.sqrt((t * k**2 + ei * k**4) / rho)
    group = (t * k + 2.0 * ei * k**3) / (rho * omega)
    return float(np.max(group / (1.0 + (0.5 * omega * time_step_s) ** 2)))


def quiet_front(
    model: CatenaryModel,
    train: Train,
    time_s: FloatArray,
    run_from_m: float,
    margin_m: float = 60.0,
) -> IntArray:
    """Number of free DOFs to step at each time: those the disturbance can have reached.

    The run starts from rest in the static state, so the wire ahead of the waves leaving the
    pantographs stays at rest. With the front moving at 1.5 times the fastest string wave (or
    the train), or at the fastest bending wave the mesh and the step carry if that is faster
    (:func:`stepped_signal_speed_m_s`: a stiff wire), plus a margin, what lies beyond differs
    from rest by less than the static solution's own round-off (about 1e-12 m, checked in the
    tests): those DOFs are not stepped.
    """
    line = model.line
    st = line.stitch_wire
    stitch = 0.0 if st is None else (st.tension_n / st.mass_per_length_kg_m) ** 0.5
    h = float(np.min(np.diff(model.mesh.x_m)))
    dt = float(time_s[1] - time_s[0]) if time_s.size > 1 else 0.0
    bending = SIGNAL_SPEED_MARGIN * max(stepped_signal_speed_m_s(w, h, dt) for w in (line.messenger, line.contact))
    speed = max(1.5 * max(line.messenger.wave_speed_m_s, line.contact.wave_speed_m_s, stitch, train.speed_m_s), bending)
    front = run_from_m + margin_m + speed * time_s
    dof_x = model.mesh.x_m[model.mesh.node_of_dof(model.free)]
    return np.minimum(np.searchsorted(dof_x, front, side="right"), model.free.size).astype(np.int64)


def _initial_static(
    model: CatenaryModel,
    train: Train,
    positions: FloatArray,
    on_wire: npt.NDArray[np.bool_],
    k_c: float,
) -> FloatArray:
    """Static catenary displacement (free DOFs) in equilibrium with the pantographs on the wire."""
    x = model.static.displacement_m[model.free]
    active = np.flatnonzero(on_wire)
    if active.size == 0:
        return x
    lam = np.array([train.pantographs[p].static_force_n for p in active])
    for _ in range(30):
        state = model.static_with_loads([(float(positions[p]), float(f)) for p, f in zip(active, lam, strict=True)])
        x = state.displacement_m[model.free]
        new = np.empty_like(lam)
        for i, p in enumerate(active):
            idx, wts = model.contact_vector(float(positions[p]))
            new[i] = _pantograph_equilibrium(train, int(p), float(wts @ x[idx]), k_c, train.speed_m_s)[0]
        if np.max(np.abs(new - lam)) < 1e-9:
            break
        lam = new
    return x


__all__ = [
    "CatenaryResult",
    "SimulationSettings",
    "below_wave_speed",
    "cached_model",
    "quiet_front",
    "section_settings",
    "simulate",
]
