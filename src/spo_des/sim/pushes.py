"""An episode's pushes: applied to the edge's world when due, and what each moved.

A collaborator handed to ``EdgeNode``. A push is applied at the end of the tick whose
time has reached it, after that tick's check and before its physics step (design.md
§5.6). With a replay (``robot.counterfactual.PushReplay``), the true state before each
tick's pushes is kept, and once the push's detection window of actions has run, the
window is replayed with and without it for what it moved; without one, no push is
counted as moved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from spo_des.models.protocols import FloatArray, World
from spo_des.sim.detection import DetectionLog
from spo_des.sim.drift import Push


class PushReplayer(Protocol):
    """What a push moved, replayed apart from the edge's world (``PushReplay``)."""

    def effect_m(
        self,
        state: FloatArray,
        target: str,
        impulse_ns: Sequence[float],
        actions: Sequence[FloatArray],
    ) -> float: ...


@dataclass
class PendingReplay:
    """A push whose window is still running: the true state before it, the actions since."""

    tick: int
    state: FloatArray
    push: Push
    actions: list[FloatArray] = field(default_factory=list)


class PushSchedule:
    """The pushes in time order; each is logged in ``detection`` when it is applied."""

    def __init__(
        self,
        pushes: Sequence[Push],
        detection: DetectionLog,
        replay: PushReplayer | None = None,
    ) -> None:
        self._due = sorted(pushes, key=lambda push: push.at_us)
        self.detection = detection
        self.replay = replay
        self._replays: list[PendingReplay] = []  # pushes whose window is still running

    def apply_due(self, world: World, now_us: int, tick: int, action: FloatArray) -> bool:
        """Push ``world`` with every push due by ``now_us``; True if one was applied.

        ``action`` is what tick ``tick`` commands: the first action of the window of a
        push applied now, and the next one of each window still running.
        """
        pushed = False
        before = None  # the true state before this tick's pushes, for their replay
        while self._due and self._due[0].at_us <= now_us:
            if before is None and self.replay is not None:
                before = world.state().copy()
            push = self._due.pop(0)
            world.push(push.target, push.impulse_ns)
            self.detection.pushed(tick)
            if before is not None:
                self._replays.append(PendingReplay(tick, before, push))
            pushed = True
        if self._replays:
            self._replay(action)
        return pushed

    def _replay(self, action: FloatArray) -> None:
        """Give each push's replay this tick's action; a full window is replayed (§5.6)."""
        replay, window = self.replay, self.detection.window_ticks
        assert replay is not None  # a pending replay exists only with a replay
        still = []
        for pending in self._replays:
            pending.actions.append(action)
            if len(pending.actions) < window:
                still.append(pending)
                continue
            push = pending.push
            effect = replay.effect_m(pending.state, push.target, push.impulse_ns, pending.actions)
            self.detection.moved(pending.tick, effect)
        self._replays = still
