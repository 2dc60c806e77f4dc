"""Data exports of a finished assessment or simulation: CSV (units in every column name), JSON columns.

Pure functions from the stored table and arrays to text; the CSV columns are the JSON's field
names (which carry their units), nested fields flattened with ``.`` (``life_years_ci95.low``,
``damage_per_passage_by_type.<train type>``, ``remaining.due_year``).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt


def flatten(row: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """One level of columns: nested objects joined with ``.``; pairs as ``.low``/``.high``."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        elif isinstance(value, list | tuple) and len(value) == 2 and key.endswith("ci95"):
            out[f"{name}.low"], out[f"{name}.high"] = value
        else:
            out[name] = value
    return out


def to_csv(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """RFC 4180 text; None is an empty field, floats at full precision (``repr``)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\r\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v for v in row])
    return buf.getvalue()


def table_csv(table: Sequence[Mapping[str, Any]]) -> str:
    """The dropper table, one row per dropper (columns in the order of the first row; a column
    a row lacks, such as ``remaining.*`` when null, is empty)."""
    flat = [flatten(row) for row in table]
    header: list[str] = []
    for row in flat:
        header += [k for k in row if k not in header]
    return to_csv(header, ([row.get(k) for k in header] for row in flat))


def histories_csv(arrays: Mapping[str, npt.NDArray[Any]], j: int) -> str:
    """Dropper ``j``'s multibody histories of the stored passage: the output samples of its window
    (the count also uses each interval's extremes and the FEM force outside it: see cycles_csv)."""
    n = int(arrays["mb_samples"][j])
    columns = {
        "time_s": arrays["mb_time_s"][j][:n],
        "top_force_n": arrays["mb_top_force_n"][j, :n],
        "bottom_force_n": arrays["mb_bottom_force_n"][j, :n],
        "top_moment_nm": arrays["mb_top_moment_nm"][j, :n],
        "bottom_moment_nm": arrays["mb_bottom_moment_nm"][j, :n],
    }
    return to_csv(list(columns), zip(*(np.asarray(c, dtype=float).tolist() for c in columns.values()), strict=True))


def cycles_csv(arrays: Mapping[str, npt.NDArray[Any]], j: int, unit: str) -> str:
    """Dropper ``j``'s rainflow cycles in the representative passage, at that passage's more
    damaged end (the ``end`` column: it may differ from the ensemble's critical end, the table's),
    in the curve's amplitude ``unit``."""
    lo, hi = int(arrays["cycle_offsets"][j]), int(arrays["cycle_offsets"][j + 1])
    suffix = {"N": "n", "MPa": "mpa"}.get(unit, unit.lower())
    names = ("cycle_ranges", "cycle_means", "cycle_counts")
    numbers = [np.asarray(arrays[name][lo:hi], dtype=float).tolist() for name in names]
    end = str(arrays["critical_end"][j])
    return to_csv(["end", f"range_{suffix}", f"mean_{suffix}", "count"], zip([end] * (hi - lo), *numbers, strict=True))


def _values(column: npt.NDArray[Any]) -> list[float | None]:
    """A column as JSON/CSV numbers: NaN (a pantograph off the wire) is None."""
    return [None if v != v else v for v in np.asarray(column, dtype=float).tolist()]


def history_columns(arrays: Mapping[str, npt.NDArray[Any]], name: str) -> dict[str, npt.NDArray[Any]]:
    """A simulation's history ``name`` as columns named with their unit and what they are of:
    ``contact_force_n.pantograph_0``, ``uplift_m.support_3``, ``force_n.5-3``,
    ``mw_height_m.5-3`` / ``cw_height_m.5-3`` (the clamps on the messenger and contact wire)."""
    if name == "contact-force":
        cols: dict[str, npt.NDArray[Any]] = {}
        for p in range(arrays["contact_force_n"].shape[0]):
            cols[f"position_m.pantograph_{p}"] = arrays["pantograph_position_m"][p]
            cols[f"contact_force_n.pantograph_{p}"] = arrays["contact_force_n"][p]
        return cols
    if name == "support-uplift":
        return {f"uplift_m.support_{k}": row for k, row in enumerate(arrays["support_uplift_m"])}
    ids = [str(i) for i in arrays["dropper_id"]]
    if name == "dropper-force":
        return {f"force_n.{d}": row for d, row in zip(ids, arrays["dropper_force_n"], strict=True)}
    if name == "clamp-motion":
        cols = {}
        for j, d in enumerate(ids):
            cols[f"mw_height_m.{d}"] = arrays["mw_height_m"][j]
            cols[f"cw_height_m.{d}"] = arrays["cw_height_m"][j]
        return cols
    raise KeyError(name)


def history_json(arrays: Mapping[str, npt.NDArray[Any]], name: str, step: int = 1) -> dict[str, list[float | None]]:
    """History ``name``'s columns as JSON arrays, every ``step``-th sample."""
    return {k: _values(v[::step]) for k, v in history_columns(arrays, name).items()}


def history_envelope_json(
    arrays: Mapping[str, npt.NDArray[Any]], name: str, step: int
) -> dict[str, dict[str, list[float | None]]]:
    """History ``name``'s columns as the least and greatest value of each bucket of ``step``
    samples (bucket i from sample i step, the time of :func:`history_json`'s i-th point), so that
    no peak is lost to the decimation; NaN (off the wire) only where the whole bucket is."""
    out = {}
    for k, v in history_columns(arrays, name).items():
        starts = np.arange(0, v.size, step)
        out[k] = {"min": _values(np.fmin.reduceat(v, starts)), "max": _values(np.fmax.reduceat(v, starts))}
    return out


def history_csv(arrays: Mapping[str, npt.NDArray[Any]], name: str) -> str:
    """History ``name`` at full resolution: ``time_s`` and its columns (an empty field while a
    pantograph is off the wire)."""
    columns = {"time_s": arrays["time_s"], **history_columns(arrays, name)}
    return to_csv(list(columns), zip(*(_values(c) for c in columns.values()), strict=True))
