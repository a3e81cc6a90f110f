"""The ensemble world model (design.md §3.12): trained by the real recipe at a small size,
its mean the prediction, its members' disagreement the spread a reply carries."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from spo_des.core.messages import Request
from spo_des.models.protocols import SpreadQuery
from spo_des.models.runtime.ensemble import ENSEMBLE_FILE, EnsembleWorldModel, member_file
from spo_des.models.runtime.factory import prepare_models
from spo_des.models.runtime.learned import CARD_FILE, LearnedWorldModel, load_learned
from spo_des.models.runtime.mlp import NetSpec, NormalisedMLP, Normaliser, build_net, load_mlp
from spo_des.models.training.ensemble import Windows, calibrate, measure
from spo_des.robot import World, make_task
from spo_des.scenario import ScenarioError, parse_scenario
from spo_des.sim.cloud import rollout_steps
from spo_des.sim.safe_stop import SafeStop
from spo_des.study.run import run_scenario

TRAIN = {"episodes": 3, "seed": 5, "max_epochs": 2, "betas": [0.5], "round_episodes": 2,
         "evaluation_episodes": 2, "chunk_rounds": 1}  # fmt: skip


def _document(checkpoint: str, members: int) -> dict[str, Any]:
    return {
        "name": "ensemble_smoke",
        "task": "stack_blocks",
        "control": {"max_steps": 30, "time_limit_s": 6},
        "network": {"uplink": "delay 75ms 15ms", "downlink": "delay 75ms 15ms"},
        "model": {
            "kind": "learned",
            "checkpoint": checkpoint,
            "train": {**TRAIN, "ensemble": members},
        },
        "strategies": {"spo": {"k_min": 2, "k_max": 10, "beta": 1}, "spo_uncertain": {}},
        "replicates": 1,
    }


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Two checkpoints of the same recipe and seed: one world model, and three."""
    folder = tmp_path_factory.mktemp("ensemble")
    out = {}
    for members in (1, 3):
        document = _document(f"ck{members}", members)
        out[members] = parse_scenario(document, source="<test>", base_dir=folder)
        prepare_models(out[members])
    return out


def _folder(scenario: Any) -> Path:
    return Path(scenario.model.checkpoint)


def test_member_zero_is_the_recipes_own_world_model(trained: Any) -> None:
    """Members are added beside the recipe: its policy, world model, calibration and data
    are byte for byte the one-model checkpoint's."""
    one, three = _folder(trained[1]), _folder(trained[3])
    for name in ("policy.pt", "world_model.pt", "calibration.json", "demonstrations.parquet"):
        assert (one / name).read_bytes() == (three / name).read_bytes(), name
    assert not (one / ENSEMBLE_FILE).exists()
    stored = json.loads((three / ENSEMBLE_FILE).read_text())
    assert stored["members"] == [member_file(i) for i in range(3)]
    members = [load_mlp(three / name) for name in stored["members"]]
    probe = np.random.default_rng(0).normal(size=(4, members[0].spec.inputs))
    outputs = [m(probe) for m in members]
    assert not np.allclose(outputs[0], outputs[1])  # own seed, own scenes
    scale = np.asarray(stored["spread_scale"])
    assert scale.shape == (members[0].spec.outputs,) and np.all(np.isfinite(scale) & (scale > 0))


def test_the_ensemble_steps_as_its_members_mean(trained: Any) -> None:
    task = make_task("stack_blocks")
    try:
        policy, model = load_learned(_folder(trained[3]), task)
        assert isinstance(model, EnsembleWorldModel) and len(model.members) == 3
        _, single = load_learned(_folder(trained[1]), task)
        assert isinstance(single, LearnedWorldModel)
        states = np.random.default_rng(1).normal(size=(5, task.d_s))
        actions = policy.act(states)
        alone = [LearnedWorldModel(m).step(states, actions) for m in model.members]
        np.testing.assert_allclose(model.step(states, actions), np.mean(alone, axis=0))
    finally:
        task.close()


