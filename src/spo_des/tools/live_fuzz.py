"""A hostile peer for ``spo-des serve``: seeded random frames that the server must refuse.

``python -m spo_des.tools.live_fuzz SCENARIO ADDRESS [--seconds S] [--frames N]
[--rate R] [--seed N] [--keys DIR] [--unlisted-keys DIR] [--set PATH=VALUE] [--out FILE]``
runs until S seconds pass, N frames are sent or SIGTERM.

The frames are ``spo_des.tools.fuzz_frames``'s: random bytes, requests with extreme
header fields and pulls the session may not send (each after a valid hello, so that the
bounds are what refuses them),
requests before a hello, hellos for other scenarios, points and strategies, messages
of several frames, types an edge never sends, frames above the socket's largest
message and, with ``--unlisted-keys``, connections with a key the server does not list.
``--keys`` is a listed edge's folder (a buggy or stolen robot), for a server with keys.

Each frame that the protocol answers is sent and its answer awaited (lock step), so the
tally is exact: every one must be answered with an ``error`` (a valid hello with
``ready``), never with a reply; an oversized frame must close its connection; an
unlisted key must fail its handshake. The tally is printed as one JSON line.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zmq
import zmq.utils.monitor

from spo_des.live import protocol
from spo_des.live.auth import EdgeKeys, curve_client, load_edge_keys
from spo_des.live.session import largest_frame, scenario_bounds
from spo_des.tools.fuzz_frames import FrameMaker

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

#: How long an answer (or a socket event) may take before it counts as missing.
ANSWER_TIMEOUT_S = 30.0
#: Each kind's share of the frames (an oversized frame costs a reconnection and an
#: unlisted key a handshake, so they are rarer).
WEIGHTS = {
    "random_bytes": 3.0,
    "extreme_request": 3.0,
    "request_before_hello": 2.0,
    "foreign_hello": 3.0,
    "multipart": 1.0,
    "wrong_type": 1.0,
    "oversized": 0.1,
    "unlisted_key": 0.05,
}
_ANSWERS = {protocol.ERROR: "error", protocol.READY: "ready", protocol.REPLY: "reply"}


class Fuzzer:
    """The hostile peer's sockets and its tally (kind → outcome → count)."""

    def __init__(
        self,
        scenario: Scenario,
        address: str,
        seed: int,
        keys: EdgeKeys | None = None,
        unlisted: EdgeKeys | None = None,
    ) -> None:
        bounds = scenario_bounds(scenario)
        self.frames = FrameMaker(
            scenario.name, bounds, largest_frame(bounds), np.random.default_rng(seed)
        )
        self.address = address
        self.keys = keys
        self.unlisted = unlisted
        self.context: zmq.Context[Any] = zmq.Context()
        self.peer, self.peer_events = self._dealer(keys)
        self.big, self.big_events = self._dealer(keys)
        self.tally: dict[str, Counter[str]] = {kind: Counter() for kind in WEIGHTS}
        self.stopping = False  # set by SIGTERM: the tally so far is printed

    def _dealer(self, keys: EdgeKeys | None) -> tuple[zmq.Socket[Any], zmq.Socket[Any]]:
        socket = self.context.socket(zmq.DEALER)
        socket.setsockopt(zmq.LINGER, 0)
        if keys is not None:
            curve_client(socket, keys)
        events = socket.get_monitor_socket()
        socket.connect(self.address)
        return socket, events

    def kinds(self) -> list[str]:
        return [k for k in WEIGHTS if k != "unlisted_key" or self.unlisted is not None]

    def run(self, seconds: float, frames: int, rate: float = 0.0) -> dict[str, dict[str, int]]:
        """Fuzz until ``seconds`` pass or ``frames`` are sent; the tally."""
        kinds = self.kinds()
        shares = np.asarray([WEIGHTS[k] for k in kinds])
        started = time.monotonic()
        for sent in range(frames):
            elapsed = time.monotonic() - started
            if elapsed >= seconds or self.stopping:
                break
            if rate > 0 and sent > rate * elapsed:
                time.sleep(min(sent / rate - elapsed, seconds - elapsed))
            kind = kinds[int(self.frames.rng.choice(len(kinds), p=shares / shares.sum()))]
            self.tally[kind]["sent"] += 1
            self.tally[kind][self.step(kind)] += 1
        return {kind: dict(counts) for kind, counts in self.tally.items() if counts}

    def step(self, kind: str) -> str:
        """Send one frame of ``kind``; what came of it."""
        frames = self.frames
        if kind == "oversized":
            self.big.send(frames.oversized())
            return self._oversized_outcome()
        if kind == "unlisted_key":
            return self._unlisted()
        if kind == "extreme_request":  # in a session, so that the bounds refuse it
            opened = self._ask([frames.hello()])
            if opened != "ready":
                return f"hello_{opened}"
            return self._ask([frames.extreme_request()])
        message = {
            "random_bytes": lambda: [frames.random_bytes()],
            "request_before_hello": lambda: [frames.request()],
            "foreign_hello": lambda: [frames.foreign_hello()],
            "multipart": frames.multipart,
            "wrong_type": lambda: [frames.wrong_type()],
        }[kind]()
        return self._ask(message)

    def _ask(self, message: list[bytes]) -> str:
        """Send ``message``; the type of the answer (or ``silent``)."""
        self.peer.send_multipart(message)
        if not self.peer.poll(int(ANSWER_TIMEOUT_S * 1000)):
            return "silent"
        frame = self.peer.recv()
        return _ANSWERS.get(frame[2] if len(frame) > 2 else -1, "other")

    def _oversized_outcome(self) -> str:
        """``dropped`` once the server closed the connection (and it is open again)."""
        if not _event(self.big_events, zmq.EVENT_DISCONNECTED):
            return "kept"
        if self.big.poll(0):
            return "answered"
        _event(self.big_events, zmq.EVENT_HANDSHAKE_SUCCEEDED)  # reconnected for the next
        return "dropped"

    def _unlisted(self) -> str:
        """A connection with a key the server does not list: refused at its handshake."""
        socket, events = self._dealer(self.unlisted)
        try:
            socket.send(self.frames.hello())
            refused = _event(events, zmq.EVENT_HANDSHAKE_FAILED_AUTH)
            answered = socket.poll(0)
            return "answered" if answered else ("refused" if refused else "no_event")
        finally:
            socket.disable_monitor()
            events.close(0)
            socket.close(0)

    def close(self) -> None:
        for socket, events in ((self.peer, self.peer_events), (self.big, self.big_events)):
            socket.disable_monitor()
            events.close(0)
            socket.close(0)
        self.context.term()


