"""Blocking remote inference: send s_t, hold until its single action arrives, run it."""

from __future__ import annotations

from typing import Any

from spo_des.models.protocols import FloatArray
from spo_des.strategies.base import Decision, RequestSpec, Strategy

#: One action for the observation itself: no rollout, nothing predicted ahead.
ONE_ACTION = RequestSpec(1, from_hold=False, rollout=False)


class Blocking(Strategy):
    """One request per action; the action runs unverified on arrival.

    The tracking error against the observation the request carried is still measured,
    so reports can show how far the world moved while the robot waited; nothing was
    speculated, so it is no hit or miss (design.md §3.9).
    """

    kind = "blocking"
    verifies = False
    counts_checks = False
    cache_alignment = "pre"  # the action belongs to the observation it was computed from

    def horizon(self) -> int:
        return 1

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return 1

    @classmethod
    def max_queued(cls, params: Any) -> int:
        return 0

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view = self.view
        if len(view.cache) > 0:
            entry = view.cache.pop()
            error, outside, culprit = self.check(observation, entry)
            return Decision(entry, error, outside, culprit)
        if view.is_outstanding():
            if self.resend_due(now_us):
                return Decision(request=ONE_ACTION, resend=True)
            return Decision()
        return Decision(request=ONE_ACTION, empty=True)
