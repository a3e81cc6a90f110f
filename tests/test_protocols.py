"""The seams the simulator is typed with (spo_des.models.protocols) fit what runs behind them."""

from __future__ import annotations

import inspect

import pytest

from spo_des.models import protocols
from spo_des.robot import World, make_task
from spo_des.scenario import QuiescenceConfig


def _members(protocol: type) -> list[str]:
    return [
        name
        for name, value in vars(protocol).items()
        if not name.startswith("_") and (callable(value) or isinstance(value, property))
    ]


@pytest.fixture(scope="module")
def world():
    task = make_task("stack_blocks")
    made = World(task, control_dt_s=0.02, physics_substeps=5)
    yield made
    made.close()
    task.close()


def test_the_robots_world_is_the_world_the_edge_is_typed_with(world):
    assert isinstance(world, protocols.World)
    for name in _members(protocols.World):
        declared = getattr(protocols.World, name)
        if isinstance(declared, property):
            assert hasattr(world, name), name
            continue
        wanted = list(inspect.signature(declared).parameters)
        assert list(inspect.signature(getattr(World, name)).parameters) == wanted, name


def test_the_scenarios_quiescence_section_is_a_rest_threshold():
    rest: protocols.RestThresholds = QuiescenceConfig()
    for name in _members(protocols.RestThresholds):
        assert isinstance(getattr(rest, name), float), name


def test_the_oracles_lifecycle_is_declared_and_a_model_without_one_is_left_alone():
    from spo_des.models.runtime.oracle import ExpertPolicy, OracleWorldModel

    task = make_task("stack_blocks")
    replica = OracleWorldModel(task, control_dt_s=0.02, physics_substeps=5)
    policy = ExpertPolicy(task)
    try:
        lifecycle = (protocols.Episodic, protocols.Closable, protocols.Replicated)
        assert all(isinstance(replica, declared) for declared in lifecycle)
        assert not isinstance(policy, protocols.Episodic | protocols.Replicated)
        state = replica.world.state()
        replica.step(state[None, :], policy.act(state[None, :]))
        assert protocols.replica_steps(replica) == 5
        protocols.begin_episode(replica)  # a fresh replica: its count goes on
        assert protocols.replica_steps(replica) == 5
        protocols.begin_episode(policy)  # nothing to start
        assert protocols.replica_steps(policy) == 0
    finally:
        protocols.close_model(replica)
        protocols.close_model(policy)
    assert replica.world.client == -1  # closed: its PyBullet client is gone
