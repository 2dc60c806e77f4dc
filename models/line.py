"""Line description: catenary geometry, wires, droppers, supports and damping (SI units).

Every parameter object is an immutable dataclass that validates itself on construction and
raises :class:`ValueError` naming the parameter and the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

GRAVITY_M_S2 = 9.81
"""Gravitational acceleration used throughout (the value of the EN 50318 literature)."""


def require(condition: bool, name: str, reason: str) -> None:
    """Raise ``ValueError("<name>: <reason>")`` unless ``condition`` holds."""
    if not condition:
        raise ValueError(f"{name}: {reason}")


def is_real(value: object) -> bool:
    """A real number: an int, a float or a numpy one (``True`` is not one, nor is ``"1"``)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def require_finite(value: float, name: str) -> None:
    """A real number (:func:`is_real`) that is finite."""
    require(is_real(value) and math.isfinite(value), name, f"must be a finite number, got {value!r}")


def require_at_most(
    value: float, maximum: float, name: str, why: str = "beyond any built catenary; check the units"
) -> None:
    """Raise ``ValueError("<name>: must be <= maximum ... (why)")`` above the plausible range."""
    require(value <= maximum, name, f"must be <= {maximum:g}, got {value!r} ({why})")


def require_positive(value: float, name: str) -> None:
    require_finite(value, name)
    require(value > 0, name, f"must be > 0, got {value!r}")


def require_non_negative(value: float, name: str) -> None:
    require_finite(value, name)
    require(value >= 0, name, f"must be >= 0, got {value!r}")


# Upper bounds of the line's parameters: each at least ten times beyond any catenary built
# (heaviest wires ~40 kN, ~2 kg/m, EI ~200 N m^2; spans <= 80 m; system heights 1-2 m; a 1 m
# bronze dropper of 10 mm^2 has EA/L ~ 1e6 N/m). Not tuned to any case: they keep the
# arithmetic far from overflow and reject values whose units are wrong.
MAX_TENSION_N = 1.0e6
MAX_MASS_PER_LENGTH_KG_M = 100.0
MAX_BENDING_STIFFNESS_NM2 = 1.0e6
MAX_SPANS = 1000
"""A tension section has some 20-30 spans; 1000 spans (some 60 km of line) is beyond any one model
(and keeps a mistyped count from building a line that fills the memory)."""
MAX_SPAN_LENGTH_M = 1000.0
MAX_SYSTEM_HEIGHT_M = 20.0
MAX_DROPPER_STIFFNESS_N_M = 1.0e8
MAX_POINT_MASS_KG = 1000.0
MAX_ANCHOR_SPANS = 10
MAX_SUPPORT_STIFFNESS_N_M = 1.0e12
MIN_DROPPER_GAP_M = 0.05
"""Least distance of a dropper from a support or another dropper: a clamp is ~5 cm long."""
MAX_RAYLEIGH_ALPHA_1_S = 2.0 * math.tau * 20.0
"""alpha >= 2 omega makes every mode up to 20 Hz (EN 50318's band) at least critically damped."""
MAX_RAYLEIGH_BETA_S = 2.0 / (math.tau * 0.5)
"""beta >= 2 / omega makes every mode from 0.5 Hz up at least critically damped."""
OVERDAMPED = "beyond it the wire modes of EN 50318's 0.5-20 Hz band are overdamped"


@dataclass(frozen=True)
class Wire:
    """A tensioned wire modelled as an Euler-Bernoulli beam under axial tension."""

    tension_n: float
    mass_per_length_kg_m: float
    bending_stiffness_nm2: float

    def __post_init__(self) -> None:
        require_positive(self.tension_n, "tension_n")
        require_at_most(self.tension_n, MAX_TENSION_N, "tension_n")
        require_positive(self.mass_per_length_kg_m, "mass_per_length_kg_m")
        require_at_most(self.mass_per_length_kg_m, MAX_MASS_PER_LENGTH_KG_M, "mass_per_length_kg_m")
        require_non_negative(self.bending_stiffness_nm2, "bending_stiffness_nm2")
        require_at_most(self.bending_stiffness_nm2, MAX_BENDING_STIFFNESS_NM2, "bending_stiffness_nm2")

    @property
    def wave_speed_m_s(self) -> float:
        """Transverse wave speed of the taut string, c = sqrt(T / rho)."""
        return math.sqrt(self.tension_n / self.mass_per_length_kg_m)


