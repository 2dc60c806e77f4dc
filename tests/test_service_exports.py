"""Exports of a finished assessment: the CSVs read back by the csv module hold the JSON's numbers."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.pipeline import run_assessment_job
from service.settings import Settings
from service.store import JobStore

pytestmark = pytest.mark.slow

SMALL = {
    "line": {"n_spans": 1},
    "train": {"speed_kmh": 250},
    "traffic": {"trains_per_day": 50},
    "options": {"ensemble": {"members": 2, "seed": 3}},
}


class Quiet:
    def report(self, stage: str, fraction: float) -> None:
        pass


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, str]]:
    """One small assessment run in this process (what a job worker does), served by the app."""
    data = tmp_path_factory.mktemp("exports")
    app = create_app(Settings(data_dir=data), start_runner=False)
    with TestClient(app) as c:
        job = c.post("/v1/assessments", json=SMALL).json()["id"]
        store: JobStore = app.state.store
        attempt = store.claim(job)
        record = store.get(job)
        assert attempt is not None and record is not None
        summary = run_assessment_job(store, record, Quiet())
        assert store.finish(job, attempt, "succeeded", summary=summary)
        yield c, job


def read_csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def number(text: str) -> float | None:
    return None if text == "" else float(text)


def test_the_dropper_table_as_csv_has_the_json_numbers(finished: tuple[TestClient, str]) -> None:
    c, job = finished
    table = c.get(f"/v1/assessments/{job}/droppers").json()
    r = c.get(f"/v1/assessments/{job}/droppers.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="{job}-droppers.csv"' in r.headers["content-disposition"]
    rows = read_csv(r.text)
    assert len(rows) == len(table) == 9
    for row, item in zip(rows, table, strict=True):
        assert row["id"] == item["id"] and int(row["span"]) == item["span"]
        for key in ("position_m", "length_m", "static_force_n", "damage_per_year", "max_force_n", "slack_time_s"):
            assert number(row[key]) == item[key], key  # exact: floats written at full precision
        assert number(row["life_years"]) == item["life_years"]
        assert number(row["life_years_ci95.low"]) == item["life_years_ci95"][0]
        assert number(row["life_years_ci95.high"]) == item["life_years_ci95"][1]
        assert number(row["damage_per_passage_by_type.train"]) == item["damage_per_passage_by_type"]["train"]
    assert {"position_m", "static_force_n", "life_years", "slack_time_s"} <= set(rows[0])  # units in the names


def test_a_droppers_histories_and_cycles_as_csv(finished: tuple[TestClient, str]) -> None:
    c, job = finished
    dropper = c.get(f"/v1/assessments/{job}/droppers").json()[4]["id"]
    detail = c.get(f"/v1/assessments/{job}/droppers/{dropper}", params={"max_points": 200_000}).json()
    hist = read_csv(c.get(f"/v1/assessments/{job}/droppers/{dropper}/histories.csv").text)
    assert list(hist[0]) == ["time_s", "top_force_n", "bottom_force_n", "top_moment_nm", "bottom_moment_nm"]
    assert len(hist) == len(detail["time_s"])  # full resolution (the detail was not decimated)
    np.testing.assert_array_equal([float(r["time_s"]) for r in hist], detail["time_s"])
    np.testing.assert_array_equal([float(r["top_force_n"]) for r in hist], detail["top_force_n"])
    np.testing.assert_array_equal([float(r["bottom_moment_nm"]) for r in hist], detail["bottom_moment_nm"])
    cycles = read_csv(c.get(f"/v1/assessments/{job}/droppers/{dropper}/cycles.csv").text)
    assert list(cycles[0]) == ["end", "range_n", "mean_n", "count"]  # the load curve's unit, N
    assert {r["end"] for r in cycles} == {detail["critical_end"]}  # the passage's end, named
    assert [float(r["range_n"]) for r in cycles] == detail["cycles"]["ranges"]
    assert [float(r["count"]) for r in cycles] == detail["cycles"]["counts"]
    assert c.get(f"/v1/assessments/{job}/droppers/9-9/cycles.csv").status_code == 404


def test_the_arrays_as_npz(finished: tuple[TestClient, str]) -> None:
    c, job = finished
    r = c.get(f"/v1/assessments/{job}/arrays.npz")
    assert r.status_code == 200
    with np.load(io.BytesIO(r.content)) as arrays:
        damage: Any = arrays["member_damage"]
        assert damage.shape == (1, 2, 9, 2)  # train types, members, droppers, ends
        assert "contact_force_n" in arrays.files and "time_s" in arrays.files
        kept = {k: arrays[k] for k in arrays.files}
    # each dropper's FEM force over its moving steps; the detail reads the whole row back from them
    assert kept["fem_force_n_window"].shape[0] == 9 and "fem_force_n" not in kept
    table = c.get(f"/v1/assessments/{job}/droppers").json()
    for j in (0, 4, 8):
        detail = c.get(f"/v1/assessments/{job}/droppers/{table[j]['id']}", params={"max_points": 200_000}).json()
        assert detail["fem_time_s"] == kept["time_s"].tolist()
        first, count = int(kept["fem_force_n_first_step"][j]), int(kept["fem_force_n_samples"][j])
        fem = np.asarray(detail["fem_force_n"])
        np.testing.assert_array_equal(fem[first : first + count], kept["fem_force_n_window"][j, :count])
        assert np.all(fem[:first] == fem[first]) and np.all(fem[first + count :] == fem[first + count - 1])
        assert fem.max() <= np.float32(table[j]["fem_max_force_n"])  # member 0's, of the members' highest
    again = c.get(f"/v1/assessments/{job}/arrays.npz", headers={"If-None-Match": r.headers["etag"]})
    assert again.status_code == 304


def test_exports_of_an_unfinished_job_are_409(tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path), start_runner=False)) as c:
        job = c.post("/v1/assessments", json=SMALL).json()["id"]
        for path in ("droppers.csv", "arrays.npz", "droppers/1-1/histories.csv"):
            assert c.get(f"/v1/assessments/{job}/{path}").status_code == 409
