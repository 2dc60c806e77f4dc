"""POST /v1/fatigue: damage and life from a measured load history or counted cycles."""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Body

from fatigue import FatigueAssessment, Traffic, assess_cycles, assess_history

from ..convert import LimitError, SpecError, at, fatigue_from_spec, traffic_from_spec
from ..deps import SettingsDep
from ..middleware import JsonRoute
from ..pipeline import finite_or_none
from ..schemas import FatigueRequest, FatigueResponse
from ..security import MutatingGuard

router = APIRouter(prefix="/v1", tags=["fatigue"], route_class=JsonRoute)

Loc = tuple[str | int, ...]

#: Arguments of ``assess_history``/``assess_cycles`` (and of the objects they check) -> the request
#: field the user sent.
_ARGUMENT_LOC: dict[str, Loc] = {
    "force_n": ("force_n",),
    "history": ("force_n",),
    "moment_nm": ("moment_nm",),
    "ranges": ("cycles", "ranges"),
    "means": ("cycles", "means"),
    "counts": ("cycles", "counts"),
    "residue": ("residue",),
    "curve": ("fatigue", "curve"),
    "mean_stress": ("fatigue", "mean_stress"),
    "method": ("fatigue", "mean_stress", "method"),
    "ultimate": ("fatigue", "mean_stress", "ultimate"),
    "walker_gamma": ("fatigue", "mean_stress", "walker_gamma"),
    "safety_factor_load": ("fatigue", "safety_factor_load"),
    "safety_factor_life": ("fatigue", "safety_factor_life"),
    "section": ("fatigue", "section"),
    "traffic": ("traffic",),
    "trains_per_day": ("traffic", "trains_per_day"),
    "days_per_year": ("traffic", "days_per_year"),
    "pantographs_per_train": ("passages_per_train",),
}


def request_loc(loc: Loc) -> Loc:
    """A library argument's path (``ultimate``, ``force_n[3]``) -> the request field's path; an
    argument with no request field of its own is reported at the body."""
    if not loc or not isinstance(loc[0], str) or loc[0] not in _ARGUMENT_LOC:
        return ()
    return (*_ARGUMENT_LOC[loc[0]], *loc[1:])


def fatigue_response(result: FatigueAssessment) -> FatigueResponse:
    c = result.curve
    return FatigueResponse(
        curve={
            "name": c.name,
            "amplitude_unit": c.amplitude_unit,
            "knee_amplitude": c.knee_amplitude,
            "knee_cycles": c.knee_cycles,
            "k1": c.k1,
            "k2": c.slope_below_knee if math.isfinite(c.slope_below_knee) else None,
            "cutoff_cycles": c.cutoff_cycles,
            "cutoff_amplitude": c.cutoff_amplitude if c.cutoff_cycles is not None else None,
            "scatter_tn": c.scatter_tn,
            "failure_probability": c.failure_probability,
            "knee_cycles_at_probability": c.knee_cycles_at_probability,
            "illustrative": c.illustrative,
            "provenance": c.provenance,
        },
        illustrative=result.illustrative,
        miner=result.miner,
        mean_stress=result.mean_stress.method,
        residue=result.residue,
        critical_fibre=result.critical_fibre,
        damage_per_passage=result.damage_per_passage,
        passages_to_failure=finite_or_none(result.passages_to_failure),
        years_to_failure=None if result.years_to_failure is None else finite_or_none(result.years_to_failure),
        infinite_life=result.infinite_life,
        cycles={
            "ranges": result.cycles.ranges.tolist(),
            "means": result.cycles.means.tolist(),
            "counts": result.cycles.counts.tolist(),
        },
        notes=list(result.notes),
    )


