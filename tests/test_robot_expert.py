"""The StackBlocks expert: a pure function of the state that solves the task at zero delay."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spo_des.robot import World, make_task
from spo_des.robot.task import Task

CAP_TICKS = 400


@pytest.fixture(scope="module")
def task() -> Iterator[Task]:
    t = make_task("stack_blocks")
    yield t
    t.close()


@pytest.fixture(scope="module")
def world(task: Task) -> Iterator[World]:
    w = World(task, control_dt_s=0.02, physics_substeps=5)
    yield w
    w.close()


def _run(world: World, seed: int) -> tuple[bool, int, list[int]]:
    world.reset(np.random.default_rng(seed))
    stages: list[int] = []
    for tick in range(1, CAP_TICKS + 1):
        world.apply(world.task.expert(world.state()[None, :])[0])
        world.step()
        success, done = world.evaluate()
        stages.append(done)
        if success:
            return True, tick, stages
    return False, CAP_TICKS, stages


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_stacks_the_block(world: World, seed: int) -> None:
    success, ticks, stages = _run(world, seed)
    assert success
    assert ticks < 320
    # Sub-goals are reached in order: grasped, placed, released.
    firsts = [stages.index(k) for k in (1, 2, 3)]
    assert firsts == sorted(firsts)


def test_expert_is_pure_and_batched(world: World, task: Task) -> None:
    world.reset(np.random.default_rng(5))
    states = []
    for _ in range(3):
        s = world.state()
        states.append(s)
        world.apply(task.expert(s[None, :])[0])
        for _ in range(40):
            world.step()
    batch = np.asarray(states)
    together = task.expert(batch)
    one_by_one = np.vstack([task.expert(s[None, :]) for s in states[::-1]])[::-1]
    assert together.shape == (3, 8)
    assert np.array_equal(together, one_by_one)
    assert np.array_equal(task.expert(batch), together)
