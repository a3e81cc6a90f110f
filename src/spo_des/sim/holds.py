"""What the edge does while the robot holds at rest: the hold watch and the rest anchor.

Both are collaborators handed to ``EdgeNode`` (None: off). Each reads how many held ticks
in a row have commanded the arm to rest, a count the edge keeps; neither sends, counts
or records anything itself: the watch says what it saw, the anchor whether the request
of this tick starts where the robot rests, and the edge acts on it.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.sim.cache import EdgeCache
from spo_des.sim.verifier import Verifier
from spo_des.strategies.base import Decision

#: Held ticks commanding the arm to rest after which the edge counts its world at rest
#: for the rest anchor (design.md §3.11).
REST_HOLDS = 2
#: Held ticks commanding the arm to rest after which the hold watch takes its reference
#: (§5.7): the velocity servo stops the arm within the first.
WATCH_HOLDS = 1


class Seen(Enum):
    """What the hold watch saw at one tick."""

    NOTHING = "nothing"  # no hold to watch, the reference taken, or the world inside the tube
    ALARM = "alarm"  # the world left the tube: the replies still awaited are obsolete
    MOVING = "moving"  # still moving after an alarm: a check that missed, no new alarm


class HoldWatch:
    """The hold watch (design.md §5.7): a world held at rest should not move.

    After ``WATCH_HOLDS`` held ticks that commanded the arm to rest, the first
    observation is the hold's reference, and every later one is checked against it in
    ``tube`` (the movable objects' components only). Leaving it is an alarm: the
    replies still awaited were planned from a world that is gone. A pushed object
    slides on for several ticks, and asking again on each would only abandon the
    replies that describe where it comes to rest; so after an alarm the reference
    follows the world, tick by tick, until one tick stays inside the tube around the
    last, and the watch is armed again from there. Each of those ticks that leaves it
    is still a check that missed, for push detection (§5.6), but no new alarm.
    """

    def __init__(self, tube: Verifier) -> None:
        self.tube = tube
        self._reference: FloatArray | None = None  # the world as the rest hold found it
        self._settling = False  # after an alarm: until the world is at rest again

    @classmethod
    def on_objects(
        cls, nominal: FloatArray, radius: float, components: dict[str, slice]
    ) -> HoldWatch:
        """A watch whose tube is ``nominal`` W (a hold is no chunk, §3.10) restricted to the
        movable objects' pose and velocity components, of ``radius``."""
        objects = np.zeros_like(nominal)
        for name, part in components.items():
            if name.endswith(".vel"):
                objects[part] = 1.0
                objects[components[f"{name[:-4]}.pose"]] = 1.0
        return cls(Verifier(nominal * objects, radius, components))

    def observe(self, observation: FloatArray, rest_holds: int) -> Seen:
        """This tick's ``observation``, after ``rest_holds`` held ticks commanding rest."""
        if rest_holds < WATCH_HOLDS:
            self._reference, self._settling = None, False
            return Seen.NOTHING
        reference, self._reference = self._reference, observation
        if reference is None:
            return Seen.NOTHING
        tube = self.tube
        moved = not tube.within(tube.error(observation, reference))
        if self._settling:
            self._settling = moved
            return Seen.MOVING if moved else Seen.NOTHING
        if moved:
            self._settling = True
            return Seen.ALARM
        self._reference = reference  # armed: keep the hold's first observation
        return Seen.NOTHING


class RestAnchor:
    """The rest anchor (design.md §3.11): after refuted rests, start where the robot rests.

    A tick checks a rest when the robot has rested for ``REST_HOLDS`` held ticks and the
    cache's next entry is a chunk's first; a miss there refutes the cloud's prediction
    of the rest the robot is in. After ``after`` refuted rests in a row (an executed
    action resets the count) the request sent on the miss is anchored: its chunk starts
    at the observation itself, with no SafeStop before it.
    """

    def __init__(self, after: int, cache: EdgeCache) -> None:
        if after < 1:
            raise ValueError(f"the rest anchor needs after ≥ 1, got {after}")
        self.after = after
        self.cache = cache
        self._refuted = 0  # refuted rests since the last executed action

    def checks_rest(self, rest_holds: int) -> bool:
        """This tick (before the strategy decides) checks a chunk's first entry at rest."""
        cache = self.cache
        return rest_holds >= REST_HOLDS and len(cache) > 0 and cache.peek().index == 0

    def anchored(self, checks_rest: bool, decision: Decision) -> bool:
        """Count the refuted rests; True: the request sent on this miss is anchored."""
        if checks_rest and decision.miss:
            self._refuted += 1
            return self._refuted >= self.after
        if decision.entry is not None:
            self._refuted = 0
        return False
