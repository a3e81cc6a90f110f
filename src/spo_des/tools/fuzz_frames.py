"""The hostile frames of ``spo_des.tools.live_fuzz``: seeded, each breaking the protocol.

Every builder takes the fuzzer's generator and returns frames that ``spo-des serve``
must refuse (docs/live.md, "Security"): random bytes; requests whose header has an
extreme field (always at least one out of bounds) and pulls the session may not send;
requests before a hello; hellos for
other scenarios, points and strategies, or with bad weights; messages of several
frames; types an edge never sends; frames above the socket's largest message.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np

from spo_des.core.messages import Pull
from spo_des.live import protocol
from spo_des.live.session import PointBounds

_REQUEST = struct.Struct("<cBBBIHHHHqii")
_U16 = 65_535


class FrameMaker:
    """Builds valid and hostile frames for ``scenario`` (its bounds), drawing from ``rng``."""

    def __init__(
        self, name: str, bounds: dict[int, PointBounds], largest: int, rng: np.random.Generator
    ) -> None:
        self.name = name
        self.bounds = bounds
        self.largest = largest  # the server's largest legal frame
        self.rng = rng
        self.point = min(bounds)
        self.at = bounds[self.point]
        self.strategy = next(iter(self.at.strategies))

    # -- what a well-behaved edge sends ------------------------------------------------

    def hello_document(self) -> dict[str, Any]:
        return {
            "scenario": self.name,
            "point": self.point,
            "replicate": 0,
            "strategy": self.strategy,
            "predict_last": False,
            "weights": [1.0] * self.at.d_s,
        }

    def hello(self) -> bytes:
        return protocol.encode_control(protocol.HELLO, self.hello_document())

    def request(self, **fields: int) -> bytes:
        """A legal request (horizon 1..K, no queued actions) unless ``fields`` change it."""
        bound = self.at.strategies[self.strategy]
        values = {
            "flags": int(self.rng.integers(0, 32)) & self._legal_flags(),
            "request_id": int(self.rng.integers(0, 2**32)),
            "horizon": int(self.rng.integers(1, bound.horizon + 1)),
            "queued": 0,
            "d_s": self.at.d_s,
            "d_a": self.at.d_a,
            "obs_time_us": int(self.rng.integers(-(2**63), 2**63 - 1)),
            "start_tick": int(self.rng.integers(-(2**31), 2**31 - 1)),
            "label": int(self.rng.integers(-(2**31), 2**31 - 1)),
        }
        values.update(fields)
        # a header that claims more than the largest frame gets a short body (it lies)
        claimed = values["d_s"] + values["queued"] * values["d_a"]
        return self._request_frame(values, min(claimed, (self.largest - _REQUEST.size) // 4))

    def _request_frame(self, v: dict[str, int], body_floats: int, fill: float = 0.0) -> bytes:
        header = _REQUEST.pack(
            protocol.MAGIC, protocol.VERSION, protocol.REQUEST, v["flags"], v["request_id"],
            v["horizon"], v["queued"], v["d_s"], v["d_a"], v["obs_time_us"], v["start_tick"],
            v["label"],
        )  # fmt: skip
        body = (self.rng.normal(size=body_floats) * 0.1).astype("<f4")
        if fill:
            body[int(self.rng.integers(0, max(1, body_floats)))] = fill
        return header + body.tobytes()

    def _legal_flags(self) -> int:
        """The flag bits this session's strategy may set (the pull bits if it pulls)."""
        if self.at.strategies[self.strategy].pulls:
            return protocol.REQUEST_FLAGS
        return protocol.REQUEST_FLAGS & ~protocol.PULL_FLAGS

    def pick(self, options: list[Any]) -> Any:
        """One of ``options``, whatever their types."""
        return options[int(self.rng.integers(0, len(options)))]

    # -- what the server must refuse ---------------------------------------------------

    def random_bytes(self) -> bytes:
        """Random bytes, some behind a valid magic and version (never a bye's type)."""
        size = int(self.rng.integers(0, 300))
        frame = bytearray(self.rng.integers(0, 256, size=size, dtype=np.uint8).tobytes())
        if size >= 3 and self.rng.random() < 0.5:
            frame[:2] = protocol.MAGIC + bytes([protocol.VERSION])
        if frame[:2] == protocol.MAGIC + bytes([protocol.VERSION]) and frame[2:3] == b"\x05":
            frame[2] = protocol.HELLO  # a bye has no answer; a garbled hello has one
        return bytes(frame)

    def extreme_request(self) -> bytes:
        """A request with at least one header field out of bounds, or a lying body."""
        bound = self.at.strategies[self.strategy]
        choice = int(self.rng.integers(0, 9))
        if choice == 0:
            return self.request(horizon=self.pick([0, bound.horizon + 1, _U16]))
        if choice == 1:
            return self.request(queued=int(self.rng.integers(bound.queued + 1, _U16 + 1)))
        if choice == 2:
            wrong = [0, self.at.d_s - 1, self.at.d_s + 1, _U16]
            return self.request(d_s=self.pick(wrong))
        if choice == 3:
            return self.request(d_a=self.pick([0, self.at.d_a + 1, _U16]))
        if choice == 4:  # a bit this protocol does not define, or one the strategy may not set
            illegal = [bit for bit in (1 << i for i in range(8)) if not bit & self._legal_flags()]
            return self.request(flags=int(self.rng.integers(0, 256)) | self.pick(illegal))
        if choice == 5:  # a body that is not the header's size
            frame = self.request()
            cut = int(self.rng.integers(1, 100))
            return frame[:-cut] if self.rng.random() < 0.5 else frame + bytes(cut)
        if choice == 6:  # a value that is not finite
            values = {"flags": 0, "request_id": 1, "horizon": 1, "queued": 0,
                      "d_s": self.at.d_s, "d_a": self.at.d_a, "obs_time_us": 0,
                      "start_tick": -1, "label": 0}  # fmt: skip
            fill = self.pick([np.nan, np.inf, -np.inf])
            return self._request_frame(values, self.at.d_s, fill)
        if choice == 8:
            return self.bad_pull()
        return self.request(
            horizon=_U16, queued=_U16, d_s=_U16, d_a=_U16, flags=255
        )  # every field at once: the 17 GB request of a lying header

    def bad_pull(self) -> bytes:
        """A pull the session may not send: from a strategy that does not pull, or (from
        one that does) with a flag, a padding byte set, or a body."""
        pull = bytearray(protocol.encode_pull(Pull(0, int(self.rng.integers(0, 2**62)))))
        broken = int(self.rng.integers(0, 3))
        if not self.at.strategies[self.strategy].pulls and self.rng.random() < 0.5:
            return bytes(pull)  # well formed, but this session's strategy does not pull
        if broken == 0:
            pull[3] = int(self.rng.integers(1, 256))
        elif broken == 1:
            pull[int(self.rng.integers(12, 32))] = int(self.rng.integers(1, 256))
        else:
            pull += bytes(int(self.rng.integers(1, 100)))
        return bytes(pull)

    def foreign_hello(self) -> bytes:
        """A hello the server must refuse: another scenario, point or strategy, bad fields."""
        document: Any = self.hello_document()
        choice = int(self.rng.integers(0, 12))
        if choice == 0:
            document["scenario"] = self.name + "_other"
        elif choice == 1:
            document["point"] = self.pick([-1, max(self.bounds) + 1, 10**12, "0", True, 0.5])
        elif choice == 2:
            document["strategy"] = self.pick(["no_such_strategy", 3, None])
        elif choice == 3:
            document["replicate"] = self.pick([-1, 2**31, "r", False])
        elif choice == 4:
            document["predict_last"] = self.pick([0, 1, "yes", None])
        elif choice == 5:  # the stranger: three weights where the task has d_s
            document["weights"] = [1.0] * self.pick([0, 3, self.at.d_s + 1])
        elif choice == 6:
            document["weights"][0] = self.pick([0.0, -1.0, 1e400, "1"])
        elif choice == 7:
            document["extra"] = 1
        elif choice == 8:
            del document[self.pick(list(document))]
        elif choice == 9:
            document = self.pick([[], 3, "hello", None])
        elif choice == 10:  # nested past the JSON parser's recursion limit
            return _control(protocol.HELLO, b"[" * 5000 + b"]" * 5000)
        else:  # not UTF-8, or not JSON
            return _control(protocol.HELLO, self.pick([b"\xff\xfe{", b"{'a': 1}", b""]))
        return _control(protocol.HELLO, json.dumps(_plain(document)).encode())

    def wrong_type(self) -> bytes:
        """A control message of a type an edge never sends."""
        kind = self.pick([0, protocol.READY, protocol.REPLY, protocol.ERROR, 8, 255])
        return _control(kind, b"{}")

    def multipart(self) -> list[bytes]:
        return [self.hello(), *(self.random_bytes() for _ in range(int(self.rng.integers(1, 3))))]

    def oversized(self) -> bytes:
        """A frame above the largest legal one, with a request's header in front."""
        size = self.largest + self.pick([1, 1000, 1_000_000])
        return self.request()[:32] + bytes(size - 32)


def _control(kind: int, body: bytes) -> bytes:
    return struct.pack("<cBBB", protocol.MAGIC, protocol.VERSION, kind, 0) + body


def _plain(value: Any) -> Any:
    """numpy scalars as JSON's own."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value.item() if isinstance(value, np.generic) else value
