"""Blocking remote inference: send s_t, hold until its single action arrives, run it."""

from __future__ import annotations

from spo_des.models.protocols import FloatArray
from spo_des.strategies.base import Decision, Strategy


class Blocking(Strategy):
    """One request per action; the action runs unverified on arrival.

    The tracking error against the observation the request carried is still measured,
    so reports can show how far the world moved while the robot waited.
    """

    kind = "blocking"
    verifies = False

    def horizon(self) -> int:
        return 1

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view, counters = self.view, self.view.counters
        if len(view.cache) > 0:
            entry = view.cache.pop()
            error, outside, culprit = self.check(observation, entry)
            return Decision(entry, error, outside, culprit)
        if view.is_outstanding():
            if self.resend_due(now_us):
                counters.resends += 1
                return Decision(request=(1, False, False))
            return Decision()
        counters.empty_requests += 1
        counters.requests += 1
        counters.horizons.append(1)
        return Decision(request=(1, False, False))
