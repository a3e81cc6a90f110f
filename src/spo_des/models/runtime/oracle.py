"""The oracle models: the task's expert as the policy, a PyBullet replica as the world model.

The replica is a second ``World`` with its own DIRECT client, living on the cloud side.
It is only as right as its ``Dynamics`` and its start: set from a state vector it has
none of the edge's contact history (the points and impulses Bullet carries from step
to step), so its first step from a held grasp differs from the edge's by about 1e-3 in
the block's and fingers' speeds; within a rollout it steps on from its own simulation.
With other friction and mass it predicts a slightly different world, which is how
edge drift reaches the tube.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spo_des.core.constants import CONTACT_ERP, SOLVER_ITERATIONS
from spo_des.models.protocols import FloatArray, SimSnapshot
from spo_des.robot import NO_MISMATCH, Dynamics, Task, World
from spo_des.robot.world import WorldSnapshot


class ExpertPolicy:
    """``Policy`` that answers with the task's scripted expert."""

    def __init__(self, task: Task) -> None:
        self.task = task

    def act(self, states: FloatArray) -> FloatArray:
        """``states[N, d_s]`` → ``actions[N, d_a]``."""
        return self.task.expert(np.atleast_2d(states))

    def close(self) -> None:
        """Release the expert's kinematics client."""
        self.task.close()


class OracleWorldModel:
    """``WorldModel`` that sets a cloud-side replica to each state and steps it one tick."""

    def __init__(
        self,
        task: Task,
        *,
        control_dt_s: float,
        physics_substeps: int,
        solver_iterations: int = SOLVER_ITERATIONS,
        contact_erp: float = CONTACT_ERP,
        dynamics: Dynamics = NO_MISMATCH,
    ) -> None:
        self.world = World(
            task,
            control_dt_s=control_dt_s,
            physics_substeps=physics_substeps,
            solver_iterations=solver_iterations,
            contact_erp=contact_erp,
            dynamics=dynamics,
        )

    def spread(self, model_steps: Sequence[int]) -> FloatArray:
        """The perfect predictor's error: none (the paper's oracle, design.md §3.12)."""
        return np.zeros(len(model_steps))

    def step(self, states: FloatArray, actions: FloatArray) -> FloatArray:
        """``states[N, d_s]``, ``actions[N, d_a]`` → ``next_states[N, d_s]``.

        A row that is exactly the state the replica's last step returned is stepped on
        from the replica's own simulation, as a rollout's next step; any other row is
        set from its vector first, with no contact history (design.md §4.3).
        """
        states = np.atleast_2d(states)
        actions = np.atleast_2d(actions)
        out = np.empty_like(states)
        for i in range(states.shape[0]):
            if not self.world.continues_from(states[i]):
                self.world.set_state(states[i])
            self.world.apply(actions[i])
            self.world.step()
            out[i] = self.world.state()
        return out

    def sync(self, snapshot: SimSnapshot) -> FloatArray:
        """Exact sync (design.md §4.10): the replica becomes the edge's world at the
        observation's tick, contacts and warm start included, with its own nominal
        dynamics; the rollout then steps on from there. Returns the true state."""
        if not isinstance(snapshot, WorldSnapshot):
            raise TypeError(f"the oracle syncs from a WorldSnapshot, not {type(snapshot).__name__}")
        self.world.restore(snapshot)
        return snapshot.state.copy()

    def begin_episode(self) -> None:
        """A replica as freshly built, so a prediction never depends on the episodes
        this worker ran before (``World.make_fresh``; design.md §4.7)."""
        self.world.make_fresh()
        self.world.restore_clean()

    def close(self) -> None:
        """Disconnect the replica."""
        self.world.close()
