"""Speed studies: the local pool and a real Dask LocalCluster give the same lives; over HTTP."""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from models.presets import EN50318_LINE
from service.app import create_app
from service.schemas import StudyRequest
from service.settings import Settings
from service.studies import DaskExecutor, LocalExecutor, case_requests, run_study, study_plot

from .test_service_e2e import PNG, running

STUDY: dict[str, Any] = {
    "line": {"preset": "en50318-2002", "n_spans": 3},
    "speeds_kmh": [200, 230, 260, 290, 320],
    "traffic": {"trains_per_day": 50},
    "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 3}},
}


def test_a_cases_change_is_taken_from_the_base_at_its_speed_or_the_bases_first_speed() -> None:
    from service.studies import change_reference

    cases = [{"variant": v, "speed_kmh": s} for v in ("base", "stiff") for s in (230, 300)]
    assert [change_reference(cases, i) for i in range(4)] == [None, 0, 0, 1]


def test_cases_cross_variants_and_speeds() -> None:
    req = StudyRequest.model_validate(
        {
            **STUDY,
            "variants": [
                {
                    "name": "CW 25 kN",
                    "line": {
                        "contact": {"tension_n": 25e3, "mass_per_length_kg_m": 1.35, "bending_stiffness_nm2": 195}
                    },
                }
            ],
        }
    )
    cases = case_requests(req)
    assert [(c[0], c[1]) for c in cases][:2] == [("base", 200.0), ("base", 230.0)]
    assert len(cases) == 10 and cases[-1][0] == "CW 25 kN"
    assert cases[-1][2].line.contact is not None and cases[-1][2].line.contact.tension_n == 25e3
    assert cases[-1][2].line.n_spans == 3 and cases[0][2].train.speed_kmh == 200


def test_a_variant_wire_gives_only_what_changes() -> None:
    """A CW tension alone keeps the line's m' and EI (the preset's, or as the study gives them);
    a catalogue type brings its own m' and EI unless they are given too."""
    variants = [
        {"name": "CW 25 kN", "line": {"contact": {"tension_n": 25e3}}},
        {"name": "AC-120", "line": {"contact": {"type": "AC-120"}, "messenger": {"bending_stiffness_nm2": 50.0}}},
    ]
    req = StudyRequest.model_validate({**STUDY, "speeds_kmh": [250], "variants": variants})
    base, tension, typed = (c[2].line for c in case_requests(req))
    assert base.contact is None  # the preset's
    assert tension.contact is not None and tension.contact.model_dump() == {
        "type": None,
        "tension_n": 25e3,
        "mass_per_length_kg_m": EN50318_LINE.contact.mass_per_length_kg_m,
        "bending_stiffness_nm2": EN50318_LINE.contact.bending_stiffness_nm2,
    }
    assert typed.contact is not None and typed.contact.model_dump() == {
        "type": "AC-120",
        "tension_n": EN50318_LINE.contact.tension_n,
        "mass_per_length_kg_m": None,
        "bending_stiffness_nm2": None,
    }
    assert typed.messenger is not None and typed.messenger.bending_stiffness_nm2 == 50.0
    assert typed.messenger.tension_n == EN50318_LINE.messenger.tension_n
    own = {"type": "AC-120", "tension_n": 22e3, "mass_per_length_kg_m": 1.1}
    req = StudyRequest.model_validate(
        {
            **STUDY,
            "line": {**STUDY["line"], "contact": own},
            "speeds_kmh": [250],
            "variants": [{"name": "25 kN", "line": {"contact": {"tension_n": 25e3}}}],
        }
    )
    _, given = (c[2].line for c in case_requests(req))
    assert given.contact is not None
    assert given.contact.model_dump() == {**own, "tension_n": 25e3, "bending_stiffness_nm2": None}


def test_a_variant_steady_arm_gives_only_what_changes() -> None:
    req = StudyRequest.model_validate(
        {
            **STUDY,
            "line": {**STUDY["line"], "steady_arm": {"mass_kg": 2.5}},
            "speeds_kmh": [250],
            "variants": [{"name": "sprung", "line": {"steady_arm": {"vertical_stiffness_n_m": 5000.0}}}],
        }
    )
    _, sprung = (c[2].line for c in case_requests(req))
    assert sprung.steady_arm is not None
    assert sprung.steady_arm.model_dump() == {"mass_kg": 2.5, "vertical_stiffness_n_m": 5000.0}
    req = StudyRequest.model_validate(
        {**STUDY, "speeds_kmh": [250], "variants": [{"name": "heavy", "line": {"steady_arm": {"mass_kg": 3.0}}}]}
    )
    _, heavy = (c[2].line for c in case_requests(req))
    assert heavy.steady_arm is not None
    assert heavy.steady_arm.vertical_stiffness_n_m == EN50318_LINE.steady_arm.vertical_stiffness_n_m


