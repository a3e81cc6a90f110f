"""LeRobot's policy server, one per robot: a one-place observation queue behind ``GetActions``.

Read from lerobot @7427f318, ``src/lerobot/async_inference/policy_server.py``
(design.md §3.8, docs/strategies.md's fidelity table). The client streams observations
(``SendObservations``) and, in its own thread, calls ``GetActions`` in a blocking loop.
The server keeps at most one waiting observation (``Queue(maxsize=1)``): an accepted
observation evicts the waiting one, must-go included. Before the first inference every
observation is accepted; after it, a non-must-go observation whose timestep was already
predicted is skipped. A ``GetActions`` call takes the waiting observation (or the next
one accepted), records its timestep as predicted and runs the inference; the client
calls again when the reply reaches it, so each robot has at most one inference in
flight. The server's joint-space similarity filter is not modelled (docs/strategies.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from spo_des.core.messages import Request


@dataclass
class PolicyServerSession:
    """One robot's session: the waiting observation, a pending pull, the predicted timesteps."""

    waiting: Request | None = None
    pulled: bool = False  # a GetActions call waits at the server for an observation
    predicted: set[int] = field(default_factory=set)
    processed: bool = False  # an observation has been run (LeRobot's ``last_processed_obs``)
    filtered: int = 0  # observations skipped: their timestep was already predicted
    evicted: int = 0  # waiting observations a newer accepted one replaced

    def observe(self, request: Request) -> Request | None:
        """An observation arrived; the request to serve now, if a pull is waiting for one."""
        if self.processed and not request.must_go and request.label in self.predicted:
            self.filtered += 1
            return None
        if self.waiting is not None:
            self.evicted += 1
        self.waiting = request
        return self._take()

    def pull(self) -> Request | None:
        """A ``GetActions`` call arrived; the request to serve now, if an observation waits."""
        self.pulled = True
        return self._take()

    def _take(self) -> Request | None:
        request = self.waiting
        if request is None or not self.pulled:
            return None
        self.waiting, self.pulled = None, False
        self.predicted.add(request.label)
        self.processed = True
        return request
