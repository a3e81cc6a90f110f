"""The PyBullet world: state round trip, seeded resets, stepping, pushes, success test."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spo_des.robot import Dynamics, World, hold_action, make_task, panda
from spo_des.robot.task import Task

DT_S = 0.02
SUBSTEPS = 5


@pytest.fixture(scope="module")
def task() -> Task:
    return make_task("stack_blocks")


@pytest.fixture(scope="module")
def world(task: Task) -> Iterator[World]:
    w = World(task, control_dt_s=DT_S, physics_substeps=SUBSTEPS)
    yield w
    w.close()


def _seeded(world: World, seed: int) -> np.ndarray:
    world.reset(np.random.default_rng(seed))
    return world.state()


def test_layout_names_every_scalar(task: Task) -> None:
    comps = task.components()
    assert task.d_s == 46
    assert task.d_a == 8
    assert len(task.state_names()) == 46
    assert comps["joint_pos"] == slice(0, 7)
    assert comps["gripper_cmd"] == slice(25, 26)
    assert comps["block.vel"] == slice(33, 39)
    assert comps["base.pose"] == slice(39, 46)
    assert task.state_names()[comps["block.pose"]][0] == "block.x"


def test_same_seed_same_scene_exactly(world: World) -> None:
    a = _seeded(world, 7)
    for _ in range(3):
        world.step()
    b = _seeded(world, 7)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _seeded(world, 8))


def test_scene_respects_spacing(world: World, task: Task) -> None:
    comps = task.components()
    for seed in range(10):
        s = _seeded(world, seed)
        gap = np.linalg.norm(s[comps["block.pose"]][:2] - s[comps["base.pose"]][:2])
        assert gap >= task.min_spacing_m  # type: ignore[attr-defined]


def test_set_state_round_trip(world: World) -> None:
    _seeded(world, 3)
    for _ in range(20):
        world.apply(np.array([0.3, -0.2, 0.1, 0.4, 0.0, -0.3, 0.5, -1.0]))
        world.step()
    moving = world.state()
    _seeded(world, 11)
    world.set_state(moving)
    assert np.max(np.abs(world.state() - moving)) < 1e-9


def test_step_makes_exactly_the_substeps(world: World, task: Task) -> None:
    comps = task.components()
    state = _seeded(world, 0)
    state[comps["block.pose"].start + 2] = 0.5  # free fall, no contact
    world.set_state(state)
    before = world.physics_steps
    world.step()
    assert world.physics_steps - before == SUBSTEPS
    # Semi-implicit Euler: each substep adds g·dt to the falling block's speed.
    vz = world.state()[comps["block.vel"].start + 2]
    assert vz == pytest.approx(-9.81 * DT_S, abs=1e-9)


def test_hold_action_keeps_gripper_command(world: World, task: Task) -> None:
    state = _seeded(world, 0)
    world.apply(np.array([0.1] * 7 + [-1.0]))
    world.step()
    closed = world.state()
    assert hold_action(task, closed).tolist() == [0.0] * 7 + [-1.0]
    assert hold_action(task, state).tolist() == [0.0] * 7 + [1.0]


def test_push_changes_block_velocity_by_impulse_over_mass(task: Task) -> None:
    for mass_scale in (1.0, 2.0):
        w = World(
            task,
            control_dt_s=DT_S,
            physics_substeps=SUBSTEPS,
            dynamics=Dynamics(mass_scale=mass_scale),
        )
        w.reset(np.random.default_rng(0))
        w.push("block", [0.02, -0.01, 0.0])
        vel = w.state()[task.components()["block.vel"]]
        w.close()
        mass = task.block_mass_kg * mass_scale  # type: ignore[attr-defined]
        assert vel[:3] == pytest.approx([0.02 / mass, -0.01 / mass, 0.0], abs=1e-12)


def test_push_on_arm_moves_the_end_effector(world: World, task: Task) -> None:
    before = _seeded(world, 0)
    world.push("arm", [0.0, 0.101, 0.0])
    after = world.state()
    comps = task.components()
    q = np.concatenate([before[comps["joint_pos"]], before[comps["fingers"]]])
    jac = panda.jacobian(world.client, world.robot, q)[:3]
    ee_vel = jac @ (after[comps["joint_vel"]] - before[comps["joint_vel"]])
    assert ee_vel == pytest.approx([0.0, 0.1, 0.0], abs=1e-6)
    with pytest.raises(ValueError, match="push target 'base'"):
        world.push("base", [0.1, 0.0, 0.0])


def _block_at(task: Task, state: np.ndarray, dx: float) -> np.ndarray:
    comps = task.components()
    out = state.copy()
    base = state[comps["base.pose"]]
    half = task.block_size_m / 2  # type: ignore[attr-defined]
    top = task.base_top_m if dx == 0.0 else 0.0  # type: ignore[attr-defined]
    out[comps["block.pose"]] = [base[0] + dx, base[1], top + half, *base[3:]]
    out[comps["block.vel"]] = 0.0
    return out


def test_success_detector(world: World, task: Task) -> None:
    state = _seeded(world, 4)
    on_base = _block_at(task, state, 0.0)
    world.set_state(on_base)
    assert world.evaluate() == (True, 3)
    beside = _block_at(task, state, 0.1)
    world.set_state(beside)
    assert world.evaluate() == (False, 0)
    gripper = task.components()["gripper_cmd"].start
    on_base[gripper] = -1.0  # still commanded closed: placed, not released
    assert task.evaluate(on_base) == (False, 2)


def test_make_task_rejects_unknown_name() -> None:
    with pytest.raises(KeyError, match="unknown task 'nope'"):
        make_task("nope")


def test_the_robot_touches_an_object_only_when_its_fingers_close_on_it(world: World) -> None:
    """``touches_object``: no contact with the block in a fresh scene; set between the open
    fingers and gripped, it is touched."""
    state = _seeded(world, 0)
    assert not world.touches_object()
    parts = world.task.components()
    block = state[parts["block.pose"]].copy()
    block[:3] = state[parts["ee_pose"]][:3]  # the block between the open fingers
    placed = state.copy()
    placed[parts["block.pose"]] = block
    world.set_state(placed)
    close = np.zeros(8)
    close[7] = panda.GRIPPER_CLOSED
    touched = []
    for _ in range(15):
        world.apply(close)
        world.step()
        touched.append(world.touches_object())
    assert not touched[0] and touched[-1]