def test_a_variants_layout_replaces_the_lines_either_way() -> None:
    """A variant with spans on a uniform line (n_spans given), and a uniform variant on a line of
    spans: the variant's layout is used, not a 422 for fields the variant never sent."""
    span = {"length_m": 50.0, "dropper_positions_m": [5.0, 15.0, 25.0, 35.0, 45.0]}
    req = StudyRequest.model_validate(
        {**STUDY, "speeds_kmh": [250], "variants": [{"name": "50 m spans", "line": {"spans": [span] * 3}}]}
    )
    base, variant = (c[2].line for c in case_requests(req))
    assert base.n_spans == 3 and base.spans is None
    assert variant.n_spans is None and variant.spans is not None and len(variant.spans) == 3
    req = StudyRequest.model_validate(
        {
            **STUDY,
            "line": {"preset": "en50318-2002", "spans": [span] * 3},
            "speeds_kmh": [250],
            "variants": [{"name": "uniform", "line": {"n_spans": 4}}],
        }
    )
    _, uniform = (c[2].line for c in case_requests(req))
    assert uniform.n_spans == 4 and uniform.spans is None


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_lives_of_the_local_pool() -> None:
    from distributed import LocalCluster

    req = StudyRequest.model_validate(STUDY)
    local = LocalExecutor(2)
    try:
        expected = run_study(req, local)
    finally:
        local.close()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = DaskExecutor(cluster.scheduler_address)
        try:
            got = run_study(req, dask)
        finally:
            dask.close()
    assert got.dropper_ids == expected.dropper_ids and len(got.dropper_ids) == 9
    np.testing.assert_array_equal(got.life_years, expected.life_years)
    # what an operator asks: raising the speed shortens the shortest life
    shortest = expected.life_years.min(axis=1)
    assert shortest[-1] < shortest[0]


def test_the_life_plot_sorts_the_speeds_and_marks_infinite_lives() -> None:
    """Speeds in any order (they need only be distinct) are drawn in order; a case without damage
    (every life null) is marked, not dropped as NaN, and no numpy warning is raised."""
    speeds = [320.0, 200.0, 260.0]
    cases = [{"variant": v, "speed_kmh": s} for v in ("base", "CW 25 kN") for s in speeds]
    life = [[1e4 / (s / 100) ** 5 * k for k in (1, 2, 3, 5)] for s in speeds]
    summary = {
        "cases": cases,
        "life_years": life + [[None] * 4] * 3,  # the variant does no damage
        "edge": [None] * 4,
        "members": 2,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        png = study_plot(summary)
    assert png.startswith(PNG)


def test_bad_studies_answer_422(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path), start_runner=False)
    with TestClient(app) as c:
        for body, loc in [
            ({**STUDY, "speeds_kmh": []}, ["speeds_kmh"]),
            ({**STUDY, "speeds_kmh": [200, -5]}, ["speeds_kmh", 1]),
            ({**STUDY, "speeds_kmh": [230, 230]}, ["speeds_kmh"]),  # the same case twice (was accepted)
            ({**STUDY, "variants": [{"name": "low", "line": {"system_height_m": 0.5}}]}, ["variants", 0]),
            ({k: v for k, v in STUDY.items() if k != "traffic"}, ["traffic"]),
            (  # the same droppers under other run-in / run-out spans (the base's edge flags were reported)
                {**STUDY, "variants": [{"name": "long", "line": {"n_spans": 5}}]},
                ["variants", 0, "line"],
            ),
            (  # a variant's preset would be ignored (was accepted)
                {**STUDY, "variants": [{"name": "p", "line": {"preset": "en50318-2002"}}]},
                ["variants", 0, "line", "preset"],
            ),
        ]:
            r = c.post("/v1/studies", json=body)
            assert r.status_code == 422, r.text
            assert any(d["loc"][1 : 1 + len(loc)] == loc for d in r.json()["detail"]), r.json()
        # a variant's case refused for a field the variant did not send: the loc is the study's own
        # field (its options; the variant's line as a whole for a field it kept from the base line),
        # never a path under variants[i] the request cannot have; the message names the variant
        one_dropper = [{"length_m": 60, "dropper_positions_m": [30]}] * 3
        stitched = {"stitch_wire": {"length_m": 18, "tension_n": 3500}}
        options = {"droppers": {"ids": ["2-9"]}, "ensemble": {"members": 3}}
        for body, loc in [
            (
                {**STUDY, "options": options, "variants": [{"name": "v", "line": {"spans": one_dropper}}]},
                ["options", "droppers", "ids", 0],
            ),
            ({**STUDY, "variants": [{"name": "v", "line": stitched}]}, ["variants", 0, "line"]),
        ]:
            r = c.post("/v1/studies", json=body)
            assert r.status_code == 422, r.text
            (detail,) = r.json()["detail"]
            assert detail["loc"] == ["body", *loc] and detail["msg"].startswith("on variant 'v': "), detail


