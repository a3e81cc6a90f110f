"""The training recipe on small real data: DAgger relabelling, the unrolled loss, determinism."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch

from spo_des.models.runtime.learned import (
    LearnedPolicy,
    LearnedWorldModel,
    PolicyView,
    decode_command,
    encode_command,
)
from spo_des.models.runtime.mlp import NetSpec, NormalisedMLP, Normaliser, build_net
from spo_des.models.training.chunk_dagger import (
    ChunkDaggerConfig,
    ChunkDaggerRun,
    predicted_states,
    train_on_chunks,
)
from spo_des.models.training.dagger import DaggerConfig, run_round
from spo_des.models.training.demonstrations import CollectConfig, collect, from_table
from spo_des.models.training.fit import TrainConfig, fit, split_by_episode
from spo_des.models.training.multistep import (
    MultiStepConfig,
    TorchStep,
    fit_multistep,
    gather_windows,
    multistep_loss,
    window_starts,
)
from spo_des.models.training.pipeline import TaskSizes, TrainRequest, task_sizes
from spo_des.models.training.recipe import expert_targets, policy_of, policy_targets, train_policy
from spo_des.robot import World, make_task

COLLECT = CollectConfig(task="stack_blocks", episodes=4, seed=11, max_ticks=60)
SMALL = TrainConfig(
    seed=2, hidden_units=32, max_epochs=6, batch_size=32, learning_rate=3e-3, patience=3
)


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    task = make_task("stack_blocks")
    world = World(task, control_dt_s=0.02, physics_substeps=5)
    yield world
    world.close()
    task.close()


@pytest.fixture(scope="module")
def table() -> pa.Table:
    return collect(COLLECT)


def test_a_round_labels_learner_visited_states_with_the_expert(
    world: World, table: pa.Table
) -> None:
    demos = from_table(table)
    train, validation = split_by_episode(demos.episode, 0.25, 0)
    poor = LearnedPolicy(fit(demos.state, demos.label, train, validation, SMALL).model)
    learner = run_round(world, poor, COLLECT, round_index=1, beta=0.0, episodes=2)
    expert = run_round(world, poor, COLLECT, round_index=1, beta=1.0, episodes=2)
    task = world.task
    for ours, theirs in zip(learner, expert, strict=True):
        states = np.asarray(ours["state"])
        # Every label is the expert's answer at the state the learner reached.
        assert np.array_equal(np.asarray(ours["label"]), task.expert(states))
        moving = ~np.asarray(ours["hold"])
        executed = np.asarray(ours["action"])[moving]
        # One state at a time, as it ran (a batched float32 product rounds differently).
        assert np.array_equal(executed, np.array([poor.act(s[None])[0] for s in states[moving]]))
        # Same scene, same hold draws: the expert alone visits other states after tick 0.
        assert np.array_equal(states[0], np.asarray(theirs["state"])[0])
        visited = np.asarray(theirs["state"])
        gaps = np.linalg.norm(states[10:, None, :7] - visited[None, :, :7], axis=2).min(axis=1)
        assert gaps.min() > 1e-3  # joint-space distance to anything the expert visited


def _tiny_step() -> TorchStep:
    """d_s = 1, d_a = 1, one hidden ReLU unit; every weight and statistic chosen by hand."""
    spec = NetSpec(inputs=2, outputs=1, hidden_units=1, hidden_layers=1)
    net = build_net(spec)
    with torch.no_grad():
        net[0].weight.copy_(torch.tensor([[1.0, 2.0]]))
        net[0].bias.copy_(torch.tensor([0.5]))
        net[2].weight.copy_(torch.tensor([[0.5]]))
        net[2].bias.copy_(torch.tensor([-0.25]))
    norm = Normaliser(
        in_mean=np.array([1.0, 0.0]),
        in_std=np.array([2.0, 1.0]),
        out_mean=np.array([0.1]),
        out_scale=np.array([0.2]),
    )
    return TorchStep(NormalisedMLP(spec, net, norm))


def test_the_unrolled_loss_equals_a_hand_computed_value() -> None:
    step = _tiny_step()
    states = torch.tensor([[[3.0], [3.3], [3.5]]], dtype=torch.float64)
    actions = torch.tensor([[[0.5], [-1.0]]], dtype=torch.float64)
    weights = torch.tensor([4.0], dtype=torch.float64)
    # Step 1: x = ((3-1)/2, 0.5) = (1, 0.5); hidden relu(1 + 1 + 0.5) = 2.5;
    # z = 0.5·2.5 − 0.25 = 1.0; ŝ1 = 3 + 1.0·0.2 + 0.1 = 3.3 (error 0).
    # Step 2: x = (1.15, −1); hidden relu(1.15 − 2 + 0.5) = 0; z = −0.25;
    # ŝ2 = 3.3 − 0.05 + 0.1 = 3.35; error −0.15, weighted 4·0.0225 = 0.09.
    expected = (np.log1p(0.0) + np.log1p(4.0 * 0.15**2)) / 2
    loss = multistep_loss(step, states, actions, weights)
    assert float(loss.detach()) == pytest.approx(expected, abs=1e-6)


def _world_fits(table: pa.Table) -> tuple[np.ndarray, list[float]]:
    """One-step then unrolled fits; their k = 10 error on two unseen episodes."""
    demos = from_table(table)
    test = demos.episode >= 4
    validation = demos.episode == 3
    train = ~test & ~validation
    config = replace(SMALL, hidden_units=64, max_epochs=30, patience=5)
    inputs = np.concatenate([demos.state, demos.action], axis=1)
    one_step = fit(inputs, demos.next_state - demos.state, train, validation, config).model
    weights = 1.0 / np.maximum(demos.state[train].var(axis=0), 1e-4)
    multi = MultiStepConfig(seed=2, horizon=10, batch_size=32, learning_rate=1e-3,
                            max_epochs=8, patience=4, windows_per_epoch=400)  # fmt: skip
    unrolled = fit_multistep(one_step, demos, train, validation, weights, multi).model
    starts = window_starts(demos, test, 10)
    states, actions = gather_windows(demos, starts, 10)
    w = torch.from_numpy(weights)
    errors = []
    for model in (one_step, unrolled):
        step = TorchStep(model)
        predicted = states[:, 0]
        with torch.no_grad():
            for k in range(10):
                predicted = step(predicted, actions[:, k])
        errors.append(float(((predicted - states[:, 10]) ** 2 * w).sum(dim=1).mean()))
    return unrolled.net.state_dict()["0.weight"].numpy(), errors


def test_unrolled_training_lowers_the_ten_step_error_on_unseen_episodes() -> None:
    table = collect(replace(COLLECT, episodes=6, max_ticks=80))
    weights_a, (one_step, unrolled) = _world_fits(table)
    assert unrolled < 0.8 * one_step
    weights_b, again = _world_fits(table)
    assert np.array_equal(weights_a, weights_b) and again == [one_step, unrolled]


def test_a_seeded_dagger_train_is_bit_identical(world: World, table: pa.Table) -> None:
    dagger = DaggerConfig(betas=(0.5,), episodes_per_round=2, epochs_per_round=2)
    config = replace(SMALL, max_epochs=3)
    collect_config = replace(COLLECT, max_ticks=40)
    first = train_policy(table, world, collect_config, dagger, config)
    second = train_policy(table, world, collect_config, dagger, config)
    assert first.table.equals(second.table)
    a, b = first.fit.model.net.state_dict(), second.fit.model.net.state_dict()
    assert all(torch.equal(a[name], b[name]) for name in a)
    aggregated = from_table(first.table)
    assert np.array_equal(np.unique(aggregated.round), [0, 1])
    assert np.unique(aggregated.episode).size == COLLECT.episodes + 2
    # The new round's rows are labelled by the expert, like the demonstrations.
    task = world.task
    new = aggregated.round == 1
    assert np.array_equal(aggregated.label[new], task.expert(aggregated.state[new]))


def test_policy_features_are_offsets_and_quarter_turn_yaw() -> None:
    task = make_task("insert_onto_square_peg")
    c = task.components()
    state = np.zeros(task.d_s)
    state[c["ee_pose"]] = [0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0]
    half = np.sqrt(0.5)
    state[c["ring.pose"]] = [0.52, 0.07, 0.0125, 0.0, 0.0, half, half]  # yaw 90°
    state[c["target_peg.pose"]] = [0.6, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0]
    features = task.policy_features(state[None, :])[0]
    assert features[:3] == pytest.approx([0.02, -0.03, -0.2875])
    # A quarter turn is no turn at all for a square ring: sin 0, cos 1.
    assert features[3:5] == pytest.approx([0.0, 1.0], abs=1e-12)
    assert features[5:8] == pytest.approx([0.08, -0.07, 0.0375])
    assert features[8:10] == pytest.approx([0.0, 1.0], abs=1e-12)
    task.close()


@pytest.mark.parametrize(
    "name", ["stack_blocks", "insert_onto_square_peg", "put_groceries_in_cupboard"]
)
def test_the_expert_is_its_cartesian_command_through_the_joint_layer(name: str) -> None:
    """``command_action(s, expert_command(s))`` is the expert's action, bit for bit."""
    task = make_task(name)
    world = World(task, control_dt_s=0.02, physics_substeps=5)
    states = []
    world.reset(np.random.default_rng(5))
    for _ in range(30):
        state = world.state()
        states.append(state)
        world.apply(task.expert(state[None, :])[0])
        world.step()
    rows = np.array(states)
    commands = task.expert_command(rows)
    assert commands.shape == (len(rows), 7)
    assert np.all(np.abs(commands[:, 6]) == 1.0)
    assert np.array_equal(task.command_action(rows, commands), task.expert(rows))
    world.close()
    task.close()