EXAMPLES = {
    "history": {
        "summary": "A measured force history, 80 trains a day",
        "description": "A dropper's axial force over one passage (here a few samples of a snap), the "
        "illustrative load curve, the rainflow residue repeated.",
        "value": {
            "force_n": [182.0, 190.0, 120.0, 0.0, 0.0, 260.0, 95.0, 210.0, 170.0, 185.0, 180.0],
            "residue": "repeat",
            "fatigue": {"curve": "illustrative-dropper-load-k5"},
            "traffic": {"trains_per_day": 80, "days_per_year": 365},
        },
    },
    "cycles": {
        "summary": "Counted cycles and a custom stress curve with Goodman",
        "value": {
            "cycles": {"ranges": [40.0, 25.0, 10.0], "means": [60.0, 55.0, 50.0], "counts": [3.0, 20.0, 400.0]},
            "fatigue": {
                "curve": {
                    "name": "my wire",
                    "amplitude_unit": "MPa",
                    "knee_amplitude": 30.0,
                    "knee_cycles": 2e6,
                    "k1": 5.0,
                },
                "mean_stress": {"method": "goodman", "ultimate": 450.0},
            },
        },
    },
}


@router.post(
    "/fatigue",
    dependencies=[MutatingGuard],
    operation_id="assessFatigue",
    summary="Damage and life of measured dropper loads (synchronous)",
    response_model=FatigueResponse,
)
def assess_fatigue(
    req: Annotated[FatigueRequest, Body(openapi_examples=EXAMPLES)], settings: SettingsDep
) -> FatigueResponse:
    setup = fatigue_from_spec(req.fatigue)
    traffic: Traffic | None = None
    if req.traffic is not None:
        traffic = traffic_from_spec(
            req.traffic.trains_per_day, req.traffic.days_per_year, passages_per_train=req.passages_per_train
        )
    common = {
        "curve": setup.curve,
        "mean_stress": setup.mean_stress,
        "safety_factor_load": setup.safety_factor_load,
        "safety_factor_life": setup.safety_factor_life,
        "traffic": traffic,
    }
    if (req.force_n is None) == (req.cycles is None):
        raise SpecError(("force_n",), "give either a load history (force_n) or cycles, not both or neither")
    if req.traffic is None and "passages_per_train" in req.model_fields_set:
        raise SpecError(("passages_per_train",), "only used with traffic (to count passages a year); give traffic")
    if req.force_n is not None:
        limit = settings.max_history_samples
        if len(req.force_n) > limit:
            raise LimitError(
                ("force_n",),
                f"{len(req.force_n)} samples exceed the limit of {limit} (setting DROPPERLIFE_MAX_HISTORY_SAMPLES)",
            )
        if req.moment_nm is not None and len(req.moment_nm) != len(req.force_n):
            raise SpecError(("moment_nm",), "must have as many samples as force_n")
        if req.moment_nm is not None and setup.section is not None and not setup.use_moments:
            raise SpecError(
                ("moment_nm",),
                "fatigue.section.bending is 'none', so the moment would be ignored; "
                "use bending 'stranded-wire' or leave moment_nm out",
            )
        # with a load-based curve the library refuses the moment (it would be ignored)
        moment = np.asarray(req.moment_nm) if req.moment_nm is not None else None
        with at((), request_loc):
            result = assess_history(
                np.asarray(req.force_n),
                moment,
                section=setup.section,
                residue=req.residue,
                **common,  # type: ignore[arg-type]
            )
        return fatigue_response(result)
    assert req.cycles is not None
    cyc = req.cycles
    if req.moment_nm is not None:
        raise SpecError(("moment_nm",), "only used with a force history (force_n); counted cycles carry no moment")
    if "residue" in req.model_fields_set:
        raise SpecError(("residue",), "only used to count a force history (force_n); cycles are already counted")
    if req.fatigue.section is not None:
        raise SpecError(
            ("fatigue", "section"),
            "only used to turn a force history into stress; cycles are given in the curve's unit",
        )
    if cyc.means is not None and len(cyc.means) != len(cyc.ranges):
        raise SpecError(("cycles", "means"), "must have as many values as ranges")
    if len(cyc.counts) != len(cyc.ranges):
        raise SpecError(("cycles", "counts"), "must have as many values as ranges")
    with at((), request_loc):
        result = assess_cycles(cyc.ranges, cyc.means, cyc.counts, **common)  # type: ignore[arg-type]
    return fatigue_response(result)
