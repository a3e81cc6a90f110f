"""PutGroceriesInCupboard: the expert's last item and first item at zero delay; success test."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spo_des.robot import World, make_task, panda
from spo_des.robot.tasks import PutGroceriesInCupboard
from spo_des.robot.tasks.put_groceries_in_cupboard_scene import GROCERIES


@pytest.fixture(scope="module")
def task() -> Iterator[PutGroceriesInCupboard]:
    t = make_task("put_groceries_in_cupboard")
    assert isinstance(t, PutGroceriesInCupboard)
    yield t
    t.close()


@pytest.fixture(scope="module")
def world(task: PutGroceriesInCupboard) -> Iterator[World]:
    w = World(task, control_dt_s=0.02, physics_substeps=5)
    yield w
    w.close()


def _shelved(task: PutGroceriesInCupboard, state: np.ndarray, count: int) -> np.ndarray:
    """``state`` with the first ``count`` items standing in their slots, at rest."""
    comps = task.components()
    out = state.copy()
    cup = state[comps["cupboard.pose"]]
    slots = [item.slot for item in task.item_constants()]
    for item, slot in list(zip(GROCERIES, slots, strict=True))[:count]:
        z = task.cupboard_geometry.shelf_top_m + item.half_extents_m[2]
        out[comps[f"{item.name}.pose"]] = [cup[0] + slot[0], cup[1] + slot[1], z, 0, 0, 0, 1]
        out[comps[f"{item.name}.vel"]] = 0.0
    return out


def _run(world: World, until: int, cap: int) -> tuple[bool, int, int]:
    """Expert in the loop until ``until`` items are inside (or success); (success, done, ticks)."""
    success, done = world.evaluate()
    for tick in range(1, cap + 1):
        world.apply(world.task.expert(world.state()[None, :])[0])
        world.step()
        success, done = world.evaluate()
        if success or done >= until:
            return success, done, tick
    return success, done, cap


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_shelves_the_last_item(
    world: World, task: PutGroceriesInCupboard, seed: int
) -> None:
    world.reset(np.random.default_rng(seed))
    world.set_state(_shelved(task, world.state(), 6))
    assert world.evaluate() == (False, 6)
    success, done, ticks = _run(world, until=8, cap=450)
    assert (success, done) == (True, 7)
    assert ticks < 400


def test_expert_shelves_a_can(world: World, task: PutGroceriesInCupboard) -> None:
    world.reset(np.random.default_rng(3))
    world.set_state(_shelved(task, world.state(), 3))
    assert GROCERIES[3].shape == "can"
    success, done, ticks = _run(world, until=4, cap=450)
    assert (success, done) == (False, 4)
    assert ticks < 400


def test_expert_reaches_the_first_subgoal_from_a_reset(world: World) -> None:
    world.reset(np.random.default_rng(5))
    assert world.evaluate() == (False, 0)
    success, done, ticks = _run(world, until=1, cap=450)
    assert (success, done) == (False, 1)
    assert ticks < 400


def test_success_detector(world: World, task: PutGroceriesInCupboard) -> None:
    world.reset(np.random.default_rng(4))
    all_in = _shelved(task, world.state(), 7)
    world.set_state(all_in)
    assert world.evaluate() == (True, 7)
    # The sugar (last item) just in front of the cupboard instead: six inside.
    comps = task.components()
    beside = all_in.copy()
    beside[comps["sugar.pose"].start] -= 0.08
    assert task.evaluate(beside) == (False, 6)
    # All inside but the gripper still commanded closed: not released.
    closed = all_in.copy()
    closed[comps["gripper_cmd"]] = -1.0
    assert task.evaluate(closed) == (False, 7)


def test_items_stand_in_a_shuffled_row_with_gaps(
    world: World, task: PutGroceriesInCupboard
) -> None:
    orders = set()
    for seed in range(6):
        world.reset(np.random.default_rng(seed))
        ys = np.array([pose[1] for pose in task.item_poses(task.row(world.state()))])
        orders.add(tuple(np.argsort(ys)))
        assert np.all(np.abs(ys) < task.row_half_length_m)
    assert len(orders) == 6


def test_policy_features_follow_the_experts_current_item(task: PutGroceriesInCupboard) -> None:
    """On constructed states: the crackers and the jello shelved, the ee over the soup or
    holding the soup; the features are the current item's (the expert's), exactly."""
    comps = task.components()
    state = np.zeros(task.d_s)
    cup = [0.56, 0.01, 0.0, 0.0, 0.0, 0.0, 1.0]
    state[comps["cupboard.pose"]] = cup
    for k, item in enumerate(GROCERIES):  # a row along y, all upright at yaw 0
        y = -0.3 + 0.1 * k
        state[comps[f"{item.name}.pose"]] = [0.4, y, item.half_extents_m[2], 0, 0, 0, 1]
    state = _shelved(task, state, 3)  # crackers and both jellos inside
    soup = task.item_constants()[3]
    soup_pose = state[comps["soup.pose"]].copy()
    state[comps["ee_pose"]] = [0.41, 0.02, 0.3, 0.0, 0.0, 0.0, 1.0]  # yaw 0
    state[comps["fingers"]] = [0.04, 0.04]
    state[comps["gripper_cmd"]] = 1.0
    features = task.policy_features(state[None, :])[0]
    assert features.shape == (task.n_policy_features,)
    grasp_z = soup_pose[2] - soup.half_h + soup.grasp
    assert features[:3] == pytest.approx([soup_pose[0] - 0.41, soup_pose[1] - 0.02, grasp_z - 0.3])
    slot = [cup[0] + soup.slot[0], cup[1] + soup.slot[1]]
    shelf = task.cupboard_geometry.shelf_top_m
    to_slot = [slot[0] - soup_pose[0], slot[1] - soup_pose[1], shelf + soup.half_h - soup_pose[2]]
    assert features[3:6] == pytest.approx(to_slot)
    # A can at yaw 0 is grasped at heading π/2: the error is π/2 folded, −π/2.
    assert features[6:9] == pytest.approx([-np.pi / 2, 0.0, -1.0], abs=1e-12)
    assert features[9:11] == pytest.approx([soup_pose[0] - cup[0], 0.0])
    assert features[11:] == pytest.approx([0, 0, 0, 1, 0, 0, 0, 0, 0])
    # The ee closed on the soup, centred on it: the soup is held, the carry heading's error.
    held = state.copy()
    held[comps["ee_pose"]] = [*soup_pose[:2], soup_pose[2] + 0.01, 0.0, 0.0, 0.0, 1.0]
    gap = 2 * soup.half_w + 0.001
    held[comps["fingers"]] = [(gap + panda.PAD_GAP_OFFSET_M) / 2] * 2
    held[comps["gripper_cmd"]] = -1.0
    assert task.held(task.row(held))[3]
    features = task.policy_features(held[None, :])[0]
    assert features[:3] == pytest.approx([0.0, 0.0, soup.grasp - soup.half_h - 0.01])
    assert features[6] == pytest.approx(-np.pi / 2)  # carry heading π/2, ee yaw 0
    assert features[11:] == pytest.approx([0, 0, 0, 1, 0, 0, 0, 1, 0])
    # Every item shelved: done, no current item.
    done = _shelved(task, state, 7)
    assert task.policy_features(done[None, :])[0][11:] == pytest.approx([0] * 8 + [1])
