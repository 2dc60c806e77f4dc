"""The paper's laboratory drop rig (Table I) with the multibody dropper of :mod:`models.dropper`.

Rig: the dropper's top end hangs from a spring k1 through a force sensor; the masses above
(m_s1) and below (m_s2) the sensor move with the top end. The bottom end carries m_c1, and m_c2
hangs from m_c1 on a spring k2. Everything but the dropper moves vertically only.

Test: starting from the static state with the dropper taut, m_c1 and m_c2 are lifted by h (the
dropper goes slack; k2 keeps its static stretch, since m_c2 still hangs from m_c1) and held
until the rig is at rest: the top assembly settles at its own equilibrium, the slack dropper
at its static bowed shape. Then m_c1 and m_c2 are released. The virtual sensor force is the
internal force between m_s1 and m_s2: F_sensor = F_k1 - m_s1 (g + a).

Damping of the rig's springs is not given by the paper. Viscous dampers in parallel with k1 and
k2 are parameters (damping ratios of each spring's own mode); the default (0.3 of critical) and
what happens without them are in docs/dropper.md.

Command::

    python -m models.dropper_rig --out DIR [--duration 3] [--k1-damping 0.3] [--k2-damping 0.3]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .dropper import (
    Chain,
    ChainHistory,
    ChainSettings,
    DropperResult,
    DropperWire,
    FloatArray,
    KernelParameters,
    assemble,
    output_layout,
)
from .dropper_kernel import run_rig
from .line import GRAVITY_M_S2, require, require_non_negative, require_positive

TopStart = Literal["lifted_equilibrium", "taut_static"]


@dataclass(frozen=True)
class RigParameters:
    """The drop rig of the paper's Table I (SI units) and the damping it does not state."""

    k1_n_m: float = 20_177.0
    k2_n_m: float = 998.0
    ms1_kg: float = 0.49
    ms2_kg: float = 0.55
    mc1_kg: float = 3.5
    mc2_kg: float = 5.0
    lift_m: float = 0.070
    length_m: float = 1.070
    k1_damping_ratio: float = 0.3
    """Viscous damping of k1 as a ratio of critical for the top assembly on k1."""
    k2_damping_ratio: float = 0.3
    """Viscous damping of k2 as a ratio of critical for m_c1 against m_c2 on k2."""
    duration_s: float = 3.0
    top_start: TopStart = "lifted_equilibrium"
    """``"lifted_equilibrium"``: the top assembly at rest on k1 with the slack dropper (the rig
    held after lifting); ``"taut_static"``: left where it was with the dropper taut."""

    def __post_init__(self) -> None:
        for name in ("k1_n_m", "k2_n_m", "ms1_kg", "ms2_kg", "mc1_kg", "mc2_kg", "lift_m", "length_m", "duration_s"):
            require_positive(getattr(self, name), name)
        require_non_negative(self.k1_damping_ratio, "k1_damping_ratio")
        require_non_negative(self.k2_damping_ratio, "k2_damping_ratio")
        require(
            self.lift_m < self.length_m,
            "lift_m",
            f"must be below the dropper length {self.length_m} m, got {self.lift_m}",
        )
        require(
            self.top_start in ("lifted_equilibrium", "taut_static"),
            "top_start",
            f"must be 'lifted_equilibrium' or 'taut_static', got {self.top_start!r}",
        )


RIG_SETTINGS = ChainSettings(output_step_s=1.0e-4, lateral_step_s=1.0e-3)
"""Output every 0.1 ms (extremes over every step kept) and the sideways shape every 1 ms."""


@dataclass(frozen=True)
class RigState:
    """Static states of the rig: taut reference and the lifted, slack start."""

    taut: np.ndarray
    lifted: np.ndarray
    top_static_m: float
    bottom_static_m: float
    top_start_m: float
    bottom_start_m: float
    sensor_static_n: float
    """(m_s2 + dropper + m_c1 + m_c2) g."""


