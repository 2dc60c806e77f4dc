"""GET /v1/presets: the lines, pantographs, wire types and S-N curves the service knows, with provenance."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

from fastapi import APIRouter

from fatigue import PRESET_CURVES
from models.presets import (
    EN50318_LINE_PROVENANCE,
    EN50318_PANTOGRAPH_PROVENANCE,
    ILLUSTRATIVE_3MASS_PANTOGRAPH_PROVENANCE,
)
from models.wires import RHO_CU_KG_M3, WIRE_TYPES

from ..convert import LINE_PRESETS, PANTOGRAPH_PRESETS
from ..security import ReadGuard

router = APIRouter(prefix="/v1", tags=["presets"], dependencies=[ReadGuard])

_LINE_PROVENANCE = {"en50318-2002": EN50318_LINE_PROVENANCE}
_PANTOGRAPH_PROVENANCE = {
    "en50318-2002": EN50318_PANTOGRAPH_PROVENANCE,
    "illustrative-3-mass": ILLUSTRATIVE_3MASS_PANTOGRAPH_PROVENANCE,
}


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [_plain(v) for v in obj]
    return obj


def all_presets() -> dict[str, list[dict[str, Any]]]:
    lines = [
        {"name": name, "values": _plain(line), "provenance": _plain(_LINE_PROVENANCE[name])}
        for name, line in LINE_PRESETS.items()
    ]
    pantographs = [
        {"name": name, "values": _plain(p), "provenance": _plain(_PANTOGRAPH_PROVENANCE[name])}
        for name, p in PANTOGRAPH_PRESETS.items()
    ]
    curves = [
        {
            "name": name,
            "illustrative": c.illustrative,
            "values": {k: v for k, v in _plain(c).items() if k != "provenance"},
            # values.k2 is the curve's own (null: fixed by its miner); this is the slope in use (null: none)
            "slope_below_knee": c.slope_below_knee if math.isfinite(c.slope_below_knee) else None,
            "provenance": c.provenance,
        }
        for name, c in PRESET_CURVES.items()
    ]
    wires = [
        {
            "name": name,
            "kind": w.kind,
            "designation": w.designation,
            "standard": w.standard,
            "materials": list(w.materials),
            "construction": w.construction,
            "values": {
                "area_mm2": w.area_m2 * 1e6,
                "density_kg_m3": w.density_kg_m3,
                "stranding_factor": w.stranding_factor,
                "mass_per_length_kg_m": w.mass_per_length_kg_m,
                "youngs_modulus_pa": w.youngs_modulus_pa,
                "bending_stiffness_nm2": w.bending_stiffness_nm2,
                "mass_band_kg_m": None if w.mass_band_kg_m is None else list(w.mass_band_kg_m),
                "min_breaking_load_n": [{"what": what, "value": v} for what, v in w.min_breaking_load_n],
                "working_tensions_n": [{"what": what, "value": v} for what, v in w.working_tensions_n],
            },
            "provenance": _plain(w.provenance_of),
            "note": f"m' = A rho (x the stranding factor), rho = {RHO_CU_KG_M3:g} kg/m^3; the tension is the "
            "request's (line.contact / line.messenger: {'type': name, 'tension_n': ...})",
        }
        for name, w in WIRE_TYPES.items()
    ]
    return {"lines": lines, "pantographs": pantographs, "wires": wires, "sn_curves": curves}


@router.get("/presets", operation_id="listPresets", summary="Known lines, pantographs, wire types and S-N curves")
def list_presets() -> dict[str, list[dict[str, Any]]]:
    return all_presets()


PresetKind = Literal["lines", "pantographs", "wires", "sn_curves"]


@router.get("/presets/{kind}", operation_id="listPresetsOfKind", summary="Presets of one kind")
def list_presets_of_kind(kind: PresetKind) -> list[dict[str, Any]]:
    return all_presets()[kind]
