"""Every file in scenarios/ runs, in a short form: first and last sweep point, each
strategy, one replicate, a few control ticks — real PyBullet, real links, real cloud."""

from pathlib import Path

import pytest
from helpers import ROOT, unit_tube

from spo_des.scenario import load_scenario
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.resources import EpisodeResources

SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
SHORT = ["control.max_steps=6", "control.time_limit_s=3", "replicates=1"]
#: A learned scenario trains a tiny checkpoint of its own in a temporary folder: the
#: real recipe takes minutes, and the repository's checkpoints/ must not get a poor one.
TINY_TRAIN = [
    "model.train.episodes=2", "model.train.max_epochs=1", "model.train.betas=[0.5]",
    "model.train.round_episodes=1", "model.train.evaluation_episodes=1",
]  # fmt: skip


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_runs_in_short_form(path: Path, tmp_path: Path) -> None:
    scenario = load_scenario(path, SHORT)
    if scenario.model.kind == "learned":
        own = [f"model.checkpoint={tmp_path / 'checkpoint'}", *TINY_TRAIN]
        scenario = load_scenario(path, [*SHORT, *own])
        from spo_des.models.runtime.factory import prepare_models

        prepare_models(scenario)  # builds the checkpoint when it is missing
    points = scenario.points()
    with EpisodeResources() as resources:
        for point in {points[0].index: points[0], points[-1].index: points[-1]}.values():
            tube = unit_tube(point.scenario)
            for spec in point.scenario.strategies:
                key = EpisodeKey(point.index, point.label, spec.label, spec.kind, 0)
                result = run_episode(point.scenario, key, tube, resources)
                row = result.row
                assert row["ticks"] == result.ticks.num_rows > 0
                assert row["pred_generated"] == row["pred_executed"] + row["pred_discarded"]
                assert row["end_reason"] in ("success", "max_steps", "time_limit")
