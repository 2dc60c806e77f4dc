"""PNG plots of a stored assessment (matplotlib's Agg canvas, no display needed).

Each plot is its own :class:`matplotlib.figure.Figure`, not a pyplot figure: pyplot keeps global
state (its list of open figures), which concurrent requests in the server's thread pool would
share, and matplotlib's guide for web servers advises against it
(https://matplotlib.org/stable/gallery/user_interfaces/web_application_server_sgskip.html).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import matplotlib
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from models.assessment import passage_row


def _figure(height_in: float) -> tuple[Figure, Axes]:
    """A 10-inch-wide figure of its own (no pyplot state) and its one axes."""
    fig = Figure(figsize=(10, height_in))
    return fig, fig.subplots()


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def contact_force(
    arr: dict[str, npt.NDArray[Any]], sections_m: Sequence[Sequence[float]] = (), passage: str = ""
) -> bytes:
    """Every pantograph's contact force along the line; ``sections_m`` (analysis sections) shaded;
    ``passage`` says which passage it is (an assessment's member), in the title."""
    fig, ax = _figure(3.6)
    for i, (start, end) in enumerate(sections_m):
        ax.axvspan(start, end, color="C1", alpha=0.08, lw=0, zorder=0, label="analysis section" if i == 0 else None)
    for p in range(arr["contact_force_n"].shape[0]):
        f = arr["contact_force_n"][p]
        x = arr["pantograph_position_m"][p]
        ok = ~np.isnan(f)
        # numbered as the JSON numbers them (0 = the leading one)
        ax.plot(x[ok], f[ok], lw=0.7, label=f"pantograph {p}" + (" (leading)" if p == 0 else ""))
    for xs in arr["support_x_m"]:
        ax.axvline(xs, color="0.85", lw=0.6, zorder=0)
    ax.set_xlabel("position along the line [m]")
    ax.set_ylabel("contact force [N]")
    ax.set_title(f"Contact force (unfiltered){'; ' + passage if passage else ''}; grey lines: supports")
    ax.legend(loc="upper right", fontsize=8)
    return _png(fig)


def support_uplift(arr: dict[str, npt.NDArray[Any]]) -> bytes:
    """The contact wire's uplift at every support against time, the pantographs' passages marked."""
    fig, ax = _figure(3.6)
    t = arr["time_s"]
    uplift_mm = 1e3 * np.asarray(arr["support_uplift_m"], dtype=float)
    for k, x in enumerate(arr["support_x_m"]):
        ax.plot(t, uplift_mm[k], lw=0.6, color=matplotlib.colormaps["viridis"](k / max(1, uplift_mm.shape[0] - 1)))
        lead = arr["pantograph_position_m"][0]
        i = int(np.searchsorted(lead, x)) if lead[-1] >= x else None
        if i is not None and i < t.size:
            ax.plot(t[i], uplift_mm[k, i], "k.", ms=3)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("uplift at the support [mm]")
    ax.set_title("Contact-wire uplift at every support (colour: first to last); dots: the leading pantograph passes")
    return _png(fig)


def dropper_force_envelope(arr: dict[str, npt.NDArray[Any]]) -> bytes:
    """Every dropper's least, static and greatest force over the run, along the line (0: slack)."""
    fig, ax = _figure(3.6)
    force = np.asarray(arr["dropper_force_n"], dtype=float)
    x = np.asarray(arr["dropper_x_m"], dtype=float)
    ax.vlines(x, force.min(axis=1), force.max(axis=1), color="C0", lw=1.2, label="least to greatest")
    ax.plot(x, arr["dropper_static_force_n"], "k_", ms=6, label="static (no pantograph)")
    slack = force.min(axis=1) <= 0.0
    ax.plot(x[slack], np.zeros(slack.sum()), "rv", ms=4, label="went slack")
    for xs in arr["support_x_m"]:
        ax.axvline(xs, color="0.85", lw=0.6, zorder=0)
    ax.set_xlabel("position along the line [m]")
    ax.set_ylabel("dropper force [N]")
    ax.set_title("Force range of every dropper over the run (FE spring force); grey lines: supports")
    ax.legend(loc="upper right", fontsize=8)
    return _png(fig)


def dropper_force(arr: dict[str, npt.NDArray[Any]], table: list[dict[str, Any]], j: int) -> bytes:
    fig, ax = _figure(3.6)
    n_valid = int(arr["mb_samples"][j])
    t = arr["mb_time_s"][j][:n_valid]
    ax.plot(arr["time_s"], passage_row(arr, "fem_force_n", j), color="0.4", lw=1.2, label="FEM tension-only spring")
    ax.plot(t, arr["mb_bottom_force_n"][j][:n_valid], lw=0.8, label="multibody, bottom (CW clamp)")
    ax.plot(t, arr["mb_top_force_n"][j][:n_valid], lw=0.6, alpha=0.8, label="multibody, top (MW clamp)")
    pad = 0.25 * (t[-1] - t[0])
    ax.set_xlim(t[0] - pad, t[-1] + pad)
    ax.axvspan(t[0], t[-1], color="0.93", zorder=0, label="multibody window (FEM outside)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("dropper force [N]")
    ax.set_title(f"Dropper {table[j]['id']} at x = {table[j]['position_m']:.2f} m: one simulated passage (member 0)")
    ax.legend(loc="upper right", fontsize=8)
    return _png(fig)


def dropper_sideways(arr: dict[str, npt.NDArray[Any]], table: list[dict[str, Any]], j: int) -> bytes:
    fig, ax = _figure(3.6)
    valid = ~np.isnan(arr["lateral_time_s"][j])
    lat = 1000.0 * arr["lateral_m"][j][valid]
    t = arr["lateral_time_s"][j][valid]
    s = arr["node_arc_m"][j]
    lim = max(float(np.nanmax(np.abs(lat))), 1e-3)
    mesh = ax.pcolormesh(t, s, lat.T, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto")
    ax.invert_yaxis()
    fig.colorbar(mesh, ax=ax, label="sideways displacement [mm]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position along the dropper from the top [m]")
    ax.set_title(f"Sideways vibration of dropper {table[j]['id']}: one simulated passage (member 0)")
    return _png(fig)


def _years(values: list[float | None]) -> npt.NDArray[np.float64]:
    return np.array([np.inf if v is None else v for v in values], dtype=float)


def life(table: list[dict[str, Any]]) -> bytes:
    """Expected life along the line, with the members' P10-P90 band and the 95 % interval of the
    expected life; run-in and run-out droppers shaded."""
    fig, ax = _figure(4.0)
    x = np.array([r["position_m"] for r in table])
    years = _years([r["life_years"] for r in table])
    p10 = _years([r["life_years_p10"] for r in table])
    p90 = _years([r["life_years_p90"] for r in table])
    lo = _years([r["life_years_ci95"][0] for r in table])
    hi = _years([r["life_years_ci95"][1] for r in table])
    finite = np.isfinite(years)
    cap = float(np.nanmax(np.where(np.isfinite(p90), p90, np.nan))) * 2 if np.isfinite(p90).any() else 1.0
    order = np.argsort(x)
    xs = x[order]
    band_lo, band_hi = np.minimum(p10[order], cap), np.minimum(p90[order], cap)
    ax.fill_between(xs, band_lo, band_hi, color="C0", alpha=0.18, lw=0, step="mid", label="P10-P90 of single passages")
    err_lo = years[finite] - lo[finite]
    err_hi = np.minimum(hi[finite], cap) - years[finite]
    ax.errorbar(x[finite], years[finite], yerr=[err_lo, err_hi], fmt="o", ms=3.5, lw=0.8, capsize=1.5,
                color="C0", label="expected life, 95 % interval of the mean")  # fmt: skip
    open_above = finite & ~np.isfinite(hi)  # null upper end: the members cannot bound the life
    if open_above.any():
        ax.plot(x[open_above], np.full(open_above.sum(), cap), "^", ms=4, color="C0", mfc="none",
                label="95 % interval open above (its upper end is null)")  # fmt: skip
    if (~finite).any():
        ax.plot(x[~finite], np.full((~finite).sum(), cap), "^", ms=5, color="0.5", label="no damage")
    edges = [r for r in table if r.get("edge")]
    for r in edges:
        ax.axvspan(r["position_m"] - 1.0, r["position_m"] + 1.0, color="0.88", zorder=0, lw=0)
    if edges:
        ax.plot([], [], "s", color="0.88", ms=8, label="dropper in a run-in / run-out span (not ranked)")
    ax.set_yscale("log")
    ax.set_xlabel("position along the line [m]")
    ax.set_ylabel("fatigue life [years]")
    ax.set_title("Dropper fatigue life along the line (ensemble of passages)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower right")
    return _png(fig)


def render(
    name: str, arr: dict[str, npt.NDArray[Any]], table: list[dict[str, Any]], j: int, summary: dict[str, Any] | None
) -> bytes:
    """An assessment's plot ``name`` (dropper plots: row j of ``table``); ``summary`` the job's."""
    if name == "contact-force":
        summary = summary or {}
        section = summary.get("analysis_section_m")
        source = summary.get("histories_from")
        passage = (
            f"one passage: {source['train_type']!r}, member {source['member']}, {source['speed_kmh']:.1f} km/h"
            if source
            else ""
        )
        return contact_force(arr, [section] if section else (), passage)
    if name == "dropper-force":
        return dropper_force(arr, table, j)
    if name == "dropper-sideways":
        return dropper_sideways(arr, table, j)
    if name == "life":
        return life(table)
    raise KeyError(name)
