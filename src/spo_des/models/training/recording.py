"""The one recording loop of training data: a driver runs the world, the expert labels it.

Demonstrations (``demonstrations.py``: the expert plus correlated noise, DART) and DAgger
rounds (``dagger.py``: a per-tick mixture of the expert and the learner) record the same
rows the same way; only who drives differs. At every tick until success or
``max_ticks``: the expert labels the state, the driver draws what it draws for this tick,
a SafeStop hold (``hold_action``) may start, and the hold's action or the driver's is
applied and stepped. Holds start at the same rate under either driver, so the world
model sees the arm brake from the learner's motion as well as from the expert's.

Each episode's draws come from two generators spawned from its ``SeedSequence``: the
scene's, and the one the driver and the holds share, in the order above.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.robot import World, hold_action

#: The columns of one recorded transition that hold vectors.
VECTOR_COLUMNS = ("state", "action", "label", "next_state")


class Driver(Protocol):
    """Who drives an episode: what it draws each tick, and the action it then runs."""

    def draw(self) -> None:
        """This tick's draws, taken whether or not the tick holds (the stream never shifts)."""

    def action(self, state: FloatArray, label: FloatArray) -> FloatArray:
        """The action run at ``state`` when the tick does not hold; ``label`` the expert's."""
        ...


#: A driver for one episode, made from the generator it shares with the holds.
MakeDriver = Callable[[np.random.Generator], Driver]


class EpisodeLimits(Protocol):
    """How long an episode may run and how its holds are drawn (``CollectConfig`` is one)."""

    @property
    def max_ticks(self) -> int: ...
    @property
    def hold_probability(self) -> float: ...
    @property
    def hold_ticks_max(self) -> int: ...


class HoldDraws:
    """Whether a SafeStop hold runs this tick: one starts with ``probability`` per tick and
    lasts 1 to ``ticks_max`` ticks."""

    def __init__(self, rng: np.random.Generator, probability: float, ticks_max: int) -> None:
        self.rng, self.probability, self.ticks_max = rng, probability, ticks_max
        self._left = 0

    def holding(self) -> bool:
        if self._left == 0 and self.rng.random() < self.probability:
            self._left = int(self.rng.integers(1, self.ticks_max + 1))
        if self._left == 0:
            return False
        self._left -= 1
        return True


def record(
    world: World, child: np.random.SeedSequence, config: EpisodeLimits, make_driver: MakeDriver
) -> dict[str, Any]:
    """One episode until success or ``config.max_ticks``; its columns as lists."""
    task = world.task
    init_seq, drive_seq = child.spawn(2)
    world.reset(np.random.Generator(np.random.PCG64(init_seq)))
    rng = np.random.Generator(np.random.PCG64(drive_seq))
    driver = make_driver(rng)
    holds = HoldDraws(rng, config.hold_probability, config.hold_ticks_max)
    rows: dict[str, list[Any]] = {k: [] for k in ("tick", "hold", *VECTOR_COLUMNS)}
    state = world.state()
    for tick in range(config.max_ticks):
        if task.evaluate(state)[0]:
            break
        label = task.expert(state[None, :])[0]
        driver.draw()
        holding = holds.holding()
        action = hold_action(task, state) if holding else driver.action(state, label)
        world.apply(action)
        world.step()
        next_state = world.state()
        for key, value in zip(rows, (tick, holding, state, action, label, next_state), strict=True):
            rows[key].append(value)
        state = next_state
    return rows
