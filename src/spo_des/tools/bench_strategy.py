"""``make bench`` (a) and (b): one strategy's episode timed, physics and the rest apart.

One episode runs on one core with its worlds already built and one episode run before
(as in a sweep, where a worker reuses them); of two timed runs, the one with the least
wall time is kept. Every physics step is timed where it is made (``World.step``, the
only caller of stepSimulation, for the edge world and the oracle's replica), the
expert's policy calls and the robot's other PyBullet work apart (``spo_des.tools.bench``
prints and judges the figures).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from spo_des.core.seeding import generator
from spo_des.models.protocols import Replicated
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.resources import EpisodeResources

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario
    from spo_des.sim.verifier import Tube


class Stopwatch:
    """Accumulated wall time of the calls wrapped by :meth:`wrap`; a wrapped call made
    inside another one of the same stopwatch (``evaluate`` reading ``state``) is part
    of the outer call's time, not counted twice."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0

    def wrap(self, function: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._depth += 1
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self._depth -= 1
                if self._depth == 0:
                    self.seconds += time.perf_counter() - start

        return timed


class _TimedPolicy:
    """The policy with its ``act`` timed; other attributes pass through."""

    def __init__(self, policy: Any, watch: Stopwatch) -> None:
        self._policy = policy
        self.act = watch.wrap(policy.act)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)


class TimedResources(EpisodeResources):
    """Episode resources whose policy is timed, for the expert's share of the wall."""

    def __init__(self) -> None:
        super().__init__()
        self.expert = Stopwatch()
        self._timed: dict[int, tuple[Any, Any]] = {}

    def models(self, scenario: Scenario) -> tuple[Any, Any]:
        policy, world_model = super().models(scenario)
        if id(policy) not in self._timed:
            self._timed[id(policy)] = (_TimedPolicy(policy, self.expert), world_model)
        return self._timed[id(policy)]

    def __enter__(self) -> TimedResources:
        return self


@contextmanager
def _timed(worlds: list[Any], names: Sequence[str]) -> Iterator[Stopwatch]:
    """Time the calls of the named methods of these worlds made inside the block."""
    watch = Stopwatch()
    wrapped = [(w, name) for w in worlds for name in names if hasattr(w, name)]
    for world, name in wrapped:
        setattr(world, name, watch.wrap(getattr(world, name)))
    try:
        yield watch
    finally:
        for world, name in wrapped:
            delattr(world, name)  # the class's method again


#: The World methods that are robot-side work but not physics: PyBullet queries and
#: resets, motor commands, the task's geometry, exact sync's snapshots and restores.
ROBOT_METHODS = (
    "snapshot",
    "restore",
    "state",
    "evaluate",
    "set_state",
    "apply",
    "peak_contact_force_n",
    "push",
    "reset",
    "restore_clean",
    "make_fresh",
)


#: Timed runs per strategy; the one with the least wall time is kept (the machine is
#: shared, and a run's figures are only compared with each other).
REPEATS = 2


def bench_strategy(scenario: Scenario, tube: Tube, label: str, kind: str) -> dict[str, float]:
    key = EpisodeKey(0, "", label, kind, 0)
    with TimedResources() as resources:
        # A sweep's worker has its worlds built and has run episodes before.
        world, (policy, world_model) = resources.edge_world(scenario), resources.models(scenario)
        world.reset(generator(0, 0))
        policy.act(world.state()[None, :])
        run_episode(scenario, key, tube, resources)
        # ``World.step`` is the only caller of stepSimulation: timing it per tick
        # (a loop of ``physics_substeps`` calls) costs the timers less than timing
        # every call, and leaves a few µs of loop per tick on the physics side.
        replica = world_model.world if isinstance(world_model, Replicated) else world_model
        worlds = [world, replica]
        runs = []
        for _ in range(REPEATS):
            resources.expert.seconds = 0.0
            with _timed(worlds, ("step",)) as physics, _timed(worlds, ROBOT_METHODS) as robot:
                start = time.perf_counter()
                result = run_episode(scenario, key, tube, resources)
                wall = time.perf_counter() - start
            runs.append((wall, physics.seconds, resources.expert.seconds, robot.seconds))
    wall, physics_s, expert, robot_s = min(runs)
    sim_s = float(result.row["sim_time_s"])
    return {
        "sim_s": sim_s,
        "wall_s": wall,
        "rtf": sim_s / wall,
        "steps": result.physics_steps,
        "physics_s": physics_s,
        "expert_s": expert,
        "robot_s": robot_s,
        "overhead": (wall - physics_s) / physics_s,
        "kernel": (wall - physics_s - expert - robot_s) / wall,
    }