@dataclass(frozen=True)
class SteadyArm:
    """Registration (steady) arm holding the contact wire at every support.

    A point mass on the contact wire with an optional vertical spring. In the static state the
    arm carries whatever vertical force puts the contact wire at its design height at the
    support; dynamically that force stays constant (a hinged arm) and the spring, if any, acts
    on the uplift.
    """

    mass_kg: float = 1.0
    vertical_stiffness_n_m: float = 0.0

    def __post_init__(self) -> None:
        require_non_negative(self.mass_kg, "steady_arm.mass_kg")
        require_at_most(self.mass_kg, MAX_POINT_MASS_KG, "steady_arm.mass_kg")
        require_non_negative(self.vertical_stiffness_n_m, "steady_arm.vertical_stiffness_n_m")
        require_at_most(self.vertical_stiffness_n_m, MAX_SUPPORT_STIFFNESS_N_M, "steady_arm.vertical_stiffness_n_m")


def positions_tuple(value: object, name: str) -> tuple[Any, ...]:
    """A tuple of the positions given as a tuple, list or 1-D array (``ValueError`` naming ``name``
    for anything else: None, a number, a 0-d array, a dict)."""
    ok = isinstance(value, tuple | list) or (isinstance(value, np.ndarray) and value.ndim == 1)
    require(ok, name, f"must be a sequence of positions [m], got {value!r}")
    return tuple(value)  # type: ignore[arg-type]


def check_dropper_layout(length_m: float, positions_m: tuple[float, ...], name: str) -> tuple[float, ...]:
    """Dropper positions from a span's first support: finite, at least MIN_DROPPER_GAP_M from the
    supports and from each other, increasing. Returns them as floats."""
    for i, p in enumerate(positions_m):
        require_finite(p, f"{name}[{i}]")
    positions = tuple(float(p) for p in positions_m)
    gap = MIN_DROPPER_GAP_M
    for i, p in enumerate(positions):
        require(
            gap <= p <= length_m - gap,
            f"{name}[{i}]",
            f"{p:g} m is outside its span or closer than {gap:g} m to a support (span 0..{length_m:g} m)",
        )
    for i in range(1, len(positions)):
        require(
            positions[i] >= positions[i - 1] + gap,
            f"{name}[{i}]",
            f"positions must increase along the span by at least {gap:g} m (a clamp's length)",
        )
    return positions


@dataclass(frozen=True)
class Span:
    """One span of a line: its length, its droppers (positions from its first support) and the
    mid-span pre-sag of its contact wire (downwards positive, parabolic along the span)."""

    length_m: float
    dropper_positions_m: tuple[float, ...] = ()
    contact_wire_presag_m: float = 0.0

    def __post_init__(self) -> None:
        require_positive(self.length_m, "length_m")
        require_at_most(self.length_m, MAX_SPAN_LENGTH_M, "length_m")
        given = positions_tuple(self.dropper_positions_m, "dropper_positions_m")
        positions = check_dropper_layout(self.length_m, given, "dropper_positions_m")
        object.__setattr__(self, "dropper_positions_m", positions)
        require_non_negative(self.contact_wire_presag_m, "contact_wire_presag_m")
        object.__setattr__(self, "length_m", float(self.length_m))
        object.__setattr__(self, "contact_wire_presag_m", float(self.contact_wire_presag_m))


MIN_STITCH_TENSION_N = 100.0
"""Least stitch-wire tension: at it a 0.31 kg/m wire over 18 m already sags 1.2 m under its own
weight (q L^2 / (8 T); real ones are tensioned to 2.8-3.5 kN). Whether a given tension holds its
droppers is found by the dropper design, which names ``stitch_wire.tension_n``."""


