"""InsertOntoSquarePeg: the expert inserts at zero delay; the four-sided success test."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spo_des.robot import World, make_task
from spo_des.robot.tasks import InsertOntoSquarePeg

CAP_TICKS = 400


@pytest.fixture(scope="module")
def task() -> Iterator[InsertOntoSquarePeg]:
    t = make_task("insert_onto_square_peg")
    assert isinstance(t, InsertOntoSquarePeg)
    yield t
    t.close()


@pytest.fixture(scope="module")
def world(task: InsertOntoSquarePeg) -> Iterator[World]:
    w = World(task, control_dt_s=0.02, physics_substeps=5)
    yield w
    w.close()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_inserts_the_ring(world: World, seed: int) -> None:
    world.reset(np.random.default_rng(seed))
    stages = []
    for _ in range(CAP_TICKS):
        world.apply(world.task.expert(world.state()[None, :])[0])
        world.step()
        success, done = world.evaluate()
        stages.append(done)
        if success:
            break
    assert success
    assert len(stages) < 330
    firsts = [stages.index(k) for k in (1, 2, 3)]
    assert firsts == sorted(firsts)


def test_target_slot_is_drawn_from_the_seed(world: World, task: InsertOntoSquarePeg) -> None:
    comps = task.components()
    slots = set()
    for seed in range(12):
        world.reset(np.random.default_rng(seed))
        s = world.state()
        base, target = s[comps["peg_base.pose"]], s[comps["target_peg.pose"]]
        yaw = 2 * np.arctan2(base[5], base[6])
        offset = (target[:2] - base[:2]) @ np.array([np.cos(yaw), np.sin(yaw)])
        slots.add(round(float(offset) / task.peg_spacing_m))
    assert slots == {-1, 0, 1}


def _ring_at(
    task: InsertOntoSquarePeg, state: np.ndarray, peg: str, z: float, dx: float = 0.0
) -> np.ndarray:
    comps = task.components()
    out = state.copy()
    pose = state[comps[f"{peg}.pose"]]
    yaw = 2 * np.arctan2(pose[5], pose[6])  # dx is along the peg's own x axis
    out[comps["ring.pose"]] = [pose[0] + dx * np.cos(yaw), pose[1] + dx * np.sin(yaw), z, *pose[3:]]
    out[comps["ring.vel"]] = 0.0
    return out


def test_success_detector(world: World, task: InsertOntoSquarePeg) -> None:
    world.reset(np.random.default_rng(4))
    state = world.state()
    seated = task.peg_base_half_extents_m[2] * 2 + task.ring_height_m / 2
    on_target = _ring_at(task, state, "target_peg", seated)
    world.set_state(on_target)
    assert world.evaluate() == (True, 3)
    # Around a distractor peg, at the same depth: not the goal.
    assert task.evaluate(_ring_at(task, state, "other_peg_1", seated))[0] is False
    # Centred on the target but resting above its top: not inserted.
    above = task.peg_top_m + task.ring_height_m / 2
    assert task.evaluate(_ring_at(task, state, "target_peg", above))[0] is False
    # Just short of the depth, then just past it.
    depth_z = task.peg_top_m - task.insert_depth_m + task.ring_height_m / 2
    assert task.evaluate(_ring_at(task, state, "target_peg", depth_z + 1e-4))[0] is False
    assert task.evaluate(_ring_at(task, state, "target_peg", depth_z - 1e-4))[0] is True
    # Slid along the peg's x by a wall's width: the two sensors on that axis see the
    # hole and the outside instead of the wall; the two on the other axis still see it.
    beside = _ring_at(task, state, "target_peg", seated, dx=task.ring_wall_m)
    assert task.evaluate(beside)[0] is False
    assert task.sensors(task.row(beside)) == [False, False, True, True]
