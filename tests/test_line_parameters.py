"""Every physically impossible line, wire, pantograph or train parameter is refused by name."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from models.line import SteadyArm, Wire
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"tension_n": 0.0}, "tension_n"),
        ({"tension_n": -5.0}, "tension_n"),
        ({"tension_n": float("nan")}, "tension_n"),
        ({"mass_per_length_kg_m": 0.0}, "mass_per_length_kg_m"),
        ({"bending_stiffness_nm2": -1.0}, "bending_stiffness_nm2"),
    ],
)
def test_wire(kwargs: dict[str, float], field: str) -> None:
    base = {"tension_n": 20_000.0, "mass_per_length_kg_m": 1.35, "bending_stiffness_nm2": 195.0}
    with pytest.raises(ValueError, match=field):
        Wire(**{**base, **kwargs})


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"n_spans": 0}, "n_spans"),
        ({"n_spans": 2.5}, "n_spans"),
        ({"span_length_m": 0.0}, "span_length_m"),
        ({"dropper_positions_m": (4.5, 61.0)}, r"dropper_positions_m\[1\]"),
        ({"dropper_positions_m": (0.0, 10.0)}, r"dropper_positions_m\[0\]"),
        ({"dropper_positions_m": (10.0, 5.0)}, r"dropper_positions_m\[1\]"),
        ({"system_height_m": 0.0}, "system_height_m"),
        ({"contact_wire_presag_m": -0.01}, "contact_wire_presag_m"),
        ({"contact_wire_presag_m": 1.5}, "contact_wire_presag_m"),
        ({"dropper_stiffness_n_m": 0.0}, "dropper_stiffness_n_m"),
        ({"dropper_clamp_mass_mw_kg": -0.1}, "dropper_clamp_mass_mw_kg"),
        ({"dropper_clamp_mass_cw_kg": -0.1}, "dropper_clamp_mass_cw_kg"),
        ({"steady_arm": SteadyArm(mass_kg=1.0, vertical_stiffness_n_m=0.0)}, None),
        ({"mw_support_stiffness_n_m": 0.0}, "mw_support_stiffness_n_m"),
        ({"anchor_spans": -1}, "anchor_spans"),
        ({"anchor_spans": 10**9}, "anchor_spans"),
        ({"anchor_spans": True}, "anchor_spans"),
        ({"end_condition": "free"}, "end_condition"),
        ({"anchor_spans": 0, "end_condition": "absorbing"}, "^anchor_spans: must be at least 1 with end_condition"),
        ({"anchor_spans": 0}, None),  # the wires' pinned ends are the line's end supports
        ({"anchor_spans": 1, "end_condition": "absorbing"}, None),
        ({"rayleigh_alpha_1_s": -1.0}, "rayleigh_alpha_1_s"),
        ({"rayleigh_beta_s": -1e-4}, "rayleigh_beta_s"),
        # types: named, not an AttributeError deep in the model
        ({"messenger": None}, "^messenger: must be a Wire"),
        ({"contact": (20000.0, 1.35, 195.0)}, "^contact: must be a Wire"),
        ({"steady_arm": None}, "^steady_arm: must be a SteadyArm"),
        ({"dropper_positions_m": 4.5}, "^dropper_positions_m: must be a sequence"),
        ({"stitch_wire": "yes"}, "^stitch_wire: must be a StitchWire"),
    ],
)
def test_line(changes: dict[str, Any], field: str | None) -> None:
    if field is None:
        dataclasses.replace(EN50318_LINE, **changes)  # a valid change
        return
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(EN50318_LINE, **changes)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_kg": -1.0}, "steady_arm.mass_kg"),
        ({"vertical_stiffness_n_m": -1.0}, "steady_arm.vertical"),
    ],
)
def test_steady_arm(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SteadyArm(**kwargs)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"masses_kg": ()}, "masses_kg"),
        ({"masses_kg": (7.2, 0.0)}, r"masses_kg\[1\]"),
        # not numbers: were taken as 1.0 and 7.2, or a TypeError
        ({"masses_kg": (True, 15.0)}, r"masses_kg\[0\]: must be a finite number"),
        ({"masses_kg": ("7.2", 15.0)}, r"masses_kg\[0\]: must be a finite number"),
        ({"masses_kg": (None, 15.0)}, r"masses_kg\[0\]: must be a finite number"),
        ({"masses_kg": 7.2}, "masses_kg: must be a tuple of numbers"),
        ({"stiffnesses_n_m": (4200, True)}, r"stiffnesses_n_m\[1\]"),
        ({"stiffnesses_n_m": (4200.0,)}, "stiffnesses_n_m"),
        ({"stiffnesses_n_m": (0.0, 50.0)}, r"stiffnesses_n_m\[0\]"),
        ({"stiffnesses_n_m": (4200.0, -1.0)}, r"stiffnesses_n_m\[1\]"),
        ({"dampings_n_s_m": (10.0,)}, "dampings_n_s_m"),
        ({"dampings_n_s_m": (-1.0, 90.0)}, r"dampings_n_s_m\[0\]"),
        ({"static_force_n": 0.0}, "static_force_n"),
        ({"aero_b_n_s2_m2": float("inf")}, "aero_b_n_s2_m2"),
    ],
)
def test_pantograph(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(EN50318_PANTOGRAPH, **changes)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"speed_m_s": 0.0}, "speed_m_s"),
        ({"pantographs": ()}, "pantographs"),
        ({"pantograph_offsets_m": (0.0, 200.0)}, "pantograph_offsets_m"),
        (
            {"pantographs": (EN50318_PANTOGRAPH,) * 2, "pantograph_offsets_m": (10.0, 200.0)},
            r"pantograph_offsets_m\[0\]",
        ),
        (
            {"pantographs": (EN50318_PANTOGRAPH,) * 2, "pantograph_offsets_m": (0.0, -5.0)},
            r"pantograph_offsets_m\[1\]",
        ),
        (
            {"pantographs": (EN50318_PANTOGRAPH,) * 3, "pantograph_offsets_m": (0.0, 200.0, 100.0)},
            r"pantograph_offsets_m\[2\]",
        ),
        # beyond any train (were run: 1e9 m/s took two steps; a 1e7 m offset ~1e8 steps)
        ({"speed_m_s": 1e9}, "speed_m_s: must be <= 250"),
        (
            {"pantographs": (EN50318_PANTOGRAPH,) * 2, "pantograph_offsets_m": (0.0, 1e7)},
            r"pantograph_offsets_m\[1\]: must be <= 2000",
        ),
        ({"pantographs": (None,)}, "pantographs: must be a tuple of Pantograph"),
        ({"pantographs": EN50318_PANTOGRAPH}, "pantographs: must be a tuple of Pantograph"),
        ({"pantograph_offsets_m": 0.0}, "pantograph_offsets_m: must be a tuple"),
        (
            {"pantographs": (EN50318_PANTOGRAPH,) * 2, "pantograph_offsets_m": (0, True)},
            r"pantograph_offsets_m\[1\]: must be a finite number",
        ),
        (
            {"pantographs": (EN50318_PANTOGRAPH,) * 2, "pantograph_offsets_m": ("0", "200")},
            r"pantograph_offsets_m\[0\]: must be a finite number",
        ),
    ],
)
def test_train(kwargs: dict[str, Any], field: str) -> None:
    base: dict[str, Any] = {
        "speed_m_s": 80.0,
        "pantographs": (EN50318_PANTOGRAPH,),
        "pantograph_offsets_m": (0.0,),
    }
    with pytest.raises(ValueError, match=field):
        Train(**{**base, **kwargs})


def test_line_presag_profile_is_parabolic_within_each_span() -> None:
    line = dataclasses.replace(EN50318_LINE, contact_wire_presag_m=0.06)
    assert line.presag_profile_m(30.0) == pytest.approx(-0.06)
    assert line.presag_profile_m(90.0) == pytest.approx(-0.06)
    assert line.presag_profile_m(60.0) == pytest.approx(0.0)
    assert line.presag_profile_m(15.0) == pytest.approx(-0.045)


def test_the_python_api_names_a_wrong_type_or_value() -> None:
    """Entry points a user calls: a ValueError naming the argument, not an AttributeError, and no
    string or bool silently taken for a number."""
    from models.assessment import InService, TrainType
    from models.dynamics import SimulationSettings, simulate

    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    with pytest.raises(ValueError, match=r"^line: must be a Line"):
        simulate("x", train)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^train: must be a Train"):
        simulate(EN50318_LINE, EN50318_PANTOGRAPH)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^settings: must be a SimulationSettings"):
        simulate(EN50318_LINE, train, "fast")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^run_from_m: must be None or a position"):
        SimulationSettings(run_from_m="10").run_window_m(EN50318_LINE)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^run_to_m: must be None or a position"):
        SimulationSettings(run_to_m=True).run_window_m(EN50318_LINE)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^skip_quiet_wire: must be True or False"):
        SimulationSettings(skip_quiet_wire="no")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^speed_sigma_m_s: must be None"):
        TrainType("t", train, 10.0, speed_sigma_m_s="1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^consumed_damage\[0\]: the damage must be a number"):
        InService(years=1.0, consumed_damage=(("2-1", "x"),))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^consumed_damage\[0\]: must be a \(dropper id, damage\) pair"):
        InService(years=1.0, consumed_damage=({"2-1": 0.1},))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^consumed_damage: must be a tuple"):  # a dict was read as ()
        InService(years=1.0, consumed_damage={"2-1": 0.1})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^consumed_damage\[1\]: dropper '2-1' is given twice"):
        InService(years=1.0, consumed_damage=(("2-1", 0.1), ("2-1", 0.2)))


def test_the_dropper_and_fatigue_entry_points_name_a_wrong_type() -> None:
    from models.assessment import FatigueSetup
    from models.dropper_line import simulate_line
    from models.dynamics import section_settings

    with pytest.raises(ValueError, match=r"^curve: must be an SNCurve"):
        FatigueSetup(None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^run_in_m: must be finite numbers"):
        section_settings((0.0, 100.0), "10", 10.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^section_m: must be \(start, end\)"):
        section_settings((0.0,), 10.0, 10.0)  # type: ignore[arg-type]
    # the arguments are checked before the catenary run is read: none is needed to see it
    for kwargs, field in (({"settings": "x"}, "settings"), ({"window": 5}, "window"), ({"wire": "x"}, "wire")):
        with pytest.raises(ValueError, match=rf"^{field}: must be a"):
            simulate_line(None, clamps="rigid", **kwargs)  # type: ignore[arg-type]
