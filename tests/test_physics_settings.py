"""The `physics:` section reaches Bullet in every world a scenario builds."""

import numpy as np
from helpers import scenario

from spo_des.models.runtime.factory import make_models
from spo_des.robot import World, make_task
from spo_des.robot.bullet import pb


def _engine(world: World) -> dict:
    return pb.getPhysicsEngineParameters(physicsClientId=world.client)


def test_the_settings_reach_bullet_and_survive_a_rebuild():
    task = make_task("stack_blocks")
    world = World(task, control_dt_s=0.02, physics_substeps=4, solver_iterations=30)
    try:
        assert _engine(world)["numSolverIterations"] == 30
        assert _engine(world)["fixedTimeStep"] == 0.02 / 4
        world.reset(np.random.default_rng(0))
        world.apply(np.zeros(task.d_a))
        world.step()
        world.make_fresh()  # resetSimulation empties the client: the settings come back
        assert _engine(world)["numSolverIterations"] == 30
        assert _engine(world)["fixedTimeStep"] == 0.02 / 4
    finally:
        world.close()
        task.close()


def test_the_contact_erp_is_not_ignored():
    """0.5 against the default 0.08 moves the expert's episode (PyBullet's own value,
    measured as the one that leaves every trajectory unchanged: docs/performance.md)."""

    def final_state(erp: float) -> np.ndarray:
        task = make_task("stack_blocks")
        world = World(task, control_dt_s=0.02, physics_substeps=5, contact_erp=erp)
        try:
            world.reset(np.random.default_rng(0))
            for _ in range(150):
                world.apply(task.expert(world.state()[None, :])[0])
                world.step()
            return world.state().copy()
        finally:
            world.close()
            task.close()

    default = final_state(0.08)
    assert np.array_equal(default, final_state(0.08))
    assert not np.array_equal(default, final_state(0.5))


def test_a_scenarios_replica_is_built_with_its_physics():
    scn = scenario({"task": "stack_blocks", "physics": {"substeps": 3, "solver_iterations": 70}})
    task = make_task("stack_blocks")
    policy, model = make_models(scn, task)
    try:
        assert model.world.physics_substeps == 3
        assert _engine(model.world)["numSolverIterations"] == 70
    finally:
        model.close()
        policy.close()  # closes the task it acts in


def test_a_file_written_before_the_physics_section_still_loads():
    """`control.physics_substeps` (older files, older results folders) reads as
    `physics.substeps`, and resolves to the new layout."""
    old = scenario({"task": "stack_blocks", "control": {"physics_substeps": 3, "max_steps": 7}})
    assert old.physics.substeps == 3 and old.control.max_steps == 7
    assert "physics_substeps" not in old.resolved["control"]
    assert old.resolved["physics"]["substeps"] == 3
    assert old == scenario({"task": "stack_blocks", "control": {"max_steps": 7},
                            "physics": {"substeps": 3}})  # fmt: skip
