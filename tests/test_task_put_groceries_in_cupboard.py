"""PutGroceriesInCupboard: the expert's last item and first item at zero delay; success test."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spo_des.robot import World, make_task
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
