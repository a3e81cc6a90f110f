"""Live mode's wire format (docs/live.md, "Wire format"): float32 arrays behind a 32-byte header.

A data message is one ZeroMQ frame: a fixed little-endian header packed with
``struct``, then the float32 arrays, row-major. A request is ``32 + 4·(d_s + q·d_a)``
bytes and a reply ``32 + 4·(n_s·d_s + K·d_a)`` bytes (n_s = K, or K + 1 with the state
after the last action), the sizes the DES charges its links (design.md §2.7); a pull
(async inference's ``GetActions``) is its 32-byte header alone. Control messages
(hello, ready, bye, error) are rare and carry a JSON object of at most
``MAX_CONTROL_BYTES`` after a 4-byte header.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from spo_des.core.messages import MESSAGE_HEADER_BYTES, Pull, Request
from spo_des.models.protocols import FloatArray

VERSION = 1
MAGIC = b"S"

# message types
HELLO = 1  # edge → cloud: an episode begins (JSON: scenario point, key, weights…)
READY = 2  # cloud → edge: the models are loaded
REQUEST = 3  # edge → cloud: an observation and a horizon
REPLY = 4  # cloud → edge: the predicted chunk
BYE = 5  # edge → cloud: the episode ended
ERROR = 6  # cloud → edge: the cloud cannot serve (JSON: message)
PULL = 7  # edge → cloud: LeRobot's GetActions, serve the waiting observation (header only)

_FROM_HOLD, _ROLLOUT, _AWAITS_PULL, _FROM_REST, _MUST_GO = 1, 2, 4, 8, 16
#: every flag bit a request may set; any other bit is refused
REQUEST_FLAGS = _FROM_HOLD | _ROLLOUT | _AWAITS_PULL | _FROM_REST | _MUST_GO
#: the bits only a strategy that pulls (LeRobot's async inference) may set
PULL_FLAGS = _AWAITS_PULL | _MUST_GO
_POST_STATE = 1

#: The largest JSON document a control message may carry (bytes, after its header).
MAX_CONTROL_BYTES = 16_384
#: An error message's text is cut to this many characters.
MAX_ERROR_CHARS = 1000

#: magic, version, type, flags, request id, horizon, queued rows, d_s, d_a, observation
#: time (µs), start tick, label
_REQUEST = struct.Struct("<cBBBIHHHHqii")
#: magic, version, type, flags, request id, horizon, state rows, d_s, d_a, service µs,
#: queue µs, batch size, 6 bytes of padding
_REPLY = struct.Struct("<cBBBIHHHHIIH6x")
_CONTROL = struct.Struct("<cBBB")
CONTROL_HEADER_BYTES = _CONTROL.size
#: magic, version, type, flags, sent time (µs), 20 bytes of padding
_PULL = struct.Struct("<cBBBq20x")
PULL_BYTES = _PULL.size
assert _REQUEST.size == _REPLY.size == _PULL.size == MESSAGE_HEADER_BYTES


class ProtocolError(ValueError):
    """A frame that is not a message of this protocol (or not of its version)."""


def message_type(frame: bytes) -> int:
    """The type of a frame, after checking its magic byte and version."""
    if len(frame) < _CONTROL.size or frame[:1] != MAGIC:
        raise ProtocolError(f"not an spo-des live message ({len(frame)} bytes)")
    if frame[1] != VERSION:
        raise ProtocolError(f"protocol version {frame[1]}, this side speaks {VERSION}")
    return frame[2]


def encode_control(kind: int, document: dict[str, Any]) -> bytes:
    body = json.dumps(document, allow_nan=False).encode()
    if len(body) > MAX_CONTROL_BYTES:
        raise ValueError(f"a {len(body)}-byte control document (at most {MAX_CONTROL_BYTES})")
    return _CONTROL.pack(MAGIC, VERSION, kind, 0) + body


def error_frame(message: str) -> bytes:
    """An ``error`` message (its text cut to ``MAX_ERROR_CHARS``)."""
    return encode_control(ERROR, {"error": message[:MAX_ERROR_CHARS]})


def decode_control(frame: bytes) -> dict[str, Any]:
    """The JSON object of a control message (at most ``MAX_CONTROL_BYTES``, UTF-8)."""
    size = len(frame) - _CONTROL.size
    if size > MAX_CONTROL_BYTES:
        raise ProtocolError(f"a {size}-byte control document (at most {MAX_CONTROL_BYTES})")
    try:
        document = json.loads(frame[_CONTROL.size :].decode(), parse_constant=_no_constant)
    except (ValueError, RecursionError) as error:
        raise ProtocolError(f"a control document that is not JSON ({error})") from None
    if not isinstance(document, dict):
        raise ProtocolError("a control message carries a JSON object")
    return document


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def encode_request(request: Request, d_a: int) -> bytes:
    """The frame of ``request`` from an edge whose actions are ``d_a`` long."""
    obs = np.asarray(request.observation, dtype="<f4")
    queued = (
        np.zeros((0, d_a), dtype="<f4")
        if request.queued_actions is None
        else np.asarray(request.queued_actions, dtype="<f4")
    )
    if queued.ndim != 2 or queued.shape[1] != d_a:
        raise ValueError(f"queued actions of shape {queued.shape}, expected (q, {d_a})")
    flags = (
        (_FROM_HOLD if request.from_hold else 0)
        | (_ROLLOUT if request.rollout else 0)
        | (_AWAITS_PULL if request.awaits_pull else 0)
        | (_FROM_REST if request.from_rest else 0)
        | (_MUST_GO if request.must_go else 0)
    )
    header = _REQUEST.pack(
        MAGIC, VERSION, REQUEST, flags, request.request_id, request.horizon,
        int(queued.shape[0]), int(obs.shape[0]), d_a,
        request.obs_time_us, request.start_tick, request.label,
    )  # fmt: skip
    return header + obs.tobytes() + queued.tobytes()


@dataclass(frozen=True)
class RequestHeader:
    """A request's header fields, read before its body so that they can be checked first."""

    flags: int
    request_id: int
    horizon: int
    queued: int  # rows of queued actions
    d_s: int
    d_a: int
    obs_time_us: int
    start_tick: int
    label: int

    def frame_bytes(self) -> int:
        """The size of the frame this header describes."""
        return request_bytes(self.d_s, self.d_a, self.queued)


