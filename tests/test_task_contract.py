"""What every task promises: named state, seeded scenes without overlaps, exact round trip."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spo_des.robot import TASKS, World, make_task
from spo_des.robot.bullet import pb

NAMES = sorted(TASKS)


@pytest.fixture(scope="module", params=NAMES)
def world(request: pytest.FixtureRequest) -> Iterator[World]:
    task = make_task(request.param)
    w = World(task, control_dt_s=0.02, physics_substeps=5)
    yield w
    w.close()
    task.close()


def test_registry_holds_the_three_tasks() -> None:
    assert NAMES == ["insert_onto_square_peg", "put_groceries_in_cupboard", "stack_blocks"]


def test_state_names_are_unique_and_cover_the_vector(world: World) -> None:
    task = world.task
    names = task.state_names()
    assert len(names) == len(set(names)) == task.d_s == world.state().shape[0]
    comps = task.components()
    covered = sorted(i for sl in comps.values() for i in range(sl.start, sl.stop))
    assert covered == list(range(task.d_s))
    for obj in task.objects:
        assert (f"{obj.name}.vel" in comps) == obj.movable


def test_row_names_the_state_as_lists_of_floats(world: World) -> None:
    world.reset(np.random.default_rng(2))
    state = world.state()
    row = world.task.row(state)
    comps = world.task.components()
    assert list(row) == list(comps)
    for comp, sl in comps.items():
        assert row[comp] == state[sl].tolist()
        assert all(type(x) is float for x in row[comp])


def test_floor_and_epsilon_cover_every_component(world: World) -> None:
    task = world.task
    floor = task.variance_floor_vector()
    assert floor.shape == (task.d_s,)
    assert np.all(floor > 0)
    assert task.epsilon_default > 0


def test_docstring_has_the_three_headings(world: World) -> None:
    doc = type(world.task).__doc__ or ""
    positions = [doc.find(h) for h in ("Description:", "Randomizations:", "Success conditions:")]
    assert -1 not in positions
    assert positions == sorted(positions)


def _touching(world: World) -> list[tuple[str, str]]:
    """Pairs of task objects closer than 1 mm (any overlap shows as a negative distance)."""
    pb.performCollisionDetection(physicsClientId=world.client)
    names = list(world.objects)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            near = pb.getClosestPoints(
                world.objects[a], world.objects[b], 0.001, physicsClientId=world.client
            )
            if near:
                out.append((a, b))
    return out


def _static_pairs(world: World) -> set[tuple[str, str]]:
    """Static bodies that are built to touch (pegs stand on their base)."""
    static = [o.name for o in world.task.objects if not o.movable]
    return {(a, b) for i, a in enumerate(static) for b in static[i + 1 :]}


def test_seeded_scenes_never_interpenetrate(world: World) -> None:
    # A world of its own: closest-point queries on compound shapes leave traces in
    # Bullet's caches that the shared world's exact-repeat test would see.
    probe = World(world.task, control_dt_s=0.02, physics_substeps=5)
    allowed = _static_pairs(probe)
    try:
        for seed in range(8):
            probe.reset(np.random.default_rng(seed))
            assert set(_touching(probe)) <= allowed, f"seed {seed}"
    finally:
        probe.close()


def test_same_seed_same_scene_and_same_motion(world: World) -> None:
    action = np.array([0.2, -0.1, 0.1, 0.2, 0.0, -0.2, 0.3, -1.0])

    def run(seed: int) -> np.ndarray:
        world.reset(np.random.default_rng(seed))
        for _ in range(5):
            world.apply(action)
            world.step()
        return world.state()

    first = run(3)
    assert np.array_equal(first, run(3))
    assert not np.array_equal(first, run(4))


def test_set_state_round_trip(world: World) -> None:
    world.reset(np.random.default_rng(1))
    for _ in range(15):
        world.apply(np.array([0.3, -0.2, 0.1, 0.4, 0.0, -0.3, 0.5, -1.0]))
        world.step()
    moving = world.state()
    world.reset(np.random.default_rng(2))
    world.set_state(moving)
    assert np.max(np.abs(world.state() - moving)) < 1e-9