@pytest.mark.slow
def test_a_study_over_http_on_the_local_pool_and_on_dask(tmp_path: Path) -> None:
    from distributed import LocalCluster

    body = {**STUDY, "speeds_kmh": [230, 300]}
    results = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        for name, env in (("local", {}), ("dask", {"DROPPERLIFE_DASK_SCHEDULER": cluster.scheduler_address})):
            with running(tmp_path / name, **env) as server, server.client() as c:
                r = c.post("/v1/studies", json=body)
                assert r.status_code == 202, r.text
                assert r.headers["location"].startswith("/v1/studies/")
                job_id = r.json()["id"]
                deadline = time.monotonic() + 300
                while (job := c.get(f"/v1/studies/{job_id}").json())["status"] not in ("succeeded", "failed"):
                    assert time.monotonic() < deadline
                    time.sleep(0.3)
                assert job["status"] == "succeeded", job.get("error")
                assert job["result"]["executor"] == name
                plot = c.get(f"/v1/studies/{job_id}/plots/life.png")
                assert plot.status_code == 200 and plot.content.startswith(PNG)
                results[name] = job["result"]
    assert results["local"]["life_years"] == results["dask"]["life_years"]
    cases = results["local"]["cases"]
    assert [c["speed_kmh"] for c in cases] == [230, 300]
    assert cases[1]["min_life_years"] < cases[0]["min_life_years"]
    # a 3-span line: every dropper is in an edge span, and the result says so (it was silent)
    warnings = results["local"]["warnings"]
    assert any(w.startswith("every dropper assessed lies in a run-in or run-out span") for w in warnings)
    assert any("most damaged of the edge droppers" in w for w in warnings)
    assert any("illustrative" in w for w in warnings) and results["local"]["curve"]["illustrative"] is True
    # what an assessment of each case warns of, said once: the short line, the slack droppers
    assert any(w.startswith("the line has 3 spans") for w in warnings)
    assert any("droppers go slack" in w and "case(s)" in w for w in warnings)
    assert results["local"]["variant_positions_m"] == {"base": results["local"]["positions_m"]}
    # each case's interval, its degrees of freedom and prob_top5, as an assessment's (were missing)
    local = results["local"]
    for key in ("life_years_ci95", "damage_per_year_dof", "prob_top5"):
        assert len(local[key]) == len(cases) and len(local[key][0]) == len(local["dropper_ids"]), key
    # the change between the speeds, member by member (common random numbers), with its own error
    assert local["change_from"] == [None, {"variant": "base", "speed_kmh": 230}]
    assert local["damage_per_year_change"][0] is None
    change = np.array(local["damage_per_year_change"][1])
    difference = np.subtract(local["damage_per_year"][1], local["damage_per_year"][0])
    np.testing.assert_allclose(change, difference, rtol=1e-9, atol=1e-15 * np.abs(difference).max())
    assert np.all(np.array(local["damage_per_year_change_se"][1]) >= 0)
    assert len(local["damage_per_year_change_dof"][1]) == len(local["dropper_ids"])
    low, high = local["life_years_ci95"][1][0]
    assert low is None or low <= local["life_years"][1][0] <= (high if high is not None else math.inf)
