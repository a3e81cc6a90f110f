"""Quiescent holds (design.md §4.9): a held world at rest is carried over unstepped."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from helpers import unit_tube

from spo_des.robot import World, hold_action, make_task, panda
from spo_des.robot.bullet import pb
from spo_des.robot.task import Task
from spo_des.scenario import QuiescenceConfig, ScenarioError, parse_scenario
from spo_des.study.episode import EpisodeKey, run_episode

SUBSTEPS = 5
REST = QuiescenceConfig(skip_holds=True)


@pytest.fixture(scope="module")
def task() -> Task:
    return make_task("stack_blocks")


@pytest.fixture
def world(task: Task) -> Iterator[World]:
    w = World(task, control_dt_s=0.02, physics_substeps=SUBSTEPS)
    w.reset(np.random.default_rng(3))
    yield w
    w.close()


def _bullet_state(world: World) -> list[float]:
    """Every joint and body as PyBullet holds it now (not the world's kept copy)."""
    cid = world.client
    values = [v for j in pb.getJointStates(world.robot, panda.ALL_JOINTS, physicsClientId=cid)
              for v in j[:2]]  # fmt: skip
    for body in world.objects.values():
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
        lin, ang = pb.getBaseVelocity(body, physicsClientId=cid)
        values += [*pos, *orn, *lin, *ang]
    return values


def _hold_ticks(world: World, ticks: int) -> None:
    for _ in range(ticks):
        world.apply(hold_action(world.task, world.state()))
        world.step()


def test_a_resting_hold_is_skipped_and_leaves_the_state_bit_identical(world: World) -> None:
    _hold_ticks(world, 20)
    before, bullet_before = world.state(), _bullet_state(world)
    hold = hold_action(world.task, before)
    assert [world.hold_at_rest(hold, REST) for _ in range(10)] == [True] * 10
    assert world.physics_skipped == 10 * SUBSTEPS
    assert _bullet_state(world) == bullet_before
    assert world.state().tolist() == before.tolist()


def test_a_stepped_resting_hold_and_a_skipped_one_differ_by_less_than_the_bound(
    world: World,
) -> None:
    """Sleeping a rested world under the position hold (design.md §3.7, §4.9) against
    stepping it for 100 ticks: the joints apart by under 1e-8 rad (measured 6e-11), the
    open fingers by under 1e-7 m (measured 1.8e-8), the resting block by under 1e-4:
    stepped, Bullet's friction turns a box at rest by about 4.5e-7 a tick (measured
    4.5e-5 in its quaternion over the 100)."""
    _hold_ticks(world, 20)
    twin = World(world.task, control_dt_s=0.02, physics_substeps=SUBSTEPS)
    twin.reset(np.random.default_rng(3))
    _hold_ticks(twin, 20)
    assert twin.state().tolist() == world.state().tolist()
    hold = hold_action(world.task, world.state())
    assert all(world.hold_at_rest(hold, REST) for _ in range(100))  # asleep: unchanged
    _hold_ticks(twin, 100)  # awake: stepped
    difference = np.abs(twin.state() - world.state())
    components = world.task.components()
    assert 0.0 < difference[components["joint_pos"]].max() < 1e-8
    assert difference[components["fingers"]].max() < 1e-7
    assert 0.0 < difference[components["block.pose"]].max() < 1e-4
    twin.close()


def test_a_non_hold_action_is_stepped(world: World) -> None:
    _hold_ticks(world, 20)
    move = hold_action(world.task, world.state())
    move[0] = 0.1
    assert not world.hold_at_rest(move, REST)
    close = hold_action(world.task, world.state())
    close[7] = panda.GRIPPER_CLOSED
    assert not world.hold_at_rest(close, REST)
    assert world.physics_skipped == 0


def test_the_world_wakes_after_a_push_or_a_set_state(world: World) -> None:
    _hold_ticks(world, 20)
    hold = hold_action(world.task, world.state())
    world.push("block", (0.0, 0.0, 0.0))  # even a push of nothing wakes it
    assert not world.hold_at_rest(hold, REST)
    _hold_ticks(world, 1)
    assert world.hold_at_rest(hold, REST)
    world.set_state(world.state())
    assert not world.hold_at_rest(hold, REST)


def test_the_first_hold_after_motion_is_stepped(world: World) -> None:
    move = hold_action(world.task, world.state())
    move[:7] = 0.3
    world.apply(move)
    world.step()
    hold = hold_action(world.task, world.state())
    assert not world.hold_at_rest(hold, REST)  # the command changes
    for _ in range(2):  # the position hold stops 0.3 rad/s within two ticks
        world.apply(hold)
        world.step()
    assert world.hold_at_rest(hold, REST)


def test_a_falling_object_keeps_the_world_awake(world: World) -> None:
    _hold_ticks(world, 20)
    pose = world.state()[world.task.components()["block.pose"]]
    world.place("block", [*pose[:2], pose[2] + 0.05, *pose[3:]])
    hold = hold_action(world.task, world.state())
    _hold_ticks(world, 1)
    assert not world.hold_at_rest(hold, REST)  # in free fall: about 0.2 m/s
    _hold_ticks(world, 50)
    assert world.hold_at_rest(hold, REST)


def _scenario(skip: bool) -> object:
    document = {
        "task": "stack_blocks",
        "control": {"time_limit_s": 3, "quiescence": {"skip_holds": skip}},
        "network": {"uplink": "delay 75ms", "downlink": "delay 75ms"},
        "events": [{"at_s": 1.5, "kind": "push", "target": "block", "impulse_ns": [0, 0, 0]}],
        "strategies": {"blocking": {}},
    }
    return parse_scenario(document, source="<test>", base_dir=Path("."))


@pytest.mark.parametrize("skip", [False, True])
def test_an_episode_counts_every_substep_stepped_or_skipped(skip: bool) -> None:
    scenario = _scenario(skip)
    result = run_episode(
        scenario, EpisodeKey(0, "", "blocking", "blocking", 0), unit_tube(scenario)
    )
    ticks = int(result.row["ticks"])
    assert ticks == 150  # 3 s at 50 Hz: blocking never finishes stack_blocks that fast
    assert result.physics_steps + result.physics_skipped == SUBSTEPS * ticks
    assert (result.physics_skipped > 0) == skip


@pytest.mark.parametrize(
    ("quiescence", "path", "message"),
    [
        ({"skip_holds": "yes"}, "control.quiescence.skip_holds", "expected true or false"),
        ({"joint_vel_rad_s": 0}, "control.quiescence.joint_vel_rad_s", "expected a number > 0"),
        ({"linear_m_s": -1}, "control.quiescence.linear_m_s", "expected a number > 0"),
        ({"angular_rad_s": 5}, "control.quiescence.angular_rad_s", "≤ 1"),
        ({"sleep": True}, "control.quiescence.sleep", "unknown field (known fields: angular"),
    ],
)
def test_bad_quiescence_fields_are_named(
    quiescence: dict[str, object], path: str, message: str
) -> None:
    document = {"task": "stack_blocks", "control": {"quiescence": quiescence}}
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(document, source="<test>", base_dir=Path("."))
    assert (caught.value.file, caught.value.path) == ("<test>", path)
    assert message in caught.value.message