def rig_states(rig: RigParameters, chain: Chain) -> RigState:
    """Taut static state (top at y = 0) and the lifted slack state released at t = 0."""
    g = GRAVITY_M_S2
    m_dropper = float(chain.node_mass.sum())
    taut = chain.equilibrium(0j, -1j * rig.length_m, bottom_load_n=(rig.mc1_kg + rig.mc2_kg) * g)
    y_bs = float(taut[0, -1].imag)
    top_mass = rig.ms1_kg + rig.ms2_kg + float(chain.node_mass[0, 0])
    s1_static = (rig.ms1_kg + rig.ms2_kg + m_dropper + rig.mc1_kg + rig.mc2_kg) * g / rig.k1_n_m
    bottom = y_bs + rig.lift_m
    rise = 0.0
    guess = None
    lifted = taut
    for _ in range(30 if rig.top_start == "lifted_equilibrium" else 1):
        top = rise
        if guess is None:
            guess = chain.bowed_shape(np.array([1j * top]), np.array([1j * bottom]))
        else:
            guess = guess + 1j * (np.linspace(1.0, 0.0, chain.n + 1) * (top - guess[0, 0].imag))[None, :]
        lifted = chain.equilibrium(1j * top, 1j * bottom, guess=guess)
        guess = lifted
        if rig.top_start == "taut_static":
            break
        pull_up = float(chain.internal_force(lifted)[0, 0].imag)  # chain force on the top node
        new_rise = s1_static - (top_mass * g - pull_up) / rig.k1_n_m
        if abs(new_rise - rise) < 1e-12:
            rise = new_rise
            break
        rise = new_rise
    else:
        raise RuntimeError("the lifted state of the rig did not converge")
    if rig.top_start == "lifted_equilibrium":
        lifted = chain.equilibrium(1j * rise, 1j * bottom, guess=lifted)
    return RigState(
        taut=taut,
        lifted=lifted,
        top_static_m=0.0,
        bottom_static_m=y_bs,
        top_start_m=float(lifted[0, 0].imag),
        bottom_start_m=bottom,
        sensor_static_n=(rig.ms2_kg + m_dropper + rig.mc1_kg + rig.mc2_kg) * g,
    )


def rig_stable_time_step(rig: RigParameters, k_seg_n_m: float, m_top: float, m_bot: float, m2: float) -> float:
    """Stability limit [s] of the central-difference step for the rig's own masses and springs:
    the top assembly m_top on k1 and the chain's first segment k_seg, m_c1 (with the bottom node)
    on the last segment and k2, m_c2 on k2. Gershgorin bounds omega^2 <= (k1 + 2 k_seg) / m_top,
    2 (k2 + k_seg) / m_bot and 2 k2 / m_c2, and 2 zeta omega <= c1 / m_top, 2 c2 / m_bot, 2 c2 / m_c2
    for the dashpots c1 = 2 zeta_1 sqrt(k1 m_top), c2 = 2 zeta_2 sqrt(k2 m_red) the kernel applies,
    in the lagged-velocity limit (2 / omega) (sqrt(1 + zeta^2) - zeta), as
    :func:`models.dropper_chain.stable_time_step`. Far above the chain's own limit for any rig
    built (6.2e-4 s against 24 us for the paper's); it matters for springs of 1e9 N/m and more
    (a top made 'rigid' by a huge k1) or damping ratios of hundreds."""
    c1 = 2.0 * rig.k1_damping_ratio * math.sqrt(rig.k1_n_m * m_top)
    c2 = 2.0 * rig.k2_damping_ratio * math.sqrt(rig.k2_n_m * m_bot * m2 / (m_bot + m2))

    def limit(omega2: float, damping_per_mass: float) -> float:
        if omega2 <= 0.0:
            return math.inf
        omega = math.sqrt(omega2)
        zeta = 0.5 * damping_per_mass / omega
        return 2.0 / omega * (math.sqrt(1.0 + zeta * zeta) - zeta)

    return min(
        limit((rig.k1_n_m + 2.0 * k_seg_n_m) / m_top, c1 / m_top),
        limit(2.0 * (rig.k2_n_m + k_seg_n_m) / m_bot, 2.0 * c2 / m_bot),
        limit(2.0 * rig.k2_n_m / m2, 2.0 * c2 / m2),
    )


