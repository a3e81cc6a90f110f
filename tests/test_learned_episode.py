"""A scenario with learned models: trained on demand, deterministic, W from the checkpoint."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from spo_des.models.runtime.factory import prepare_models
from spo_des.models.runtime.learned import CARD_FILE, FIGURE_FILE, LearnedPolicy, LearnedWorldModel
from spo_des.scenario import ScenarioError, parse_scenario
from spo_des.scenario.sections import TrainSpec
from spo_des.schema.fields import FieldError
from spo_des.sim.verifier import TubeWeights
from spo_des.study.calibrate import Calibrator
from spo_des.study.resources import EpisodeResources
from spo_des.study.run import run_scenario

# Three demonstrations, one DAgger round of two episodes and two epochs: a poor model,
# but every stage of the real pipeline.
TRAIN = {"episodes": 3, "seed": 5, "max_epochs": 2, "betas": [0.5], "round_episodes": 2,
         "evaluation_episodes": 2}  # fmt: skip


def _document(checkpoint: str, train: dict[str, Any] | None = TRAIN) -> dict[str, Any]:
    model: dict[str, Any] = {"kind": "learned", "checkpoint": checkpoint}
    if train is not None:
        model["train"] = train
    return {
        "name": "learned_smoke",
        "task": "stack_blocks",
        # A 2-epoch model's chunks all miss, so spo runs to the time limit: keep it short.
        "control": {"max_steps": 30, "time_limit_s": 8},
        "network": {"uplink": "delay 75ms 15ms", "downlink": "delay 75ms 15ms"},
        "model": model,
        "strategies": {"blocking": {}, "spo": {"k_min": 2, "k_max": 10, "beta": 1}},
        "replicates": 1,
    }


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A scenario whose checkpoint did not exist, after ``prepare_models`` trained it."""
    folder = tmp_path_factory.mktemp("learned")
    scenario = parse_scenario(_document("ck"), source="<test>", base_dir=folder)
    assert not (folder / "ck").exists()
    prepare_models(scenario)
    return scenario


def test_prepare_models_trains_a_missing_checkpoint(trained: Any) -> None:
    folder = Path(trained.model.checkpoint)
    card = json.loads((folder / CARD_FILE).read_text())
    assert card["data"]["episodes"] == 3 + 2  # demonstrations, then one DAgger round
    assert card["data"]["rows_per_round"][1] > 0
    assert card["closed_loop"]["episodes"] == 2
    # The egocentric view: the task's 10 policy features (two offsets, two yaw pairs) and
    # their asinh copies, the heights and z axes of the gripper and the two bodies, the
    # two fingers and the command; out, the Cartesian command (twist and gripper).
    assert (card["policy"]["head"], card["policy"]["view"]) == ("cartesian", "egocentric")
    assert card["policy"]["sizes"] == [10 + 10 + 3 + 3 * 3 + 2 + 1, 512, 512, 512, 7]
    assert card["world_model"]["sizes"] == [54, 512, 512, 512, 46]
    assert card["policy"]["epochs"] == card["world_model"]["epochs"] == 2
    # The policy's last fits were the chunk rounds on the world model's predicted states.
    rounds = card["chunk_dagger"]["per_round"]
    assert [r["round"] for r in rounds] == [1, 2] and all(r["rows"] > 0 for r in rounds)
    assert card["open_loop"]["horizon"] == list(range(1, 11))
    assert sorted(card["open_loop"]["components"]) == sorted(
        ["joint_pos", "joint_vel", "fingers", "finger_vel", "ee_pose", "gripper_cmd",
         "block.pose", "block.vel", "base.pose"]
    )  # fmt: skip
    assert (folder / FIGURE_FILE).read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in folder.parent.iterdir() if p.name.startswith(".")] == []


def test_the_cloud_gets_the_learned_models(trained: Any) -> None:
    with EpisodeResources() as resources:
        policy, world_model = resources.models(trained)
        assert isinstance(policy, LearnedPolicy)
        assert isinstance(world_model, LearnedWorldModel)
        state = resources.edge_world(trained).state()
        assert policy.act(state[None, :]).shape == (1, 8)
        assert world_model.step(state[None, :], policy.act(state[None, :])).dtype == np.float64


def test_verifier_weights_come_from_the_checkpoint(trained: Any) -> None:
    stored = json.loads((Path(trained.model.checkpoint) / "calibration.json").read_text())
    assert np.array_equal(Calibrator()(trained).weights, np.asarray(stored["weights"]))