def request_bytes(d_s: int, d_a: int, queued: int) -> int:
    """A request's size: the header, the observation, the queued actions."""
    return _REQUEST.size + 4 * (d_s + queued * d_a)


def request_header(frame: bytes) -> RequestHeader:
    """The header of a request frame (its type and size not yet matched to the body)."""
    fields = _unpack(_REQUEST, frame, REQUEST)
    return RequestHeader(*fields[3:])


def decode_request(frame: bytes, robot: int = 0) -> Request:
    """The request a frame carries (as float64 arrays, the models' dtype)."""
    head = request_header(frame)
    d_s, d_a, n_queued, flags = head.d_s, head.d_a, head.queued, head.flags
    body = _floats(frame, _REQUEST.size, d_s + n_queued * d_a)
    return Request(
        head.request_id,
        head.obs_time_us,
        body[:d_s].astype(np.float64),
        head.horizon,
        bool(flags & _FROM_HOLD),
        bool(flags & _ROLLOUT),
        queued_actions=body[d_s:].reshape(n_queued, d_a).astype(np.float64) if n_queued else None,
        start_tick=head.start_tick,
        awaits_pull=bool(flags & _AWAITS_PULL),
        must_go=bool(flags & _MUST_GO),
        robot=robot,
        label=head.label,
        from_rest=bool(flags & _FROM_REST),
    )


def encode_pull(pull: Pull) -> bytes:
    """A pull is its header alone, the size the DES charges it (design.md §2.7)."""
    return _PULL.pack(MAGIC, VERSION, PULL, 0, pull.sent_us)


def decode_pull(frame: bytes, robot: int = 0) -> Pull:
    """The pull a frame carries: its header alone, with no flag set and zero padding."""
    fields = _unpack(_PULL, frame, PULL)
    if len(frame) != _PULL.size:
        raise ProtocolError(f"a {len(frame)}-byte pull, expected {_PULL.size}")
    if fields[3] != 0:
        raise ProtocolError(f"a pull with flags 0x{fields[3]:02x}; a pull sets none")
    if any(frame[_PULL.size - 20 :]):
        raise ProtocolError("a pull whose padding is not zero")
    return Pull(robot, fields[4])


@dataclass(frozen=True)
class Reply:
    """A decoded reply: the chunk's arrays and what the cloud measured serving it."""

    request_id: int
    states: FloatArray
    actions: FloatArray
    service_us: int  # wall µs of the real compute (the whole batch's, if batched)
    queue_us: int  # wall µs it waited for a free slot
    batch: int  # requests served together


def encode_reply(
    request_id: int,
    states: FloatArray,
    actions: FloatArray,
    *,
    service_us: int,
    queue_us: int,
    batch: int,
) -> bytes:
    s = np.asarray(states, dtype="<f4")
    a = np.asarray(actions, dtype="<f4")
    flags = _POST_STATE if s.shape[0] > a.shape[0] else 0
    header = _REPLY.pack(
        MAGIC, VERSION, REPLY, flags, request_id, a.shape[0], s.shape[0], s.shape[1],
        a.shape[1], min(service_us, 2**32 - 1), min(queue_us, 2**32 - 1), batch,
    )  # fmt: skip
    return header + s.tobytes() + a.tobytes()


def decode_reply(frame: bytes) -> Reply:
    fields = _unpack(_REPLY, frame, REPLY)
    request_id, horizon, n_states, d_s, d_a, service_us, queue_us, batch = fields[4:]
    body = _floats(frame, _REPLY.size, n_states * d_s + horizon * d_a)
    states = body[: n_states * d_s].reshape(n_states, d_s).astype(np.float64)
    actions = body[n_states * d_s :].reshape(horizon, d_a).astype(np.float64)
    return Reply(request_id, states, actions, service_us, queue_us, batch)


def reply_bytes(d_s: int, d_a: int, horizon: int, post_state: bool) -> int:
    """A reply's size: the header, K (or K + 1) states, K actions."""
    return _REPLY.size + 4 * ((horizon + int(post_state)) * d_s + horizon * d_a)


def _unpack(layout: struct.Struct, frame: bytes, kind: int) -> tuple[Any, ...]:
    if message_type(frame) != kind:
        raise ProtocolError(f"expected a message of type {kind}, got {frame[2]}")
    if len(frame) < layout.size:
        raise ProtocolError(f"a {len(frame)}-byte frame; its header alone is {layout.size}")
    return layout.unpack_from(frame)


def _floats(frame: bytes, offset: int, count: int) -> FloatArray:
    if len(frame) != offset + 4 * count:
        raise ProtocolError(f"a {len(frame)}-byte frame, its header says {offset + 4 * count}")
    return np.frombuffer(frame, dtype="<f4", count=count, offset=offset)