def test_a_cartesian_policy_is_trained_on_commands_and_acts_through_the_joint_layer(
    world: World, table: pa.Table
) -> None:
    dagger = DaggerConfig(betas=(0.0,), episodes_per_round=1, epochs_per_round=1)
    config = replace(SMALL, max_epochs=2)
    run = train_policy(table, world, replace(COLLECT, max_ticks=20), dagger, config,
                       head="cartesian")  # fmt: skip
    task = world.task
    assert run.fit.model.spec.outputs == 7
    policy = policy_of(run.fit.model, task, "cartesian", "egocentric")
    states = from_table(run.table).state[:5]
    commands = decode_command(run.fit.model(PolicyView(task, "egocentric")(states)))
    commands[:, 6] = np.where(commands[:, 6] > 0, 1.0, -1.0)
    assert np.array_equal(policy.act(states), task.command_action(states, commands))
    with pytest.raises(ValueError, match="policy head"):
        policy_targets(task, "cartesien", from_table(run.table))


def test_the_egocentric_view_does_not_see_where_the_scene_is_on_the_table() -> None:
    """Moving every body and the gripper by the same (dx, dy) leaves the view unchanged;
    the ``state`` view changes. Lifting the ring changes both."""
    task = make_task("insert_onto_square_peg")
    world = World(task, control_dt_s=0.02, physics_substeps=5)
    world.reset(np.random.default_rng(3))
    state = world.state()
    shifted = state.copy()
    for name, sl in task.components().items():
        if name == "ee_pose" or name.endswith(".pose"):
            shifted[sl.start : sl.start + 2] += [0.07, -0.04]
    ego, full = PolicyView(task, "egocentric"), PolicyView(task, "state")
    assert np.allclose(ego(shifted), ego(state), atol=1e-12)
    assert not np.allclose(full(shifted), full(state))
    lifted = state.copy()
    lifted[task.components()["ring.pose"].start + 2] += 0.01
    assert not np.allclose(ego(lifted), ego(state))
    with pytest.raises(ValueError, match="policy view"):
        PolicyView(task, "allocentric")
    world.close()
    task.close()