def simulate_rig(
    rig: RigParameters | None = None,
    wire: DropperWire | None = None,
    settings: ChainSettings | None = None,
) -> tuple[DropperResult, RigState]:
    """Release the rig and integrate the dropper, the top assembly, m_c1 and m_c2 together."""
    rig = rig or RigParameters()
    wire = wire or DropperWire()
    settings = settings or RIG_SETTINGS
    t_wall = time.perf_counter()
    g = GRAVITY_M_S2
    chain = Chain([rig.length_m], wire, settings.n_segments)
    n = chain.n
    dt = chain.time_step(settings)
    state = rig_states(rig, chain)
    m_dropper = float(chain.node_mass.sum())
    m_top = rig.ms1_kg + rig.ms2_kg + float(chain.node_mass[0, 0])
    m_bot = rig.mc1_kg + float(chain.node_mass[0, n])
    m2 = rig.mc2_kg
    rig_limit = rig_stable_time_step(rig, float(np.max(chain.k_seg)), m_top, m_bot, m2)
    if settings.time_step_s is None:
        dt = min(dt, settings.safety_factor * rig_limit)
    else:
        require(
            dt <= rig_limit,
            "time_step_s",
            f"{dt:.3e} s exceeds the stability limit {rig_limit:.3e} s of the rig's masses on k1 and k2",
        )
    k1, k2 = rig.k1_n_m, rig.k2_n_m
    c1 = 2.0 * rig.k1_damping_ratio * math.sqrt(k1 * m_top) / dt  # per u = v dt
    c2 = 2.0 * rig.k2_damping_ratio * math.sqrt(k2 * m_bot * m2 / (m_bot + m2)) / dt
    s1_static = (rig.ms1_kg + rig.ms2_kg + m_dropper + rig.mc1_kg + rig.mc2_kg) * g / k1
    s2_static = rig.mc2_kg * g / k2
    y_ts, y_bs = state.top_static_m, state.bottom_static_m
    y2_s = y_bs - 0.3  # where m_c2 hangs (its offset below m_c1 does not matter)
    n_steps = max(1, round(rig.duration_s / dt))
    k_out, n_out, k_lat, n_lat = output_layout(dt, n_steps, settings)
    n_steps = (n_out - 1) * k_out
    z = state.lifted[0].astype(np.complex128)
    u = np.zeros_like(z)
    constants = np.array(
        [k1, k2, c1, c2, s1_static, s2_static, y_ts, y_bs, y2_s, m_top, m_bot, m2, rig.ms1_kg, g], dtype=float
    )
    values = np.empty((n_out, 5))
    extremes = np.empty((n_out, 2, 5))
    heights = np.empty((n_out, 2))
    mass2 = np.empty(n_out)
    lateral = np.empty((n_lat if settings.record_lateral else 0, n + 1))
    start = np.array([state.top_start_m, state.bottom_start_m, y2_s + rig.lift_m])
    run_rig(
        n_steps, dt, k_out, k_lat, *KernelParameters.of(chain, 0, dt).args(), z, u, constants, start,
        values, extremes, heights, mass2, lateral,
    )  # fmt: skip
    st = chain.segment_state(state.taut)["tension_n"]
    run = ChainHistory(values, extremes, heights, lateral, np.array([st[0, 0], st[0, -1]]), dt, n_steps, k_out, k_lat)
    result = assemble(
        chain.length_m,
        chain.node_arc_m,
        n,
        [run],
        np.zeros(1),
        np.zeros(1, dtype=np.int64),
        time.perf_counter() - t_wall,
        sensor_force_n=values[None, :, 4].copy(),
        sensor_force_extremes_n=extremes[None, :, :, 4].copy(),
        mass2_height_m=mass2[None, :].copy(),
        notes=(
            f"rig damping ratios k1 {rig.k1_damping_ratio:g}, k2 {rig.k2_damping_ratio:g}; top start: {rig.top_start}",
        ),
    )
    return result, state


# --------------------------------------------------------------------------------------------
# Summary and plots


