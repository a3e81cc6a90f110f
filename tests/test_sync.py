"""How the oracle's replica starts a request (design.md §4.3, §4.10): from the state
vector (observation sync) or from the edge world's own simulator state (exact sync)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ROOT

from spo_des.cli import main
from spo_des.models.runtime.oracle import OracleWorldModel
from spo_des.robot import World, hold_action, make_task

DT, SUBSTEPS = 0.02, 5


def _grasping(name: str) -> World:
    """A world of ``name`` run by its expert until its first object is grasped."""
    world = World(make_task(name), control_dt_s=DT, physics_substeps=SUBSTEPS)
    world.reset(np.random.default_rng(0))
    for _ in range(3000):
        state = world.state()
        world.apply(world.task.expert(state[None])[0])
        world.step()
        if world.evaluate()[1] >= 1:
            return world
    raise AssertionError(f"{name}: the expert did not grasp within 60 s")


def _replica(world: World) -> OracleWorldModel:
    replica = OracleWorldModel(
        make_task(world.task.name), control_dt_s=DT, physics_substeps=SUBSTEPS
    )
    replica.begin_episode()
    return replica


def _edge_steps(world: World, actions: list[np.ndarray]) -> list[np.ndarray]:
    out = []
    for action in actions:
        world.apply(action)
        world.step()
        out.append(world.state())
    return out


#: Largest difference of a 5-step exact-sync rollout from the edge, from the tick the
#: grasp closes (measured on seed 0: stack 0; the ring and the cans are compound shapes,
#: whose children Bullet restores from one saved manifold: insert 3e-8, groceries 1e-3).
EXACT_BOUND = {
    "stack_blocks": 0.0,
    "insert_onto_square_peg": 1e-6,
    "put_groceries_in_cupboard": 1e-2,
}


@pytest.mark.parametrize("name", sorted(EXACT_BOUND))
def test_exact_sync_predicts_a_held_grasp_as_the_edge_then_moves(name: str) -> None:
    world = _grasping(name)
    replica = _replica(world)
    snapshot = world.snapshot()
    state = replica.sync(snapshot)
    assert state.tolist() == world.state().tolist()
    predicted, actions = [], []
    for _ in range(5):  # the expert's rollout through the replica, as the cloud runs it
        action = world.task.expert(state[None])[0]
        state = replica.step(state[None], action[None])[0]
        actions.append(action)
        predicted.append(state)
    seen = _edge_steps(world, actions)  # the edge runs the same actions, no drift
    worst = max(float(np.abs(p - s).max()) for p, s in zip(predicted, seen, strict=True))
    assert worst <= EXACT_BOUND[name]
    replica.close()
    world.close()


#: One replica step from the edge's state vector on the tick the grasp closes, against
#: the edge's own step: the replica has none of the edge's contact history (measured on
#: seed 0: 2.8e-2 m/s on the block, 8.9e-3 on the ring, 2.9e-4 on the groceries).
OBSERVATION_BOUND = {
    "stack_blocks": 5e-2, "insert_onto_square_peg": 2e-2, "put_groceries_in_cupboard": 1e-3,
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(OBSERVATION_BOUND))
def test_observation_sync_steps_a_grasp_within_the_documented_tolerance(name: str) -> None:
    world = _grasping(name)
    replica = _replica(world)
    state = world.state()
    action = world.task.expert(state[None])[0]
    predicted = replica.step(state[None], action[None])[0]
    (seen,) = _edge_steps(world, [action])
    assert 0.0 < float(np.abs(predicted - seen).max()) <= OBSERVATION_BOUND[name]
    replica.close()
    world.close()


def test_a_replica_set_from_a_vector_keeps_nothing_of_its_past() -> None:
    """The same query gives the same answer whatever the replica was asked before."""
    world = _grasping("stack_blocks")
    state = world.state()
    action = hold_action(world.task, state)
    fresh, used = _replica(world), _replica(world)
    used.step(world.state()[None], world.task.expert(state[None]))  # another query first
    for _ in range(3):
        used.step(used.world.state()[None], action[None])
    assert (
        fresh.step(state[None], action[None]).tolist()
        == used.step(state[None], action[None]).tolist()
    )
    for model in (fresh, used):
        model.close()
    world.close()


def test_live_mode_refuses_exact_sync(capsys: pytest.CaptureFixture[str]) -> None:
    scenario = str(ROOT / "scenarios" / "live_check.yaml")
    code = main(["live", scenario, "--set", "model.sync=exact", "--serve-local"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "model.sync" in err[0] and "sync=observation" in err[0]
