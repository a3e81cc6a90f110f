"""PyBullet worlds and cloud models kept across the episodes one worker runs.

The objects are kept; their physics is not. ``run_episode`` makes the edge world
fresh at the start of every episode and the oracle's replica makes itself fresh in
``begin_episode`` (``World.make_fresh``), so an episode gives the same bytes whatever
ran before it in the worker (docs/design.md §4.7).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from spo_des.models.protocols import Policy, WorldModel, close_model

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario


class EpisodeResources:
    """Owns the worlds and models; ``close()`` releases every PyBullet client."""

    def __init__(self, edge_world_type: Any = None) -> None:
        #: The edge world's class: ``World`` unless a tool (the replay) records it.
        self._edge_world_type = edge_world_type
        self._tasks: dict[str, Any] = {}
        self._worlds: dict[tuple[Any, ...], Any] = {}
        self._models: dict[tuple[Any, ...], tuple[Policy, WorldModel]] = {}

    def task(self, name: str) -> Any:
        from spo_des.robot import make_task

        if name not in self._tasks:
            self._tasks[name] = make_task(name)
        return self._tasks[name]

    def edge_world(self, scenario: Scenario) -> Any:
        """The edge's world for the scenario's task, control and dynamics mismatch."""
        return self._world(scenario, "edge", self._edge_world_type)

    def replay_world(self, scenario: Scenario) -> Any:
        """A second world like the edge's, where pushes are replayed (design.md §5.6)."""
        return self._world(scenario, "replay", None)

    def _world(self, scenario: Scenario, role: str, world_type: Any) -> Any:
        from spo_des.robot import Dynamics, World

        control, drift = scenario.control, scenario.drift
        dynamics = Dynamics(friction_scale=drift.friction_scale, mass_scale=drift.mass_scale)
        key = (role, scenario.task, control.rate_hz, scenario.physics, dynamics)
        if key not in self._worlds:
            self._worlds[key] = (world_type or World)(
                self.task(scenario.task),
                control_dt_s=1.0 / control.rate_hz,
                **scenario.physics.world_kwargs(),
                dynamics=dynamics,
            )
        return self._worlds[key]

    def models(self, scenario: Scenario) -> tuple[Policy, WorldModel]:
        """The cloud's policy and world model for the scenario's ``model:`` section."""
        from spo_des.models.runtime.factory import make_models

        control = scenario.control
        # The degraded oracle's noise is the cloud's (design.md §4.8): same models without it.
        model = dataclasses.replace(scenario.model, prediction_noise=None)
        key = (scenario.task, control.rate_hz, scenario.physics, model)
        if key not in self._models:
            self._models[key] = make_models(scenario, self.task(scenario.task))
        return self._models[key]

    def close(self) -> None:
        for world in self._worlds.values():
            world.close()
        for policy, world_model in self._models.values():
            for model in (world_model, policy):
                close_model(model)
        for task in self._tasks.values():
            task.close()
        self._worlds.clear()
        self._models.clear()
        self._tasks.clear()

    def __enter__(self) -> EpisodeResources:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