@dataclass(frozen=True)
class StitchWire:
    """Stitch wire at every support (stitched catenary, e.g. Re 250 / Re 330: Bz 35 mm^2,
    0.31 kg/m, 14-18 m, 2.8-3.5 kN).

    A tensioned string (its bending stiffness, ~10 N m^2, is negligible against T h^2) clamped
    to the messenger at x_s -+ length_m / 2 around the support x_s; its droppers hang from it at
    ``dropper_positions_m`` measured from the support (negative: before it) and hold the
    contact wire like the other droppers.
    """

    length_m: float
    tension_n: float
    mass_per_length_kg_m: float = 0.31
    dropper_positions_m: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        require_positive(self.length_m, "stitch_wire.length_m")
        require_at_most(self.length_m, MAX_SPAN_LENGTH_M, "stitch_wire.length_m")
        require_finite(self.tension_n, "stitch_wire.tension_n")
        require(
            self.tension_n >= MIN_STITCH_TENSION_N,
            "stitch_wire.tension_n",
            f"must be >= {MIN_STITCH_TENSION_N:g} N, got {self.tension_n!r}",
        )
        require_at_most(self.tension_n, MAX_TENSION_N, "stitch_wire.tension_n")
        require_positive(self.mass_per_length_kg_m, "stitch_wire.mass_per_length_kg_m")
        require_at_most(self.mass_per_length_kg_m, MAX_MASS_PER_LENGTH_KG_M, "stitch_wire.mass_per_length_kg_m")
        given = positions_tuple(self.dropper_positions_m, "stitch_wire.dropper_positions_m")
        for i, p in enumerate(given):
            require_finite(p, f"stitch_wire.dropper_positions_m[{i}]")
        positions = tuple(float(p) for p in given)
        object.__setattr__(self, "dropper_positions_m", positions)
        gap, half = MIN_DROPPER_GAP_M, 0.5 * float(self.length_m)
        for i, p in enumerate(positions):
            require(
                gap <= abs(p) <= half - gap,
                f"stitch_wire.dropper_positions_m[{i}]",
                f"{p:g} m from the support is outside the stitch wire (+-{half:g} m) or closer than {gap:g} m "
                "to its clamps or to the support",
            )
            require(
                i == 0 or p >= positions[i - 1] + gap,
                f"stitch_wire.dropper_positions_m[{i}]",
                f"positions must increase by at least {gap:g} m (a clamp's length)",
            )


EndCondition = Literal["pinned", "absorbing"]
RayleighBetaScope = Literal["wires", "wires_and_taut_droppers"]