def test_a_command_decodes_back_and_an_extreme_output_stays_finite() -> None:
    commands = np.array([[0.2, -0.003, 0.0, 1.5, -0.01, 0.0, -1.0]])
    assert np.allclose(decode_command(encode_command(commands)), commands, rtol=1e-12, atol=0)
    huge = decode_command(np.array([[1e6, -1e6, 0.0, 1e6, 0.0, -1e6, 1.0]]))
    assert np.all(np.isfinite(huge))
    assert np.allclose(np.abs(huge[0, [0, 1, 3, 5]]), [1.0, 1.0, 3.0, 3.0])


def test_a_chunk_round_teaches_the_policy_the_experts_answers_on_predicted_states(
    world: World, table: pa.Table
) -> None:
    """``train_on_chunks`` adds the world model's predicted states, labelled by the expert
    (a pure function of the state), and the fine-tuned policy is closer to the expert on
    them; the round is a pure function of its inputs."""
    task = world.task
    demos = from_table(table)
    train, validation = split_by_episode(demos.episode, 0.25, 0)
    view = PolicyView(task, "egocentric")
    targets = encode_command(task.expert_command(demos.state))
    start = fit(view(demos.state), targets, train, validation, SMALL)
    inputs = np.concatenate([demos.state, demos.action], axis=1)
    model = fit(inputs, demos.next_state - demos.state, train, validation, SMALL).model
    world_model = LearnedWorldModel(model)
    config = ChunkDaggerConfig(rounds=1, starts=10**6, horizon=4, epochs=3, patience=3)

    def run() -> ChunkDaggerRun:
        return train_on_chunks(
            start, world_model, view,
            lambda m: policy_of(m, task, "cartesian", "egocentric"),
            lambda s: expert_targets(task, "cartesian", s),
            demos, targets, validation, config, SMALL,
        )  # fmt: skip

    first, second = run(), run()
    a, b = first.fit.model.net.state_dict(), second.fit.model.net.state_dict()
    assert all(torch.equal(a[name], b[name]) for name in a)
    # Every training row that is not a hold starts a chunk: 3 planned states each.
    starts = demos.state[train & ~demos.hold]
    assert first.rounds[0]["rows"] == 3 * len(starts)
    planned = predicted_states(
        policy_of(start.model, task, "cartesian", "egocentric"), world_model, starts, 4
    )
    assert planned.shape == (3 * len(starts), task.d_s)
    wanted = encode_command(task.expert_command(planned))

    def error(net: NormalisedMLP) -> float:
        return float(np.mean((net(view(planned)) - wanted)[:, :6] ** 2))

    assert error(first.fit.model) < 0.8 * error(start.model)


