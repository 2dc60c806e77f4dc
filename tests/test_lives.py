"""The assessment as a Python API: traffic mixes, ensembles, determinism, Dask, remaining life."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from fatigue import preset_curve
from fatigue.ensemble import mean_se_dof
from models.assessment import (
    Assessment,
    Ensemble,
    FatigueSetup,
    InService,
    TrainType,
    analysis_section_m,
    assess,
    edge_spans,
    member_draws,
    member_pool,
    run_member,
    summarise,
)
from models.dynamics import simulate
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

pytestmark = pytest.mark.slow

LINE = dataclasses.replace(EN50318_LINE, n_spans=4)
CURVE = FatigueSetup(preset_curve("illustrative-dropper-load-k5"))
SINGLE = TrainType("single", Train.single(300 / 3.6, EN50318_PANTOGRAPH), 80.0)
DOUBLE = TrainType(
    "double", Train(280 / 3.6, (EN50318_PANTOGRAPH, EN50318_PANTOGRAPH), (0.0, 120.0)), 40.0, static_force_sigma=0.05
)


def small(*types: TrainType, members: int = 3, **kw: object) -> Assessment:
    """Spans 2-3 of a 4-span line (the run-in and run-out spans are not simulated at all)."""
    return Assessment(
        line=LINE,
        traffic=types,
        fatigue=CURVE,
        dropper_spans=(2, 3),
        ensemble=Ensemble(members=members, seed=7),
        run_in_spans=1,
        run_out_spans=1,
        **kw,  # type: ignore[arg-type]
    )


@pytest.fixture(scope="module")
def mix() -> object:
    return assess(small(SINGLE, DOUBLE), workers=2)


def test_draws_depend_on_the_seed_the_type_and_the_member_only() -> None:
    a = small(SINGLE, DOUBLE)
    d = member_draws(a, 1, 2)
    alone = member_draws(small(DOUBLE), 0, 2)
    assert d.train == alone.train and np.array_equal(d.ambient_m, alone.ambient_m)
    assert member_draws(a, 1, 3).train.speed_m_s != d.train.speed_m_s
    other_seed = dataclasses.replace(a, ensemble=Ensemble(members=3, seed=8))
    assert member_draws(other_seed, 1, 2).train.speed_m_s != d.train.speed_m_s
    forces = [p.static_force_n for p in d.train.pantographs]
    assert forces[0] != forces[1] and all(abs(f / 120.0 - 1) < 0.3 for f in forces)
    drawn = np.array([[p.static_force_n for p in member_draws(a, 1, k).train.pantographs] for k in range(400)])
    assert (drawn / 120.0).std() == pytest.approx(DOUBLE.static_force_sigma, rel=0.15)  # each pantograph its own
    assert abs(np.corrcoef(drawn.T)[0, 1]) < 0.15
    assert abs(d.train.speed_m_s * 3.6 - 280) < 10 and d.ambient_m.shape == (36, 2)
    # the members' scatter follows the stated distributions (many draws)
    speeds = np.array([member_draws(a, 0, k).train.speed_m_s for k in range(400)]) * 3.6
    assert speeds.mean() == pytest.approx(300, abs=0.4) and speeds.std() == pytest.approx(2.0, rel=0.15)
    amps = np.concatenate([member_draws(a, 0, k).ambient_m.ravel() for k in range(20)])
    assert amps.std() == pytest.approx(1e-3, rel=0.1)


def test_a_mix_is_exactly_the_traffic_weighted_sum_of_its_types(mix) -> None:  # type: ignore[no-untyped-def]
    single, double = assess(small(SINGLE)), assess(small(DOUBLE))
    d = mix.member_damage()
    assert np.array_equal(d[0], single.member_damage()[0]) and np.array_equal(d[1], double.member_damage()[0])
    n_s, n_d = SINGLE.trains_per_day * 365, DOUBLE.trains_per_day * 365
    cols, end = np.arange(d.shape[2]), mix.lives.critical_end
    expected = n_s * d[0][:, cols, end].mean(axis=0) + n_d * d[1][:, cols, end].mean(axis=0)
    assert np.array_equal(mix.lives.damage_per_year, expected)
    # the double unit's trailing pantograph: a second load event per passage
    assert np.all(double.lives.damage_per_passage[0] > 0)


def test_the_same_assessment_gives_identical_results_however_the_members_run(mix) -> None:  # type: ignore[no-untyped-def]
    a = small(SINGLE, DOUBLE)
    serial = assess(a)
    np.testing.assert_array_equal(serial.member_damage(), mix.member_damage())
    np.testing.assert_array_equal(serial.lives.prob_top, mix.lives.prob_top)
    with member_pool(1) as pool:
        one = assess(a, executor=pool)
    np.testing.assert_array_equal(one.member_damage(), mix.member_damage())


def test_dask_gives_the_local_pool_result() -> None:
    from distributed import Client, LocalCluster

    a = small(SINGLE, members=2)
    local = assess(a, workers=2)
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        got = assess(a, executor=client)
    np.testing.assert_array_equal(got.member_damage(), local.member_damage())
    np.testing.assert_array_equal(got.lives.life_years, local.lives.life_years)


def test_one_member_alone_equals_that_member_in_the_ensemble(mix) -> None:  # type: ignore[no-untyped-def]
    m = run_member(small(SINGLE, DOUBLE), 1, 2)
    assert np.array_equal(m.damage, mix.members[1][2].damage)
    assert m.contact == mix.members[1][2].contact


def test_lives_statistics_and_the_critical_list(mix) -> None:  # type: ignore[no-untyped-def]
    lv = mix.lives
    assert mix.ids[0] == "2-1" and len(mix.ids) == 18 and set(mix.edge) == {""}
    assert np.all(lv.life_years_ci95[:, 0] < lv.life_years) and np.all(lv.life_years < lv.life_years_ci95[:, 1])
    assert np.all(lv.damage_per_year_se > 0)
    assert lv.prob_top.sum() == pytest.approx(5.0)
    crit = mix.critical
    assert lv.damage_per_year[crit[0]] == lv.damage_per_year.max()
    # droppers that do no damage (infinite life) are never critical, even with fewer than five left
    none = np.ones(lv.damage_per_year.size, dtype=bool)
    none[crit[:3]] = False
    quiet = dataclasses.replace(
        mix, lives=dataclasses.replace(lv, damage_per_year=np.where(none, 0.0, lv.damage_per_year))
    )
    np.testing.assert_array_equal(quiet.critical, crit[:3])
    stats = mix.contact_statistics()
    # each pantograph's uplift over its own passage, as in a simulation (was missing: null in the API)
    assert all(0.0 < s["uplift_passage_max_mm"] <= s["uplift_max_mm"] for s in stats)
    assert [(s["train_type"], s["pantograph"]) for s in stats] == [("single", 0), ("double", 0), ("double", 1)]
    # the spread over the members is theirs: the standard deviation of each member's mean force
    for s in stats:
        t = [tt.name for tt in mix.assessment.traffic].index(s["train_type"])
        means = [m.contact[s["pantograph"]]["mean_n"] for m in mix.members[t]]
        assert s["std_over_members"]["mean_n"] == pytest.approx(float(np.std(means, ddof=1)), rel=1e-12)
        assert s["std_over_members"]["mean_n"] > 0  # the members' speeds differ, so do their forces


def test_remaining_life_and_the_edges() -> None:
    a = dataclasses.replace(
        small(SINGLE, members=2),
        in_service=InService(years=3.0, consumed_damage=(("2-1", 0.0),), reference_year=2026.0),
    )
    r = assess(a)
    assert r.remaining is not None and r.remaining.due_year is not None
    y = r.lives.damage_per_year
    np.testing.assert_allclose(r.remaining.consumed_damage[1:], 3.0 * y[1:], rtol=1e-14)
    assert r.remaining.consumed_damage[0] == 0.0
    np.testing.assert_allclose(r.remaining.remaining_years[1:], 1.0 / y[1:] - 3.0, rtol=1e-12)
    np.testing.assert_allclose(r.remaining.due_year, 2026.0 + r.remaining.remaining_years)
    # a dropper without damage to come whose recorded consumption already reaches D is due now,
    # and the service lists it first (it was left out with the droppers that are never due)
    from fatigue.ensemble import remaining_life
    from service.pipeline import outcome

    j = int(np.flatnonzero(r.eligible)[-1])
    quiet = np.where(np.arange(y.size) == j, 0.0, y)
    given = np.where(np.arange(y.size) == j, 2.0, np.nan)
    rem = remaining_life(quiet, years_in_service=3.0, consumed_damage=given, reference_year=2026.0)
    due_now = dataclasses.replace(r, lives=dataclasses.replace(r.lives, damage_per_year=quiet), remaining=rem)
    out = outcome(due_now)
    first = out.summary["replace_first"][0]
    assert (first["id"], first["remaining"]["remaining_life_years"]) == (out.table[j]["id"], 0.0)
    # the default edge rule on lines of different lengths (run-in and run-out leave a span)
    cases = ((10, (6, 3)), (30, (11, 3)), (15, (11, 3)), (14, (10, 3)), (4, (0, 3)), (2, (0, 1)), (1, (0, 0)))
    for spans, expected in cases:
        line = dataclasses.replace(EN50318_LINE, n_spans=spans)
        assert edge_spans(Assessment(line=line, traffic=(SINGLE,), fatigue=CURVE)) == expected, spans


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"traffic": ()}, "traffic"),
        ({"traffic": (SINGLE, SINGLE)}, "traffic[1].name"),
        # CRC-32("plumless") == CRC-32("buckeroo"): the two types' members would be the same draws
        (
            {"traffic": (dataclasses.replace(SINGLE, name="plumless"), dataclasses.replace(SINGLE, name="buckeroo"))},
            "traffic[1].name",
        ),
        ({"run_in_spans": 4}, "run_in_spans"),
        ({"run_in_spans": 2, "run_out_spans": 2}, "run_out_spans"),
        ({"days_per_year": 400.0}, "days_per_year"),
        (  # a dropper of the line that is not assessed: said at once, not after the members ran
            {"dropper_spans": (2, 3), "in_service": InService(years=1.0, consumed_damage=(("1-1", 0.1),))},
            "in_service.consumed_damage",
        ),
        # said when the assessment is built, not after a member's catenary ran (or never)
        ({"dropper_ids": ("9-9",)}, "dropper_ids[0]"),
        ({"dropper_ids": ("2-1", "2-99")}, "dropper_ids[1]"),  # was dropped silently
        ({"dropper_ids": ("2-1", "2-2", "2-1")}, "dropper_ids[2]"),  # was another job of the same rows
        ({"dropper_ids": ()}, "dropper_ids"),
        ({"dropper_ids": ("1-1",), "dropper_spans": (2, 3)}, "dropper_ids"),  # was an IndexError
        ({"dropper_spans": (5, 9)}, "dropper_spans"),
        ({"dropper_spans": (2, 1)}, "dropper_spans"),
        ({"dropper_spans": (1.5, 2)}, "dropper_spans"),
        ({"analysis_spans": (0, 5)}, "analysis_spans"),
        ({"dropper_segments": 1}, "dropper_segments"),
        ({"dropper_segments": True}, "dropper_segments"),
        ({"dropper_segments": 30.5}, "dropper_segments"),
        ({"fatigue": None}, "fatigue"),
        ({"settings": None}, "settings"),
        ({"line": 5}, "line"),
        ({"traffic": (5,)}, "traffic"),
        ({"traffic": SINGLE}, "traffic"),
        ({"contact_force_filter": "ideal"}, "contact_force_filter"),
        ({"stepping_window": "yes"}, "stepping_window"),
        ({"include_edges_in_critical": "no"}, "include_edges_in_critical"),
    ],
)
def test_bad_assessments_name_the_field(change: dict[str, object], field: str) -> None:
    kwargs: dict[str, object] = {"line": LINE, "traffic": (SINGLE,), "fatigue": CURVE}
    kwargs.update(change)
    with pytest.raises(ValueError, match="^" + re.escape(field)):
        Assessment(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"members": 1}, "members"),
        ({"members": 1000}, "members"),
        ({"seed": -1}, "seed"),
        ({"ambient_sideways_m": -1e-3}, "ambient"),
    ],
)
def test_bad_ensembles_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}"):
        Ensemble(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"speed_sigma_m_s": -1.0}, "speed_sigma_m_s"),
        ({"speed_sigma_m_s": float("nan")}, "speed_sigma_m_s"),
        ({"speed_sigma_m_s": 30.0}, "speed_sigma_m_s"),
        ({"static_force_sigma": -0.1}, "static_force_sigma"),
        ({"static_force_sigma": float("inf")}, "static_force_sigma"),
        ({"trains_per_day": 0.0}, "trains_per_day"),
        ({"name": ""}, "name"),
    ],
)
def test_bad_train_types_name_the_field(kwargs: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"name": "t", "train": Train.single(80.0, EN50318_PANTOGRAPH), "trains_per_day": 10.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=rf"^{field}"):
        TrainType(**args)  # type: ignore[arg-type]


def test_the_contact_statistics_use_the_assessments_filter() -> None:
    """The summary's contact statistics are evaluate()'s with the assessment's filter; the filter
    leaves the dropper loads alone."""
    from models.en50318 import ContactForceFilter, evaluate

    butter = ContactForceFilter(kind="butterworth", cutoff_hz=20.0, order=4)
    one = dataclasses.replace(small(SINGLE, members=2), dropper_ids=("2-5",))
    ideal = run_member(one, 0, 0)
    filtered = run_member(dataclasses.replace(one, contact_force_filter=butter), 0, 0)
    np.testing.assert_array_equal(ideal.damage, filtered.damage)
    draws = member_draws(one, 0, 0)
    cat = simulate(one.line, draws.train, one.settings)
    stats = evaluate(cat, analysis_section_m(one), force_filter=butter)
    expected = {**stats.as_dict(), "uplift_passage_max_mm": stats.uplift_passage_max_mm}
    assert filtered.contact[0] == {"pantograph": 0, **expected}
    assert filtered.contact[0]["std_n"] != ideal.contact[0]["std_n"]
    assert filtered.contact[0]["mean_n"] == pytest.approx(ideal.contact[0]["mean_n"], abs=0.1)  # kept over the run


def test_a_fatigue_error_on_a_droppers_loads_names_the_assessments_field_and_the_dropper() -> None:
    from fatigue import MeanStressCorrection

    goodman = FatigueSetup(
        preset_curve("illustrative-dropper-load-k5"), mean_stress=MeanStressCorrection("goodman", ultimate=10.0)
    )  # a mean force of some 100 N is beyond an ultimate of 10 N: Goodman is undefined there
    a = dataclasses.replace(small(SINGLE, members=2), fatigue=goodman, dropper_ids=("2-1",))
    with pytest.raises(ValueError, match=r"^fatigue\.mean_stress\.ultimate: .*\(dropper 2-1, top clamp\)$"):
        run_member(a, 0, 0)


def test_the_lives_use_the_speed_as_control_and_the_safety_factors() -> None:
    """Four members of a type with speed scatter only: the damage is regressed on the drawn
    speed (p = 1), so each dropper's error has K - 2 = 2 degrees of freedom where the
    regression is used and equals mean_se_dof of the members' damages at the critical end; a
    life factor of 2 halves every life; a load factor f gives what the curve with its knee
    amplitude divided by f gives with the loads as they are (the same damage, another route)."""
    a = small(SINGLE, members=4)
    res = assess(a, workers=2)
    pick = np.arange(res.lives.critical_end.size)
    damage = np.array([m.damage for m in res.members[0]])[:, pick, res.lives.critical_end]
    controls = np.array([m.controls for m in res.members[0]])
    assert controls.shape == (4, 1)
    mu, se, nu = mean_se_dof(damage, controls)
    np.testing.assert_allclose(res.lives.damage_per_passage_se[0], se, rtol=1e-12)
    np.testing.assert_allclose(res.lives.damage_per_passage[0], np.maximum(mu, 0.0), rtol=1e-12)
    assert np.array_equal(res.lives.damage_per_year_dof, nu) and np.count_nonzero(nu == 2.0) > nu.size // 2
    twice = summarise(dataclasses.replace(a, fatigue=dataclasses.replace(CURVE, safety_factor_life=2.0)), res.members)
    np.testing.assert_allclose(twice.lives.life_years, res.lives.life_years / 2.0, rtol=1e-12)
    two = small(SINGLE, members=2)
    factored = assess(dataclasses.replace(two, fatigue=dataclasses.replace(CURVE, safety_factor_load=1.2)), workers=2)
    lower_knee = dataclasses.replace(CURVE.curve, knee_amplitude=CURVE.curve.knee_amplitude / 1.2)
    moved = assess(dataclasses.replace(two, fatigue=dataclasses.replace(CURVE, curve=lower_knee)), workers=2)
    plain = assess(two, workers=2)
    np.testing.assert_allclose(factored.member_damage(), moved.member_damage(), rtol=1e-9)
    ratio = factored.member_damage()[plain.member_damage() > 0] / plain.member_damage()[plain.member_damage() > 0]
    assert ratio.min() >= 1.2**5 * (1 - 1e-9)  # at least the slope above the knee, k = 5
