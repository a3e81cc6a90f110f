"""A hold holds position (design.md §3.7): a held arm stays where the hold began, in
every task, with an object grasped or not; the velocity motors it replaces let it creep."""

from __future__ import annotations

import numpy as np
import pytest

from spo_des.robot import World, hold_action, make_task

#: Joint drift over 100 held ticks after settling (the issue's bound; measured ≤ 2e-9 rad).
DRIFT_RAD = 1e-6


def _grasping(name: str) -> World:
    """A world of ``name`` run by its expert until the first object is grasped and lifted."""
    world = World(make_task(name), control_dt_s=0.02, physics_substeps=5)
    world.reset(np.random.default_rng(0))
    task = world.task
    for _ in range(3000):
        state = world.state()
        world.apply(task.expert(state[None])[0])
        world.step()
        if world.evaluate()[1] >= 1:
            break
    assert world.evaluate()[1] >= 1, "the expert grasps within 60 s"
    return world


def _hold(world: World, ticks: int) -> None:
    for _ in range(ticks):
        world.apply(hold_action(world.task, world.state()))
        world.step()


@pytest.mark.parametrize(
    "name", ["stack_blocks", "insert_onto_square_peg", "put_groceries_in_cupboard"]
)
def test_a_held_grasp_stays_within_the_bound_over_100_ticks(name: str) -> None:
    world = _grasping(name)
    components = world.task.components()
    _hold(world, 10)  # settling: the hold began while the arm moved
    before = world.state()
    _hold(world, 100)
    after = world.state()
    for part in ("joint_pos", "ee_pose"):
        assert np.abs(after[components[part]] - before[components[part]]).max() < DRIFT_RAD
    world.close()


def test_a_hold_begun_in_motion_stops_near_where_it_began() -> None:
    """The arm overshoots the pose where the hold began and is brought back: within
    1e-5 rad of it (measured 2.5e-6, the servo's offset against gravity), at rest."""
    world = _grasping("stack_blocks")
    components = world.task.components()
    start = world.state()[components["joint_pos"]]
    assert np.abs(world.state()[components["joint_vel"]]).max() > 0.05  # carrying the block
    _hold(world, 20)
    state = world.state()
    assert np.abs(state[components["joint_pos"]] - start).max() < 1e-5
    assert np.abs(state[components["joint_vel"]]).max() < 1e-6
    world.close()


def test_a_push_on_a_held_arm_is_fought_back() -> None:
    world = World(make_task("stack_blocks"), control_dt_s=0.02, physics_substeps=5)
    world.reset(np.random.default_rng(0))
    joints = world.task.components()["joint_pos"]
    _hold(world, 10)
    start = world.state()[joints]
    world.push("arm", (0.5, 0.0, 0.0))  # 0.5 N·s on the end-effector: about 0.5 m/s
    _hold(world, 1)
    displaced = np.abs(world.state()[joints] - start).max()
    _hold(world, 30)
    assert displaced > 1e-3
    assert np.abs(world.state()[joints] - start).max() < 1e-6
    world.close()
