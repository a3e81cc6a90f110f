"""One episode: the worlds and models of a scenario, run as a fleet of one or more robots."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from spo_des.core.seeding import stream_point
from spo_des.models.protocols import FloatArray, begin_episode, replica_steps
from spo_des.sim.assembly import robot_streams, simulate
from spo_des.sim.safe_stop import make_safe_stop
from spo_des.study.resources import EpisodeResources

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario
    from spo_des.sim.verifier import Tube


@dataclass(frozen=True)
class EpisodeKey:
    """Identifies an episode: (sweep point, strategy label, replicate)."""

    point: int
    point_label: str
    strategy: str
    kind: str
    replicate: int

    @property
    def name(self) -> str:
        return f"p{self.point:03d}-{self.strategy}-r{self.replicate:03d}"


@dataclass
class EpisodeResult:
    row: dict[str, Any]
    ticks: pa.Table
    physics_steps: int = 0  # stepSimulation calls, edge world and cloud replica together
    physics_skipped: int = 0  # edge substeps quiescent holds left out (design.md §4.9)
    # executed arm joint velocities (rad/s), before the first tick then after each tick
    joint_vel: FloatArray | None = None
    rows: list[dict[str, Any]] = field(default_factory=list)  # one per robot (a fleet)
    robot_joint_vel: list[FloatArray] = field(default_factory=list)
    robot_ticks: list[pa.Table] = field(default_factory=list)  # one table per robot


def run_episode(
    scenario: Scenario,
    key: EpisodeKey,
    tube: Tube,
    resources: EpisodeResources | None = None,
) -> EpisodeResult:
    """Run one episode of ``scenario`` (a sweep point's Scenario) to its end, in the
    point's ``tube`` (settled before the episode was planned: ``study.calibrate``).

    ``resources`` lends worlds and models reused across episodes; without it the
    episode builds its own and releases them at the end. With ``cloud.robots`` > 1 the
    episode is a fleet's (src/spo_des/sim/assembly.py): ``rows`` and ``robot_ticks`` hold every
    robot's row and ticks, ``row`` and ``ticks`` robot 0's.
    """
    if resources is None:
        with EpisodeResources() as own:
            return run_episode(scenario, key, tube, own)
    task = resources.task(scenario.task)
    policy, world_model = resources.models(scenario)
    robots = scenario.cloud.robots
    point = stream_point(scenario.seeding, key.point)  # design.md §6.3
    streams = [robot_streams(scenario.seed, point, key.replicate, r) for r in range(robots)]
    worlds = [resources.edge_world(scenario)] + [
        _own_world(scenario, task) for _ in range(1, robots)
    ]
    try:
        steps_before = sum(w.physics_steps for w in worlds) + replica_steps(world_model)
        skipped_before = sum(w.physics_skipped for w in worlds)
        for world, robot_stream in zip(worlds, streams, strict=True):
            world.make_fresh()  # no Bullet state carried over from an earlier episode
            world.reset(robot_stream["task_init"])
        begin_episode(world_model)
        hold = make_safe_stop(
            task, scenario.edge, 1.0 / scenario.control.rate_hz, scenario.control.quiescence
        )
        outcome = simulate(
            scenario, key, tube, streams, task, worlds, (policy, world_model), hold,
            push_replay=_push_replay(scenario, task, resources),
        )  # fmt: skip
        steps = sum(w.physics_steps for w in worlds) + replica_steps(world_model) - steps_before
        skipped = sum(w.physics_skipped for w in worlds) - skipped_before
    finally:
        for world in worlds[1:]:
            world.close()
    return EpisodeResult(
        outcome.rows[0],
        outcome.ticks[0],
        physics_steps=steps,
        physics_skipped=skipped,
        joint_vel=outcome.joint_vel[0],
        rows=outcome.rows,
        robot_joint_vel=outcome.joint_vel,
        robot_ticks=outcome.ticks,
    )


def _own_world(scenario: Scenario, task: Any) -> Any:
    """A fleet robot's own edge world beyond robot 0's (built and closed per episode)."""
    from spo_des.robot import Dynamics, World

    drift = scenario.drift
    return World(
        task,
        control_dt_s=1.0 / scenario.control.rate_hz,
        **scenario.physics.world_kwargs(),
        dynamics=Dynamics(friction_scale=drift.friction_scale, mass_scale=drift.mass_scale),
    )


def _push_replay(scenario: Scenario, task: Any, resources: EpisodeResources) -> Any:
    """What each push moved is replayed in a world of the edge's kind (design.md §5.6)."""
    if not (scenario.drift.pushes.rate_hz > 0 or any(e.kind == "push" for e in scenario.events)):
        return None
    from spo_des.robot.counterfactual import PushReplay
    from spo_des.sim.deviation import BodyPositions

    positions = BodyPositions.of(task.components()).index
    return PushReplay(resources.replay_world(scenario), positions)
