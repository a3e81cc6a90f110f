"""The sweep scenarios: their grids, stable episode keys, the manifest, a short run each."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from helpers import ROOT

from spo_des.scenario import load_scenario
from spo_des.study.run import run_scenario
from spo_des.study.runner import plan_jobs

SCENARIOS = ROOT / "scenarios"
# A short form of each file: two corner points of its grid, 10 steps, one replicate.
SHORT = {
    "latency_sweep": "sweep={network.rtt_ms: [25, 300], network.jitter_ms: [20]}",
    "outage_sweep": "sweep={'outages.sources[0].rate_hz': [1.0],"
    " 'outages.sources[0].duration_ms': [30, 300]}",
}
COMMON = ["control.max_steps=10", "replicates=1", "edge.calibration.episodes=1"]


def _no_calibration(scenario):
    return None


def test_latency_sweep_grid():
    scenario = load_scenario(SCENARIOS / "latency_sweep.yaml")
    points = scenario.points()
    assert len(points) == 18
    assert (points[0].label, points[-1].label) == (
        "network.rtt_ms=25, network.jitter_ms=0",
        "network.rtt_ms=300, network.jitter_ms=20",
    )
    last = points[-1].scenario.network.uplink.delay
    assert (last.mean_ms, last.jitter_ms, last.distribution) == (150.0, 20.0, "normal")
    assert [s.label for s in scenario.strategies] == ["blocking", "nftc", "spo"]


def test_outage_sweep_grid():
    scenario = load_scenario(SCENARIOS / "outage_sweep.yaml")
    points = scenario.points()
    assert len(points) == 9
    source = points[5].scenario.outages.sources[0]
    assert (source.rate_hz, source.duration.distribution, source.duration.value_ms) == (
        0.5,
        "constant",
        300.0,
    )
    assert points[5].label == "outages.sources[0].rate_hz=0.5, outages.sources[0].duration_ms=300"


def test_episode_keys_are_stable_and_ordered():
    scenario = load_scenario(SCENARIOS / "outage_sweep.yaml")
    names = [job.key.name for job in plan_jobs(scenario, _no_calibration)]
    assert len(names) == 9 * 3 * 2 == len(set(names))
    assert names[:7] == [
        "p000-blocking-r000", "p000-blocking-r001", "p000-nftc-r000", "p000-nftc-r001",
        "p000-spo-r000", "p000-spo-r001", "p001-blocking-r000",
    ]  # fmt: skip
    # A change that is not part of the key (a cap) keeps every key; seeds follow the keys.
    capped = load_scenario(SCENARIOS / "outage_sweep.yaml", ["control.max_steps=50"])
    assert [job.key for job in plan_jobs(capped, _no_calibration)] == [
        job.key for job in plan_jobs(scenario, _no_calibration)
    ]


@pytest.mark.parametrize("name", sorted(SHORT))
def test_short_form_runs_and_the_manifest_lists_the_points(name: str, tmp_path: Path):
    scenario = load_scenario(SCENARIOS / f"{name}.yaml", [*COMMON, SHORT[name]])
    summary = run_scenario(scenario, tmp_path, jobs=1, report=False)
    assert (summary.ran, summary.failures) == (6, [])
    episodes = pq.read_table(tmp_path / "episodes.parquet").to_pydict()
    assert list(zip(episodes["point"], episodes["strategy"], strict=True)) == [
        (p, s) for p in (0, 1) for s in ("blocking", "nftc", "spo")
    ]
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert [(p["index"], p["label"]) for p in manifest["points"]] == [
        (p.index, p.label) for p in scenario.points()
    ]
    assert len(manifest["expected_episodes"]) == 6


def test_model_accuracy_sweep_grid():
    scenario = load_scenario(SCENARIOS / "model_accuracy_sweep.yaml")
    sizes = [p.scenario.model.prediction_noise.size for p in scenario.points()]
    assert sizes == [0, 1, 2, 3, 4, 8, 16]
    assert {p.scenario.model.prediction_noise.growth for p in scenario.points()} == {"random_walk"}
    assert [s.label for s in scenario.strategies] == ["blocking", "nftc", "spo", "spo_pipelined"]
    assert len(plan_jobs(scenario, _no_calibration)) == 7 * 4 * 2


def test_disturbance_grid():
    scenario = load_scenario(SCENARIOS / "disturbance.yaml")
    grid = [
        (p.scenario.task, p.scenario.edge.calibration.kind, p.scenario.edge.epsilon_auto,
         p.scenario.drift.pushes.impulse_ns, p.scenario.edge.hold_watch)
        for p in scenario.points()
    ]  # fmt: skip
    assert len(grid) == 24 == len(set(grid))
    assert grid[:7] == [
        ("insert_onto_square_peg", "state", False, 0.004, False),
        ("insert_onto_square_peg", "state", False, 0.004, True),
        ("insert_onto_square_peg", "state", False, 0.015, False),
        ("insert_onto_square_peg", "state", False, 0.015, True),
        ("insert_onto_square_peg", "state", False, 0.04, False),
        ("insert_onto_square_peg", "state", False, 0.04, True),
        ("insert_onto_square_peg", "residual", True, 0.004, False),
    ]
    assert {task for task, *_ in grid} == {"insert_onto_square_peg", "put_groceries_in_cupboard"}


def test_model_accuracy_short_form_draws_its_figure(tmp_path: Path):
    overrides = [
        "control.max_steps=10", "replicates=1", "edge.calibration.episodes=1",
        "sweep={model.prediction_noise.size: [0, 16]}",
        "strategies={blocking: {}, spo: {k_min: 2, k_max: 10, beta: 1}}",
    ]  # fmt: skip
    scenario = load_scenario(SCENARIOS / "model_accuracy_sweep.yaml", overrides)
    summary = run_scenario(scenario, tmp_path, jobs=1, report=True)
    assert (summary.ran, summary.failures) == (4, [])
    assert (tmp_path / "report" / "figures" / "model_accuracy.png").is_file()
    report = (tmp_path / "report" / "report.md").read_text()
    assert "model_accuracy.png" in report
    assert "### Crossing points along the model error" in report
    crossings = (tmp_path / "report" / "tables" / "crossings.csv").read_text().splitlines()
    assert crossings[0] == "question,value,low,high,n,crossed,unit"
    assert [line.split(",")[0] for line in crossings[1:]] == [
        "spo's idle advantage over blocking halves", "spo idles more than blocking",
    ]  # fmt: skip


def test_disturbance_short_form_reports_its_pushes(tmp_path: Path):
    overrides = [
        "task=insert_onto_square_peg", "control.time_limit_s=2", "replicates=1",
        "edge.calibration.episodes=1", "drift.pushes.rate_hz=5", "drift.pushes.targets=[ring]",
        "sweep={zip: [{edge.calibration.kind: [state, residual], edge.epsilon_base: [20, auto]}]}",
        "strategies={nftc: {k: 10}}", "report.baselines=[nftc]",
    ]  # fmt: skip
    scenario = load_scenario(SCENARIOS / "disturbance.yaml", overrides)
    summary = run_scenario(scenario, tmp_path, jobs=1, report=True)
    assert (summary.ran, summary.failures) == (2, [])
    episodes = pq.read_table(tmp_path / "episodes.parquet").to_pydict()
    assert all(n > 0 for n in episodes["pushes_applied"])
    table = (tmp_path / "report" / "tables" / "detection.csv").read_text().splitlines()
    assert table[0].startswith("point,strategy,applied,verified,detected")
    assert len(table) == 3  # a row per tube
    assert "Detection of pushes" in (tmp_path / "report" / "report.md").read_text()