def rig_summary(result: DropperResult, state: RigState, settle_window_s: float = 0.2) -> dict[str, float]:
    """The figures docs/dropper.md reports for a rig run."""
    assert result.sensor_force_n is not None and result.sensor_force_extremes_n is not None
    t = result.time_s[0]
    sensor = result.sensor_force_n[0]
    ex = result.sensor_force_extremes_n[0]
    chord = result.top_height_m[0] - result.bottom_height_m[0]
    straight = np.flatnonzero(chord >= result.length_m[0])
    first = float(t[straight[0]]) if straight.size else math.nan
    # first peak: the largest sensor force within 30 ms of the first tightening
    sel = (t >= first) & (t <= first + 0.03)
    first_peak = float(np.max(ex[sel])) if np.any(sel) else math.nan
    tail = t >= t[-1] - settle_window_s
    mid = result.lateral_m[0]
    lat_t = result.lateral_time_s[0]
    after = lat_t >= first
    mid_node = mid.shape[1] // 2
    x_mid = mid[after, mid_node]
    swings = large_swings(x_mid, 0.01)
    low = np.minimum(result.top_force_extremes_n[0].min(axis=1), result.bottom_force_extremes_n[0].min(axis=1))
    late = t > first + 0.02
    slack_after = int(np.count_nonzero(np.diff((low[late] <= 0.0).astype(np.int8)) == 1))
    return {
        "first_tightening_s": first,
        "first_sensor_peak_n": first_peak,
        "peak_top_force_n": float(np.max(result.top_force_extremes_n)),
        "final_sensor_mean_n": float(np.mean(sensor[tail])),
        "final_sensor_range_n": float(np.ptp(sensor[tail])),
        "static_sensor_n": state.sensor_static_n,
        "max_lateral_m": float(np.max(np.abs(result.lateral_m[0]))),
        "max_lateral_after_tightening_m": float(np.max(np.abs(mid[after]))) if np.any(after) else math.nan,
        "mid_swings_over_10mm_after_tightening": float(swings),
        "slack_events_after_tightening": float(slack_after),
        "min_end_force_after_tightening_n": float(np.min(low[late])) if np.any(late) else math.nan,
        "time_step_s": float(result.time_step_s[0]),
        "n_steps": float(result.n_steps[0]),
        "wall_s": result.wall_s,
    }


def large_swings(x: FloatArray, amplitude_m: float) -> int:
    """Half swings of a sideways history (between sign changes) whose peak exceeds amplitude_m."""
    sign = np.signbit(x)
    cuts = np.flatnonzero(sign[1:] != sign[:-1]) + 1
    parts = np.split(np.abs(x), cuts)
    return sum(1 for p in parts if p.size and float(p.max()) > amplitude_m)


def free_fall_estimate(rig: RigParameters, slack_m: float) -> float:
    """1-D time for m_c1 (pulled by the static k2 stretch) to fall ``slack_m``: the rigid top."""
    g = GRAVITY_M_S2
    m1, m2, k2 = rig.mc1_kg, rig.mc2_kg, rig.k2_n_m
    omega = math.sqrt(k2 * (1 / m1 + 1 / m2))
    s0 = m2 * g / k2 * m2 / (m1 + m2)

    def drop(t: float) -> float:
        return 0.5 * g * t * t + s0 * (1 - math.cos(omega * t))

    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if drop(mid) < slack_m else (lo, mid)
    return 0.5 * (lo + hi)