def _event(monitor: zmq.Socket[Any], wanted: int) -> bool:
    """Wait for the socket event ``wanted`` (others are skipped); False after the timeout."""
    deadline = time.monotonic() + ANSWER_TIMEOUT_S
    while (left := deadline - time.monotonic()) > 0:
        ready = monitor.poll(int(left * 1000) + 1)
        if ready and zmq.utils.monitor.recv_monitor_message(monitor)["event"] == wanted:
            return True
    return False


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m spo_des.tools.live_fuzz")
    parser.add_argument("scenario", type=Path, help="the scenario the server serves")
    parser.add_argument("address", help="the server's address, e.g. tcp://127.0.0.1:5555")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--frames", type=int, default=10**9, help="stop after N frames")
    parser.add_argument("--rate", type=float, default=0.0, help="at most R frames/s (0: lock step)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keys", type=Path, help="a listed edge's keys folder")
    parser.add_argument(
        "--unlisted-keys", type=Path, help="an edge folder the server does not list"
    )
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--out", type=Path, help="also write the tally as JSON here")
    args = parser.parse_args(argv)
    from spo_des.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    keys = load_edge_keys(args.keys) if args.keys else None
    unlisted = load_edge_keys(args.unlisted_keys) if args.unlisted_keys else None
    fuzzer = Fuzzer(scenario, args.address, args.seed, keys, unlisted)

    def stop(signum: int, frame: Any) -> None:
        fuzzer.stopping = True

    signal.signal(signal.SIGTERM, stop)
    print(f"fuzzing {args.address}", flush=True)
    started = time.monotonic()
    try:
        tally = fuzzer.run(args.seconds, args.frames, args.rate)
    finally:
        fuzzer.close()
    result = {"seconds": round(time.monotonic() - started, 3), "tally": tally}
    print(json.dumps(result), flush=True)
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
