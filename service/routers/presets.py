"""GET /v1/presets: the lines, pantographs and S-N curves the service knows, with provenance."""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

from fastapi import APIRouter

from fatigue import PRESET_CURVES
from models.presets import (
    EN50318_LINE_PROVENANCE,
    EN50318_PANTOGRAPH_PROVENANCE,
    ILLUSTRATIVE_3MASS_PANTOGRAPH_PROVENANCE,
)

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
            "provenance": c.provenance,
        }
        for name, c in PRESET_CURVES.items()
    ]
    return {"lines": lines, "pantographs": pantographs, "sn_curves": curves}


@router.get("/presets", operation_id="listPresets", summary="Known lines, pantographs and S-N curves")
def list_presets() -> dict[str, list[dict[str, Any]]]:
    return all_presets()


PresetKind = Literal["lines", "pantographs", "sn_curves"]


@router.get("/presets/{kind}", operation_id="listPresetsOfKind", summary="Presets of one kind")
def list_presets_of_kind(kind: PresetKind) -> list[dict[str, Any]]:
    return all_presets()[kind]