def plot_rig(result: DropperResult, state: RigState, out_dir: Path) -> list[Path]:
    """PNGs of the end displacements, the sensor force and the sideways surface."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert result.sensor_force_n is not None and result.mass2_height_m is not None
    out_dir.mkdir(parents=True, exist_ok=True)
    t = result.time_s[0]
    paths = []
    fig, ax = plt.subplots(figsize=(8, 4.2))
    top = 1000 * (result.top_height_m[0] - state.top_static_m)
    bot = 1000 * (result.bottom_height_m[0] - state.bottom_static_m)
    ax.plot(t, top, label="top end (m_s1 + m_s2 on k1)")
    ax.plot(t, bot, label="bottom end (m_c1)")
    m2 = 1000 * (result.mass2_height_m[0] - result.mass2_height_m[0, 0]) + bot[0]
    ax.plot(t, m2, lw=0.8, label="m_c2", alpha=0.7)
    ax.plot(t, bot - top, "k--", lw=0.8, label="dropper compression (bottom - top)")
    paths.append(
        _finish(
            fig,
            ax,
            "displacement from the taut static state [mm]",
            "end displacements",
            out_dir / "rig_displacements.png",
        )
    )

    fig, ax = plt.subplots(figsize=(8, 4.2))
    assert result.sensor_force_extremes_n is not None
    ex = result.sensor_force_extremes_n[0]
    ax.fill_between(t, ex.min(axis=1), ex.max(axis=1), color="C0", alpha=0.35, lw=0, label="range within 0.1 ms")
    ax.plot(t, result.sensor_force_n[0], lw=0.8, label="sensor force (m_s1 | m_s2)")
    ax.axhline(state.sensor_static_n, color="k", ls="--", lw=0.8, label=f"static {state.sensor_static_n:.2f} N")
    paths.append(_finish(fig, ax, "force [N]", "virtual sensor force", out_dir / "rig_sensor_force.png"))

    paths.append(out_dir / "rig_lateral_surface.png")
    t_end = min(float(t[-1]), 0.8)
    plot_surface(result, 0, paths[-1], f"Drop rig: sideways displacement of the dropper, 0-{t_end:.1f} s", (0.0, t_end))
    return paths


def _finish(fig: Any, ax: Any, ylabel: str, title: str, path: Path) -> Path:
    """Label, save and close one of the rig's time-series figures."""
    import matplotlib.pyplot as plt

    ax.set_xlabel("time after release [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Drop rig: {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_surface(
    result: DropperResult, k: int, path: Path, title: str, t_range: tuple[float, float] | None = None
) -> None:
    """The sideways displacement over position along the dropper and time (Figs. 6b-8b).

    Left the surface, right the same as a map whose colour scale is clipped at the largest
    swing after the first 20 % of the time range, so that the swings show next to the bow.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lat_t = result.lateral_time_s[k]
    lat = 1000 * result.lateral_m[k]
    keep = np.all(np.isfinite(lat), axis=1)
    if t_range is not None:
        keep &= (lat_t >= t_range[0]) & (lat_t <= t_range[1])
    lat_t, lat = lat_t[keep], lat[keep]
    s = result.node_arc_m[k]
    fig = plt.figure(figsize=(11, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    step = max(1, lat_t.size // 300)
    tt, ss = np.meshgrid(lat_t[::step], s, indexing="ij")
    ax.plot_surface(tt, ss, lat[::step], cmap="coolwarm", linewidth=0, antialiased=False, rstride=1, cstride=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("along the dropper [m]")
    ax.set_zlabel("sideways [mm]")
    ax2 = fig.add_subplot(1, 2, 2)
    late = lat[int(0.2 * lat.shape[0]) :]
    clip = float(np.max(np.abs(late))) if late.size else float(np.max(np.abs(lat)))
    mesh = ax2.pcolormesh(lat_t, s, lat.T, cmap="coolwarm", vmin=-clip, vmax=clip, shading="auto", rasterized=True)
    ax2.invert_yaxis()
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("position along the dropper from the top [m]")
    fig.colorbar(mesh, ax=ax2, label=f"sideways [mm] (clipped at +-{clip:.0f})")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=85)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m models.dropper_rig", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="directory for the PNGs")
    parser.add_argument("--duration", type=float, default=RigParameters.duration_s, help="s")
    parser.add_argument("--k1-damping", type=float, default=RigParameters.k1_damping_ratio)
    parser.add_argument("--k2-damping", type=float, default=RigParameters.k2_damping_ratio)
    parser.add_argument("--segments", type=int, default=ChainSettings.n_segments)
    parser.add_argument("--top-start", choices=["lifted_equilibrium", "taut_static"], default="lifted_equilibrium")
    args = parser.parse_args(argv)
    try:
        rig = RigParameters(
            duration_s=args.duration,
            k1_damping_ratio=args.k1_damping,
            k2_damping_ratio=args.k2_damping,
            top_start=args.top_start,
        )
        settings = dataclasses.replace(RIG_SETTINGS, n_segments=args.segments)
    except ValueError as exc:
        parser.error(str(exc))
    result, state = simulate_rig(rig, settings=settings)
    summary = rig_summary(result, state)
    for key, value in summary.items():
        print(f"{key:36s} {value:.6g}")
    for path in plot_rig(result, state, args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