def test_a_seeded_groceries_dagger_train_is_bit_identical() -> None:
    """The groceries features (the current item's, ``policy_features``) in the recipe:
    the policy reads them, and a seeded train repeats bit for bit."""
    task = make_task("put_groceries_in_cupboard")
    world = World(task, control_dt_s=0.02, physics_substeps=5)
    try:
        collect_config = CollectConfig(task=task.name, episodes=2, seed=3, max_ticks=40)
        table = collect(collect_config)
        dagger = DaggerConfig(betas=(0.5,), episodes_per_round=2, epochs_per_round=2)
        config = replace(SMALL, max_epochs=3)
        first = train_policy(table, world, collect_config, dagger, config)
        second = train_policy(table, world, collect_config, dagger, config)
    finally:
        world.close()
        task.close()
    view = PolicyView(task, "egocentric")
    assert first.fit.model.spec.inputs == view(from_table(table).state[:1]).shape[1]
    assert view.features(from_table(table).state[:1]).shape == (1, task.n_policy_features)
    assert first.table.equals(second.table)
    a, b = first.fit.model.net.state_dict(), second.fit.model.net.state_dict()
    assert all(torch.equal(a[name], b[name]) for name in a)


def test_only_groceries_departs_from_the_recipes_sizes() -> None:
    """insert's and stack's training keep the recipe's sizes (``TrainRequest``'s)."""
    defaults = TrainRequest(task="stack_blocks", out=Path("unused"))
    for name in ("stack_blocks", "insert_onto_square_peg"):
        sizes = task_sizes(name)
        assert sizes == TaskSizes()
        assert (sizes.episodes, sizes.max_ticks, sizes.evaluation_max_ticks) == (
            defaults.episodes, defaults.max_ticks, defaults.evaluation_max_ticks
        )  # fmt: skip
        assert sizes.round_episodes == defaults.dagger.episodes_per_round
        assert sizes.max_epochs == defaults.config.max_epochs
        assert sizes.chunk_starts == defaults.chunk.starts
    groceries = task_sizes("put_groceries_in_cupboard")
    assert groceries.max_ticks >= 2000 and groceries.evaluation_max_ticks == 3000


def test_the_demonstrations_batches_do_not_follow_the_worker_count() -> None:
    """A batch shares one world, and on groceries an episode depends on those before it
    in its world: the split is the data's, the same for 1, 2 or 16 workers (and the one
    2 workers always used), and the table is the same bytes with 1 worker as with 2."""
    from spo_des.models.training import demonstrations

    # groceries' 24 demonstrations: 8 batches of 3, as 2 workers always split them;
    # insert's and stack's 60: batches of 7 (and the last of 4).
    assert demonstrations._batches(24) == [[3 * b, 3 * b + 1, 3 * b + 2] for b in range(8)]
    sixty = demonstrations._batches(60)
    assert [len(b) for b in sixty] == [7] * 8 + [4]
    assert [e for batch in sixty for e in batch] == list(range(60))
    assert demonstrations._batches(2) == [[0], [1]]
    config = replace(COLLECT, episodes=16, max_ticks=30)
    assert collect(config, jobs=1).equals(collect(config, jobs=2))