def test_a_replys_spread_is_the_members_calibrated_disagreement_along_the_rollout(
    trained: Any,
) -> None:
    """σ_j = √(Σ W a² v_j), v the members' variance on their own trajectories through the
    rollout's actions (recomputed here member by member), 0 at the observation itself,
    extended past the chunk to the ``spread_steps`` asked."""
    task = make_task("stack_blocks")
    world = World(task, control_dt_s=0.02, physics_substeps=5)
    try:
        policy, model = load_learned(_folder(trained[3]), task)
        assert isinstance(model, EnsembleWorldModel)
        observation = world.state()
        weights = np.linspace(0.5, 2.0, task.d_s)
        request = Request(1, 0, observation, 3, False, from_rest=True, spread_steps=8)
        parts = task.components()
        hold = SafeStop("zero_velocity", joint_vel=parts["joint_vel"],
                        gripper_cmd=parts["gripper_cmd"], dt_s=0.02, accel_rad_s2=[1.0] * 7,
                        jerk_rad_s3=[1.0] * 7)  # fmt: skip
        states, actions, spread = rollout_steps(
            policy, model, hold, request, predict_last=True, weights=weights
        )
        assert states.shape[0] == 4 and actions.shape[0] == 3 and spread is not None
        assert spread.shape == (8,) and spread[0] == 0.0 and np.all(spread[1:] > 0)
        # The same rollout by hand: the mean's actions, then each member on its own.
        mean, taken = observation, []
        for _ in range(7):
            action = policy.act(mean[None, :])[0]
            taken.append(action)
            mean = model.step(mean[None, :], action[None, :])[0]
        trajectories = []
        for member in model.members:
            s, path = observation, [observation]
            for action in taken:
                s = LearnedWorldModel(member).step(s[None, :], action[None, :])[0]
                path.append(s)
            trajectories.append(path)
        variance = np.var(np.asarray(trajectories), axis=0, ddof=1)
        expected = np.sqrt((weights * model.scale**2 * variance).sum(axis=1))
        np.testing.assert_allclose(spread, expected, rtol=1e-9, atol=1e-12)
        query = SpreadQuery(observation, np.asarray(taken), [0, 2], weights)
        np.testing.assert_allclose(
            model.rollout_spread(query), expected[[0, 2]], rtol=1e-9, atol=1e-12
        )
    finally:
        world.close()
        task.close()


def _untrained(d_s: int, d_a: int) -> NormalisedMLP:
    """A small network with torch's initial weights: a member of known arithmetic."""
    spec = NetSpec(d_s + d_a, d_s, 8, 1)
    ones = np.ones(spec.inputs)
    return NormalisedMLP(spec, build_net(spec), Normaliser(0 * ones, ones, np.zeros(d_s),
                                                           np.ones(d_s)))  # fmt: skip


def test_identical_members_predict_no_error() -> None:
    d_s, d_a = 6, 2
    member = _untrained(d_s, d_a)
    model = EnsembleWorldModel([member] * 3)
    query = SpreadQuery(np.zeros(d_s), np.ones((4, d_a)), [0, 1, 4], np.ones(d_s))
    np.testing.assert_array_equal(model.rollout_spread(query), np.zeros(3))
    with pytest.raises(ValueError, match="at least 2 members"):
        EnsembleWorldModel([member])


def test_the_scale_matches_the_realised_error_to_the_members_variance() -> None:
    rng = np.random.default_rng(2)
    variance = rng.uniform(0.5, 1.5, (10, 50, 3))
    variance[..., 2] = 0.0  # a component the members never disagree on
    true_scale = np.array([2.0, 0.5, 1.0])
    error = rng.standard_normal((10, 50, 3)) * np.sqrt(variance) * true_scale
    scale = calibrate(Windows(error, variance, np.zeros(50, dtype=bool)))
    np.testing.assert_allclose(scale[:2], true_scale[:2], rtol=0.1)
    assert scale[2] == 1.0