@dataclass(frozen=True)
class Line:
    """A simple catenary (one messenger wire MW, one contact wire CW, optionally stitch wires).

    Heights are measured upwards from the design height of the contact wire at the supports;
    the messenger wire is held ``system_height_m`` above it at every support.

    Identical spans: ``n_spans`` spans of ``span_length_m``; ``dropper_positions_m`` are measured
    from the start support of each span, ``contact_wire_presag_m`` is the mid-span pre-sag of
    the contact wire (downwards positive, parabolic along the span). Spans that differ:
    ``spans``, one :class:`Span` each; the uniform fields are then set from it (``n_spans`` its
    number, the other three those of span 1: read the layout through :attr:`layout`), and
    identical spans given this way make the same Line as the uniform fields. ``stitch_wire``:
    a :class:`StitchWire` at every support of the model (anchor spans included), or none; its
    droppers are droppers of the adjacent spans, numbered with the others in position order.

    ``anchor_spans`` extra spans with droppers are modelled beyond each end of the line (copies
    of its first and last span); past them both wires are ``end_condition``: ``"pinned"`` (held) or
    ``"absorbing"`` (the static reaction held as a constant force plus a dashpot of the string's
    impedance sqrt(T rho), which absorbs transverse waves). With ``anchor_spans=0`` the line's two
    end supports are the wires' pinned ends (held rigidly: no steady arm, no uplift history), so
    that needs ``"pinned"``.
    """

    n_spans: int
    span_length_m: float
    dropper_positions_m: tuple[float, ...]
    system_height_m: float
    messenger: Wire
    contact: Wire
    contact_wire_presag_m: float = 0.0
    dropper_stiffness_n_m: float = 100_000.0
    dropper_clamp_mass_mw_kg: float = 0.0
    dropper_clamp_mass_cw_kg: float = 0.0
    steady_arm: SteadyArm = field(default_factory=SteadyArm)
    mw_support_stiffness_n_m: float | None = None
    anchor_spans: int = 1
    end_condition: EndCondition = "pinned"
    rayleigh_alpha_1_s: float = 0.0
    rayleigh_beta_s: float = 0.0
    rayleigh_beta_on: RayleighBetaScope = "wires"
    """What the Rayleigh stiffness term beta K damps. ``"wires"`` (default, unchanged): the wires'
    stiffness (with the support springs), not the droppers; a slack dropper then has no damping
    from the Rayleigh term either way. ``"wires_and_taut_droppers"``: beta times the whole
    assembled stiffness with every dropper taut (beta k_d on each dropper's elongation rate,
    constant in time, also while a dropper is slack), the convention of codes that form C =
    alpha M + beta K once from the assembled initial stiffness (the issue notes that many do;
    on the reference line at 320 km/h the choice moves sigma by about 4 % and the actual
    minimum by up to 45 %). The reference data gives beta = 1e-4 s without saying which
    stiffness it multiplies."""
    spans: tuple[Span, ...] | None = None
    stitch_wire: StitchWire | None = None

    def __post_init__(self) -> None:
        given_spans = self.spans
        if given_spans is not None:
            self._set_from_spans()
        require(
            isinstance(self.n_spans, int) and not isinstance(self.n_spans, bool),
            "n_spans",
            "must be an integer",
        )
        require(self.n_spans >= 1, "n_spans", f"must be >= 1, got {self.n_spans}")
        require_at_most(self.n_spans, MAX_SPANS, "n_spans", "beyond any one model of a line")
        require_positive(self.span_length_m, "span_length_m")
        require_at_most(self.span_length_m, MAX_SPAN_LENGTH_M, "span_length_m")
        for name, kind in (("messenger", Wire), ("contact", Wire), ("steady_arm", SteadyArm)):
            value = getattr(self, name)
            require(isinstance(value, kind), name, f"must be a {kind.__name__}, got {value!r}")
        require(
            self.stitch_wire is None or isinstance(self.stitch_wire, StitchWire),
            "stitch_wire",
            f"must be a StitchWire or None, got {self.stitch_wire!r}",
        )
        given = positions_tuple(self.dropper_positions_m, "dropper_positions_m")
        positions = check_dropper_layout(self.span_length_m, given, "dropper_positions_m")
        object.__setattr__(self, "dropper_positions_m", positions)
        require_positive(self.system_height_m, "system_height_m")
        require_at_most(self.system_height_m, MAX_SYSTEM_HEIGHT_M, "system_height_m")
        for i, sp in enumerate(given_spans or ()):
            require(
                sp.contact_wire_presag_m < self.system_height_m,
                f"spans[{i}].contact_wire_presag_m",
                f"must be in [0, system_height_m), got {sp.contact_wire_presag_m}",
            )
        require_finite(self.contact_wire_presag_m, "contact_wire_presag_m")
        require(
            0.0 <= self.contact_wire_presag_m < self.system_height_m,
            "contact_wire_presag_m",
            f"must be in [0, system_height_m), got {self.contact_wire_presag_m}",
        )
        require_positive(self.dropper_stiffness_n_m, "dropper_stiffness_n_m")
        require_at_most(self.dropper_stiffness_n_m, MAX_DROPPER_STIFFNESS_N_M, "dropper_stiffness_n_m")
        for name in ("dropper_clamp_mass_mw_kg", "dropper_clamp_mass_cw_kg"):
            require_non_negative(getattr(self, name), name)
            require_at_most(getattr(self, name), MAX_POINT_MASS_KG, name)
        if self.mw_support_stiffness_n_m is not None:
            require_positive(self.mw_support_stiffness_n_m, "mw_support_stiffness_n_m")
            require_at_most(self.mw_support_stiffness_n_m, MAX_SUPPORT_STIFFNESS_N_M, "mw_support_stiffness_n_m")
        require(
            isinstance(self.anchor_spans, int)
            and not isinstance(self.anchor_spans, bool)
            and 0 <= self.anchor_spans <= MAX_ANCHOR_SPANS,
            "anchor_spans",
            f"must be an integer in [0, {MAX_ANCHOR_SPANS}], got {self.anchor_spans!r}",
        )
        require(
            self.end_condition in ("pinned", "absorbing"),
            "end_condition",
            f"must be 'pinned' or 'absorbing', got {self.end_condition!r}",
        )
        require(
            self.anchor_spans > 0 or self.end_condition == "pinned",
            "anchor_spans",
            "must be at least 1 with end_condition 'absorbing': without anchor spans the line's end supports are "
            "the wires' ends, and an absorbing end (a constant force and a dashpot) holds nothing up there",
        )
        require_non_negative(self.rayleigh_alpha_1_s, "rayleigh_alpha_1_s")
        require_at_most(self.rayleigh_alpha_1_s, MAX_RAYLEIGH_ALPHA_1_S, "rayleigh_alpha_1_s", OVERDAMPED)
        require_non_negative(self.rayleigh_beta_s, "rayleigh_beta_s")
        require_at_most(self.rayleigh_beta_s, MAX_RAYLEIGH_BETA_S, "rayleigh_beta_s", OVERDAMPED)
        require(
            self.rayleigh_beta_on in ("wires", "wires_and_taut_droppers"),
            "rayleigh_beta_on",
            f"must be 'wires' or 'wires_and_taut_droppers', got {self.rayleigh_beta_on!r}",
        )
        if self.stitch_wire is not None:
            self._check_stitch(self.stitch_wire)
        self._check_every_span_hung()

    def _check_every_span_hung(self) -> None:
        """A line with droppers has droppers in every span (its own or a stitch wire's): over a span
        without any its contact wire hangs free, sagging q L^2 / (8 T) whatever pre-sag is asked
        (0.30 m over 60 m of the EN 50318 contact wire), and nothing reports it (a line with no
        droppers at all, bare wires, is a valid line)."""
        if self.stitch_wire is not None and self.stitch_wire.dropper_positions_m:
            return
        spans = self.spans
        if spans is None:
            return  # identical spans: all or none hung
        q_n_m = self.contact.mass_per_length_kg_m * GRAVITY_M_S2
        if any(sp.dropper_positions_m for sp in spans):
            for i, sp in enumerate(spans):
                require(
                    len(sp.dropper_positions_m) > 0,
                    f"spans[{i}].dropper_positions_m",
                    f"span {i + 1} has no droppers while others have: its contact wire would hang free over "
                    f"{sp.length_m:g} m, sagging q L^2 / (8 T) = "
                    f"{q_n_m * sp.length_m**2 / (8 * self.contact.tension_n):.3f} m "
                    f"whatever pre-sag is asked ({sp.contact_wire_presag_m:g} m)",
                )

    @classmethod
    def from_spans(cls, spans: tuple[Span, ...], **fields: object) -> Line:
        """A line of the given spans (the uniform fields set from them), the other fields given."""
        require(isinstance(spans, tuple | list) and len(spans) >= 1, "spans", "must hold at least one span")
        first = spans[0]
        require(isinstance(first, Span), "spans[0]", f"must be a Span, got {type(first).__name__}")
        layout: dict[str, object] = {
            "n_spans": len(spans),
            "span_length_m": first.length_m,
            "dropper_positions_m": first.dropper_positions_m,
        }
        return cls(**layout, **fields, spans=tuple(spans))  # type: ignore[arg-type]

    def _set_from_spans(self) -> None:
        """``spans`` given: check them, set the uniform fields from them (identical spans: the
        uniform Line itself, ``spans`` None)."""
        spans = self.spans
        require(isinstance(spans, tuple | list) and len(spans) >= 1, "spans", "must hold at least one span")
        assert spans is not None
        for i, sp in enumerate(spans):
            require(isinstance(sp, Span), f"spans[{i}]", f"must be a Span, got {type(sp).__name__}")
        spans = tuple(spans)
        first = spans[0]
        object.__setattr__(self, "n_spans", len(spans))
        object.__setattr__(self, "span_length_m", first.length_m)
        object.__setattr__(self, "dropper_positions_m", first.dropper_positions_m)
        object.__setattr__(self, "contact_wire_presag_m", first.contact_wire_presag_m)
        object.__setattr__(self, "spans", None if all(sp == first for sp in spans) else spans)

    def _check_stitch(self, st: StitchWire) -> None:
        """Each stitch wire fits its adjacent spans: it ends at least MIN_DROPPER_GAP_M before the
        span's droppers and before the stitch wire of the span's other support."""
        require(isinstance(st, StitchWire), "stitch_wire", f"must be a StitchWire, got {type(st).__name__}")
        gap, half = MIN_DROPPER_GAP_M, 0.5 * st.length_m
        first, last = 1 - self.anchor_spans, self.n_spans + self.anchor_spans
        spans = self.modelled_spans()
        for k, _, sp in spans:
            name = "span_length_m" if self.spans is None else f"spans[{min(max(k, 1), self.n_spans) - 1}]"
            ends = (k > first) + (k < last)  # stitched supports at this span's ends
            require(
                ends * half + gap <= sp.length_m,
                "stitch_wire.length_m",
                f"{st.length_m:g} m does not fit span {k} of {sp.length_m:g} m with the stitch wire of its other "
                f"support ({name})",
            )
        for k, _, sp in spans:
            name = "span_length_m" if self.spans is None else f"spans[{min(max(k, 1), self.n_spans) - 1}]"
            for i, p in enumerate(sp.dropper_positions_m):
                inside = (k > first and p < half + gap) or (k < last and p > sp.length_m - half - gap)
                require(
                    not inside,
                    f"{name}.dropper_positions_m[{i}]" if self.spans is not None else f"dropper_positions_m[{i}]",
                    f"{p:g} m lies under the stitch wire ({half:g} m each side of the support, plus {gap:g} m): "
                    "droppers there hang from the stitch wire (stitch_wire.dropper_positions_m)",
                )

    @property
    def layout(self) -> tuple[Span, ...]:
        """The n_spans spans of the line (anchor spans excluded)."""
        if self.spans is not None:
            return self.spans
        return (Span(self.span_length_m, self.dropper_positions_m, self.contact_wire_presag_m),) * self.n_spans

    def modelled_spans(self) -> tuple[tuple[int, float, Span], ...]:
        """(span number, start x [m], span) of every modelled span, 1 - anchor_spans ..
        n_spans + anchor_spans; an anchor span copies the line's first or last span."""
        a, n = self.anchor_spans, self.n_spans
        if self.spans is None:
            sp = self.layout[0]
            return tuple((k, (k - 1) * self.span_length_m, sp) for k in range(1 - a, n + a + 1))
        layout = self.layout
        supports = self.support_positions_m
        first, last = layout[0], layout[-1]
        before = [(1 - j, -j * first.length_m, first) for j in range(a, 0, -1)]
        inner = [(k + 1, supports[k], layout[k]) for k in range(n)]
        after = [(n + j, supports[-1] + (j - 1) * last.length_m, last) for j in range(1, a + 1)]
        return tuple(before + inner + after)

    def span_droppers(self, span: int) -> tuple[tuple[float, ...], tuple[bool, ...]]:
        """Positions from its first support of every dropper of modelled span ``span`` in
        position order (the stitch droppers of its supports included) and whether each hangs
        from a stitch wire."""
        a, n = self.anchor_spans, self.n_spans
        sp = self.layout[min(max(span, 1), n) - 1]
        items = [(p, False) for p in sp.dropper_positions_m]
        if self.stitch_wire is not None:
            rel = self.stitch_wire.dropper_positions_m
            if span > 1 - a:
                items += [(p, True) for p in rel if p > 0]
            if span < n + a:
                items += [(sp.length_m + p, True) for p in rel if p < 0]
        items.sort()
        return tuple(p for p, _ in items), tuple(s for _, s in items)

    @property
    def droppers_per_span(self) -> tuple[int, ...]:
        """Number of droppers of each span of the line (stitch droppers included)."""
        return tuple(len(self.span_droppers(k)[0]) for k in range(1, self.n_spans + 1))

    @property
    def span_lengths_m(self) -> tuple[float, ...]:
        return tuple(sp.length_m for sp in self.layout)

    @property
    def length_m(self) -> float:
        if self.spans is None:
            return self.n_spans * self.span_length_m
        return self.support_positions_m[-1]

    @property
    def support_positions_m(self) -> tuple[float, ...]:
        """Positions of the n_spans + 1 supports of the line (anchor spans excluded)."""
        if self.spans is None:
            return tuple(i * self.span_length_m for i in range(self.n_spans + 1))
        out = [0.0]
        for sp in self.spans:
            out.append(out[-1] + sp.length_m)
        return tuple(out)

    @property
    def model_extent_m(self) -> tuple[float, float]:
        """Where the modelled wire (anchor spans included) starts and ends [m]."""
        first, last = self.layout[0], self.layout[-1]
        return -self.anchor_spans * first.length_m, self.length_m + self.anchor_spans * last.length_m

    def presag_profile_m(self, x_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Requested contact-wire height at x (<= 0): -presag * 4 xi (1 - xi) within each span
        (xi = (x - span start) / span length; each span its own pre-sag)."""
        if self.spans is None:
            xi = np.mod(np.asarray(x_m, dtype=float) / self.span_length_m, 1.0)
            return -self.contact_wire_presag_m * 4.0 * xi * (1.0 - xi)
        table = self.modelled_spans()
        starts = np.array([s for _, s, _ in table])
        lengths = np.array([sp.length_m for _, _, sp in table])
        presags = np.array([sp.contact_wire_presag_m for _, _, sp in table])
        x = np.asarray(x_m, dtype=float)
        k = np.clip(np.searchsorted(starts, x, side="right") - 1, 0, starts.size - 1)
        xi = np.clip((x - starts[k]) / lengths[k], 0.0, 1.0)
        return -presags[k] * 4.0 * xi * (1.0 - xi)
