"""Every impossible parameter of the multibody dropper raises ValueError naming the field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.dropper import Chain, ChainSettings, ClampCompliance, DropperWire, bow_segment_angles
from models.dropper_line import LineWindow
from models.dropper_rig import RigParameters


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_per_length_kg_m": 0.0}, "mass_per_length_kg_m"),
        ({"mass_per_length_kg_m": -1.0}, "mass_per_length_kg_m"),
        ({"bending_stiffness_nm2": 0.0}, "bending_stiffness_nm2"),
        ({"axial_stiffness_n_m": -5.0}, "axial_stiffness_n_m"),
        ({"axial_rigidity_n": 0.0}, "axial_rigidity_n"),
        ({"axial_retardation_s": -1e-6}, "axial_retardation_s"),
        ({"bending_retardation_s": -1e-6}, "bending_retardation_s"),
        ({"diameter_m": 0.0}, "diameter_m"),
        ({"drag_coefficient": -0.1}, "drag_coefficient"),
        ({"air_density_kg_m3": -1.0}, "air_density_kg_m3"),
        ({"bow_ratio": 0.5}, "bow_ratio"),
        ({"bow_ratio": 0.45}, "bow_ratio"),
        ({"bow_ratio": -0.001}, "bow_ratio"),
        ({"bow_ratio": math.nan}, "bow_ratio"),
        ({"mass_per_length_kg_m": math.inf}, "mass_per_length_kg_m"),
        ({"fitting_stiffness_nm_rad": 0.0}, "fitting_stiffness_nm_rad"),
        ({"fitting_stiffness_nm_rad": -1.0}, "fitting_stiffness_nm_rad"),
        ({"fitting_stiffness_nm_rad": math.inf}, "fitting_stiffness_nm_rad"),
    ],
)
def test_wire_rejects(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}"):
        DropperWire(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_segments": 1}, "n_segments"),
        ({"n_segments": 2.0}, "n_segments"),
        ({"n_segments": True}, "n_segments"),
        ({"n_segments": 10**7}, "n_segments"),
        ({"safety_factor": 0.0}, "safety_factor"),
        ({"safety_factor": 1.2}, "safety_factor"),
        ({"time_step_s": 0.0}, "time_step_s"),
        ({"output_step_s": -1.0}, "output_step_s"),
        ({"lateral_step_s": 0.0}, "lateral_step_s"),
    ],
)
def test_settings_reject(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}"):
        ChainSettings(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "field", ["k1_n_m", "k2_n_m", "ms1_kg", "ms2_kg", "mc1_kg", "mc2_kg", "lift_m", "length_m", "duration_s"]
)
def test_rig_rejects_non_positive(field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}"):
        RigParameters(**{field: 0.0})


def test_rig_rejects_other() -> None:
    with pytest.raises(ValueError, match=r"^k1_damping_ratio"):
        RigParameters(k1_damping_ratio=-0.1)
    with pytest.raises(ValueError, match=r"^k2_damping_ratio"):
        RigParameters(k2_damping_ratio=-0.1)
    with pytest.raises(ValueError, match=r"^lift_m"):
        RigParameters(lift_m=1.2)
    with pytest.raises(ValueError, match=r"^top_start"):
        RigParameters(top_start="floating")  # type: ignore[arg-type]


def test_window_rejects() -> None:
    with pytest.raises(ValueError, match=r"^threshold_m"):
        LineWindow(threshold_m=0.0)
    with pytest.raises(ValueError, match=r"^lead_s"):
        LineWindow(lead_s=-1.0)
    with pytest.raises(ValueError, match=r"^lead_s: must be >= 0.2 s"):  # not converged below (docs/dropper.md)
        LineWindow(lead_s=0.1)
    with pytest.raises(ValueError, match=r"^settle_s"):
        LineWindow(settle_s=-1.0)
    with pytest.raises(ValueError, match=r"^slack_margin_m"):
        LineWindow(slack_margin_m=-1e-3)
    with pytest.raises(ValueError, match=r"^basis"):
        LineWindow(basis="always")


def test_chain_rejects() -> None:
    with pytest.raises(ValueError, match=r"^lengths_m\[1\]"):
        Chain([1.0, 0.0], DropperWire(), 30)
    with pytest.raises(ValueError, match=r"^lengths_m"):
        Chain([], DropperWire(), 30)
    with pytest.raises(ValueError, match=r"^n_segments"):
        Chain([1.0], DropperWire(), 1)
    chain = Chain([1.0], DropperWire(), 30)
    limit = float(chain.stable_time_step()[0])
    with pytest.raises(ValueError, match=r"^time_step_s"):
        chain.time_step(ChainSettings(time_step_s=1.01 * limit))
    assert chain.time_step(ChainSettings(time_step_s=0.5 * limit)) == 0.5 * limit


def test_clamps_reject() -> None:
    ok = np.ones((2, 3))
    with pytest.raises(ValueError, match=r"^stiffness_n_m"):
        ClampCompliance(np.ones(3), np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match=r"^impedance_n_s_m"):
        ClampCompliance(ok, np.zeros((2, 3)), ok)
    with pytest.raises(ValueError, match=r"^mass_kg"):
        ClampCompliance(ok, ok, -ok)


def test_bow_angles() -> None:
    psi = bow_segment_angles(30, 1 / 500)
    offset = np.sum(np.sin(psi[:15])) / 30
    assert offset == pytest.approx(1 / 500, rel=1e-9)
    assert np.allclose(psi, -psi[::-1])
    assert np.all(bow_segment_angles(30, 0.0) == 0.0)


def test_line_rejects_bad_droppers() -> None:
    from dataclasses import dataclass

    from models.dropper_line import simulate_line

    @dataclass
    class Fake:
        dropper_length_m: np.ndarray

    fake = Fake(np.ones(3))
    with pytest.raises(ValueError, match=r"^droppers"):
        simulate_line(fake, [5], clamps="rigid")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^droppers"):
        simulate_line(fake, [], clamps="rigid")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^workers"):
        simulate_line(fake, [0], clamps="rigid", workers=0)  # type: ignore[arg-type]


def test_line_mode_needs_an_explicit_clamp_model() -> None:
    """Rigid clamps were the silent default without ``line=`` (peaks 2-3 x those with the
    wires' compliance): now the caller must say which."""
    import inspect

    from models.dropper_line import simulate_line

    clamps = inspect.signature(simulate_line).parameters["clamps"]
    assert clamps.default is inspect.Parameter.empty and clamps.kind is inspect.Parameter.KEYWORD_ONLY
    with pytest.raises(TypeError, match="clamps"):
        simulate_line(object(), [0])  # type: ignore[arg-type, call-arg]
    with pytest.raises(ValueError, match=r"^clamps: must be the simulated Line"):
        simulate_line(type("Fake", (), {"dropper_length_m": np.ones(3)})(), [0], clamps="compliant")  # type: ignore[arg-type]