def test_the_card_reads_a_spread_that_ranks_the_error_as_perfect() -> None:
    """A spread that is the error's own size ranks it perfectly (Spearman 1) and the
    q-bound covers it; a constant spread ranks nothing (no correlation reported)."""
    d = 3
    model = EnsembleWorldModel([_untrained(d, d)] * 2)
    size = np.linspace(0.1, 5.0, 40)[None, :, None] * np.ones((10, 1, d))
    found = Windows(error=0.5 * np.sqrt(size), variance=size, contact=np.arange(40) % 2 == 0)
    result = measure(found, model, np.ones(d), factor=1.0)
    assert result["spearman_pooled"] == pytest.approx(1.0)
    assert result["spearman_near_contact_per_step"] == [pytest.approx(1.0)] * 10
    assert result["coverage_per_step"] == [1.0] * 10
    flat = Windows(found.error, np.ones_like(size), found.contact)
    assert measure(flat, model, np.ones(d), factor=1.0)["spearman_per_step"] == [None] * 10


def test_the_card_measures_the_spread_against_the_error(trained: Any) -> None:
    card = json.loads((_folder(trained[3]) / CARD_FILE).read_text())
    ensemble = card["ensemble"]
    assert ensemble["members"] == 3 and ensemble["member_seeds"] == [5, 1005, 2005]
    spread = ensemble["spread"]
    assert spread["horizon"] == list(range(1, 11)) and spread["starts"] > 0
    assert all(-1.0 <= r <= 1.0 for r in spread["spearman_per_step"] if r is not None)
    assert all(0.0 <= c <= 1.0 for c in spread["coverage_per_step"])
    assert ensemble["open_loop"]["horizon"] == list(range(1, 11))
    assert "ensemble" not in json.loads((_folder(trained[1]) / CARD_FILE).read_text())


def test_spo_uncertain_on_an_ensemble_is_deterministic_and_reads_its_spread(
    trained: Any, tmp_path: Path
) -> None:
    outputs = []
    for name in ("a", "b"):
        summary = run_scenario(trained[3], tmp_path / name, jobs=1, report=False)
        assert summary.failures == []
        outputs.append((tmp_path / name / "ticks.parquet").read_bytes())
    assert outputs[0] == outputs[1]
    table = pq.read_table(tmp_path / "a" / "episodes.parquet").to_pylist()
    rows = {r["strategy"]: r for r in table}
    # Every reply is a 32-byte header and K (state, action) pairs of float32; each of
    # spo_uncertain's also carries its K_max = 10 spreads (40 bytes). A request still at
    # the cloud when the episode ends has no reply.
    pair = 4 * (46 + 8)
    for name, reply in (("spo", 32), ("spo_uncertain", 32 + 40)):
        row = rows[name]
        assert row["pred_lost"] == 0 and row["pred_generated"] > 0
        replies, rest = divmod(row["bytes_down"] - pair * row["pred_generated"], reply)
        assert rest == 0 and row["requests"] - 1 <= replies <= row["requests"], name