def test_a_learned_run_is_byte_identical_twice(trained: Any, tmp_path: Path) -> None:
    outputs = []
    for name in ("a", "b"):
        summary = run_scenario(trained, tmp_path / name, jobs=1, report=False)
        assert summary.failures == []
        files = ("episodes.parquet", "ticks.parquet")
        outputs.append({f: (tmp_path / name / f).read_bytes() for f in files})
    assert outputs[0] == outputs[1]
    rows = pq.read_table(tmp_path / "a" / "episodes.parquet").to_pylist()
    blocking, spo = rows
    assert (blocking["strategy"], spo["strategy"]) == ("blocking", "spo")
    # Blocking runs the learned policy's answers one by one: exactly one per round trip.
    assert (blocking["exec_steps"], blocking["pred_generated"]) == (30, 30)
    # spo's chunks were rolled out by the learned models and checked by the tube.
    assert spo["pred_generated"] == spo["pred_executed"] + spo["pred_discarded"] > 0


def test_a_missing_checkpoint_needs_a_train_section(tmp_path: Path) -> None:
    with pytest.raises((FieldError, ScenarioError), match=r"model\.checkpoint: no such file"):
        parse_scenario(_document("nothing_here", train=None), source="<t>", base_dir=tmp_path)
    scenario = parse_scenario(_document("nothing_here"), source="<t>", base_dir=tmp_path)
    assert scenario.model.train == TrainSpec(
        episodes=3, seed=5, max_epochs=2, betas=(0.5,), round_episodes=2, evaluation_episodes=2
    )
    assert scenario.model.checkpoint == str(tmp_path / "nothing_here")


def test_train_section_rejects_unknown_fields(tmp_path: Path) -> None:
    with pytest.raises((FieldError, ScenarioError), match=r"model\.train\.epochs: unknown field"):
        parse_scenario(_document("x", train={"epochs": 3}), source="<t>", base_dir=tmp_path)


def test_a_learned_checkpoint_gets_a_residual_tube_of_its_own(trained: Any) -> None:
    """``calibration.kind: residual`` on a learned model: W from its own residuals on its
    own policy's nominal rollouts, ε from χ², and not the checkpoint's state tube."""
    edge = dataclasses.replace(
        trained.edge,
        calibration=dataclasses.replace(trained.edge.calibration, kind="residual", episodes=2),
        epsilon_base="auto",
    )
    scenario = dataclasses.replace(trained, edge=edge)
    settled = Calibrator()(scenario)
    tube = settled.weights
    assert isinstance(tube, TubeWeights)  # half its chunks start from a hold (design.md §3.10)
    weights = tube.nominal
    stored = json.loads((Path(trained.model.checkpoint) / "calibration.json").read_text())
    assert weights.shape == (46,) and np.all(np.isfinite(weights)) and np.all(weights > 0)
    assert tube.after_hold is not None and tube.after_hold.shape == (10, 46)
    assert np.all(tube.after_hold <= weights) and np.all(tube.after_hold > 0)
    assert not np.array_equal(weights, np.asarray(stored["weights"]))
    epsilon = settled.epsilon
    assert np.isfinite(epsilon) and epsilon > 1.0
    again = Calibrator()(scenario).weights  # seeded: the same tube again
    assert isinstance(again, TubeWeights) and again.after_hold is not None
    assert np.array_equal(again.nominal, weights)
    assert np.array_equal(again.after_hold, tube.after_hold)


def test_a_checkpoint_refuses_a_world_of_other_physics(trained: Any) -> None:
    """The model card records the physics it was trained under; a scenario that steps its
    worlds otherwise is told which setting differs, before any episode runs."""
    from spo_des.models.runtime.factory import make_models
    from spo_des.robot import make_task
    from spo_des.scenario import PhysicsConfig

    card = json.loads((Path(trained.model.checkpoint) / CARD_FILE).read_text())
    assert card["data"]["collect"]["solver_iterations"] == 50
    assert card["data"]["collect"]["contact_erp"] == 0.08
    task = make_task(trained.task)
    try:
        cases = ((PhysicsConfig(substeps=4), "substeps"),
                 (PhysicsConfig(solver_iterations=20), "solver_iterations"))  # fmt: skip
        for physics, field in cases:
            other = dataclasses.replace(trained, physics=physics)
            with pytest.raises(ValueError, match=rf"trained at physics\.{field} = "):
                make_models(other, task)
        policy, world_model = make_models(trained, task)  # its own physics: accepted
        assert isinstance(policy, LearnedPolicy) and isinstance(world_model, LearnedWorldModel)
    finally:
        task.close()
