"""The edge's end of the live connection: one ZeroMQ DEALER socket to the cloud's ROUTER.

ZeroMQ reconnects by itself and never tells the sender that a peer is gone, so the
connection watches its own socket: a socket monitor reports the TCP connection closing
(a server that exits or is killed), and ZMTP heartbeats close it when a server stops
answering while its process lives on (hung, stopped). Either way the connection is
marked ``lost`` with the reason, and the edge stops sending (docs/live.md, "When the
server dies").
"""

from __future__ import annotations

import time
from typing import Any

import zmq
import zmq.utils.monitor

from spo_des.live import protocol

#: ZMTP heartbeats: a ping every interval; no traffic for the timeout closes the link.
HEARTBEAT_IVL_MS = 250
HEARTBEAT_TIMEOUT_MS = 1000


class ServerLost(RuntimeError):
    """The cloud server went away (or answered with an error) during a live episode."""


class Connection:
    """A connection to ``address``; ``poll`` returns the frames that arrived."""

    def __init__(self, address: str, context: zmq.Context[Any] | None = None) -> None:
        self.address = address
        self.context = context or zmq.Context.instance()
        self.socket = self.context.socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.HEARTBEAT_IVL, HEARTBEAT_IVL_MS)
        self.socket.setsockopt(zmq.HEARTBEAT_TIMEOUT, HEARTBEAT_TIMEOUT_MS)
        events = zmq.EVENT_CONNECTED | zmq.EVENT_DISCONNECTED | zmq.EVENT_CONNECT_RETRIED
        self.monitor = self.socket.get_monitor_socket(events)
        self.socket.connect(address)
        self.poller = zmq.Poller()
        self.poller.register(self.socket, zmq.POLLIN)
        self.poller.register(self.monitor, zmq.POLLIN)
        self.connected = False
        self.lost = ""  # why the server is gone; "" while it is there

    def send(self, frame: bytes) -> bool:
        """Send one message; False (nothing sent) once the server is lost."""
        if self.lost:
            return False
        self.socket.send(frame, copy=False)
        return True

    def poll(self, timeout_ms: int) -> list[bytes]:
        """Frames that arrived within ``timeout_ms`` (0: only those already here)."""
        frames: list[bytes] = []
        events = dict(self.poller.poll(timeout_ms))
        if self.monitor in events:
            self._read_monitor()
        if self.socket in events:
            while True:
                try:
                    frames.append(self.socket.recv(zmq.NOBLOCK))
                except zmq.Again:
                    break
        return frames

    def _read_monitor(self) -> None:
        while True:
            try:
                event = zmq.utils.monitor.recv_monitor_message(self.monitor, zmq.NOBLOCK)
            except zmq.Again:
                return
            if event["event"] == zmq.EVENT_CONNECTED:
                self.connected = True
            elif event["event"] == zmq.EVENT_DISCONNECTED and not self.lost:
                self.lost = f"the connection to the cloud server at {self.address} closed"
            elif event["event"] == zmq.EVENT_CONNECT_RETRIED and not self.connected:
                # A first connection that failed at once (TCP's refusal): nothing listens.
                self.lost = self.lost or (
                    f"the cloud server at {self.address} refused the connection"
                    " (is spo-des serve running there?)"
                )

    def request_reply(self, kind: int, document: dict[str, Any], timeout_s: float) -> bytes:
        """Send a control message and wait for the server's answer (READY or ERROR)."""
        self.send(protocol.encode_control(kind, document))
        deadline = time.monotonic() + timeout_s
        while True:
            left_ms = int((deadline - time.monotonic()) * 1000)
            if left_ms <= 0:
                raise ServerLost(
                    f"no cloud server answered at {self.address} within {timeout_s:g} s "
                    "(is `spo-des serve` running there?)"
                )
            for frame in self.poll(min(left_ms, 100)):
                if protocol.message_type(frame) == protocol.ERROR:
                    raise ServerLost(f"the cloud server: {protocol.decode_control(frame)['error']}")
                if protocol.message_type(frame) == protocol.READY:
                    return frame
            if self.lost:
                raise ServerLost(self.lost)

    def close(self) -> None:
        self.socket.disable_monitor()
        self.monitor.close(0)
        self.socket.close(0)


def check_server(address: str, within_s: float = 2.0) -> None:
    """ServerLost at once when the connection to ``address`` is refused; returns when it
    is made, or after ``within_s`` (a far host may take longer: the hello waits for it)."""
    connection = Connection(address)
    try:
        deadline = time.monotonic() + within_s
        while not (connection.connected or connection.lost) and time.monotonic() < deadline:
            connection.poll(50)
    finally:
        connection.close()
    if connection.lost:
        raise ServerLost(connection.lost)