def test_an_ensemble_of_fewer_than_one_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="ensemble"):
        parse_scenario(_document("ck", 0), source="<test>", base_dir=tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "spo_des.cli", "train", "--task", "stack_blocks", "--ensemble",
         "0", "--out", str(tmp_path / "never")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2 and "--ensemble: expected 1 or more, got 0" in done.stderr
    assert not (tmp_path / "never").exists()


def test_members_fit_over_worker_processes_are_the_members_fit_in_one(trained: Any) -> None:
    """Each member's fit is seeded and single-threaded: two worker processes give the
    very weights one process gives."""
    import torch

    from spo_des.core.storage import read_table
    from spo_des.models.training.demonstrations import demonstrations_path, from_table
    from spo_des.models.training.ensemble import EnsembleConfig, train_members
    from spo_des.models.training.fit import TrainConfig, split_by_episode
    from spo_des.models.training.multistep import MultiStepConfig

    data = from_table(read_table(demonstrations_path(_folder(trained[1]))))
    _, validation = split_by_episode(data.episode, 0.4, 0)
    small = TrainConfig(seed=3, hidden_units=16, max_epochs=2, batch_size=64)
    unrolled = MultiStepConfig(max_epochs=1, windows_per_epoch=64, validation_windows=32)
    weights = np.ones(data.state.shape[1])
    found = [
        train_members(
            data, validation, weights, small, unrolled, EnsembleConfig(members=3), jobs=jobs
        )
        for jobs in (1, 2)
    ]
    for one, two in zip(*found, strict=True):
        assert (one.seed, one.train_scenes) == (two.seed, two.train_scenes)
        for key, tensor in one.model.net.state_dict().items():
            assert torch.equal(tensor, two.model.net.state_dict()[key]), key


def test_a_chunk_from_a_hold_is_spread_in_the_rows_its_checks_use() -> None:
    """The verifier checks entry j of a chunk that began with SafeStop with the tube's
    ``after_hold[j]`` (the last row past its end), any other chunk with the nominal W:
    the spread of each state is given in the units of its own check."""
    from spo_des.sim.cloud import _check_weights
    from spo_des.sim.verifier import TubeWeights, Verifier

    d = 4
    tube = TubeWeights(np.ones(d), np.array([np.full(d, 2.0), np.full(d, 3.0)]))
    verifier = Verifier(tube, 1.0, {"all": slice(0, d)})
    held = Request(1, 0, np.zeros(d), 3, True, spread_steps=4)
    rows = _check_weights(tube, held, d)
    for j in range(4):
        np.testing.assert_array_equal(rows[j], verifier.weights_at(j))
    moving = Request(2, 0, np.zeros(d), 3, False, spread_steps=4)
    np.testing.assert_array_equal(_check_weights(tube, moving, d), np.ones((4, d)))
    np.testing.assert_array_equal(_check_weights(None, moving, d), np.ones((4, d)))


def test_the_world_model_ablation_reads_a_checkpoint_and_measures_each_change(
    trained: Any, tmp_path: Path
) -> None:
    """``python -m spo_des.tools.world_model_ablation``: on the card's own starts, a
    contact-weighted fine-tune and an added ensemble (saved, it loads as one)."""
    from spo_des.tools.world_model_ablation import main as ablation

    folder = _folder(trained[1])
    card = json.loads((folder / CARD_FILE).read_text())
    assert ablation([str(folder), "--variant", "contact", "--out", str(tmp_path / "c.json")]) == 0
    contact = json.loads((tmp_path / "c.json").read_text())
    assert len(contact["inside_tube_share"]) == 10 and 0 < contact["contact_window_share"] <= 1
    assert contact["checkpoint_inside_tube_share"] == card["open_loop"]["inside_tube_share"]
    saved = tmp_path / "with_ensemble"
    argv = [str(folder), "--variant", "ensemble", "--members", "3", "--jobs", "1",
            "--save", str(saved), "--out", str(tmp_path / "e.json")]  # fmt: skip
    assert ablation(argv) == 0
    found = json.loads((tmp_path / "e.json").read_text())
    # The same members and calibration as the card of the 3-member checkpoint trained
    # by the recipe from the same seed: the same spread, measured on the same starts.
    trained_card = json.loads((_folder(trained[3]) / CARD_FILE).read_text())
    assert found["spread"] == trained_card["ensemble"]["spread"]
    task = make_task("stack_blocks")
    try:
        _, model = load_learned(saved, task)
        assert isinstance(model, EnsembleWorldModel) and len(model.members) == 3
    finally:
        task.close()
