"""Who may use a live server: loopback by default, CURVE keys for edges on other machines.

``spo-des keys DIR [--edges NAME ...]`` writes one folder per machine (docs/live.md,
"Security"):

- ``DIR/server/``: the server's pair (``server.key``, ``server.key_secret``) and the
  public key of every edge it admits (``edges/NAME.key``): copy it to the cloud host
  and run ``spo-des serve … --keys DIR/server``;
- ``DIR/NAME/``: edge NAME's pair (``edge.key``, ``edge.key_secret``) and the server's
  public key (``server.key``): copy it to robot NAME and run ``spo-des live … --keys
  DIR/NAME``.

The server's ZeroMQ authenticator (ZAP) admits a connection only if its client key is
one of ``edges/*.key``; any other is refused at the handshake, before it can send a
frame, and logged once per key. CURVE also encrypts the link.
"""

from __future__ import annotations

import ipaddress
import logging
import os
import re
import shutil
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

log = logging.getLogger(__name__)

SERVER_FOLDER = "server"
EDGES_FOLDER = "edges"
DEFAULT_EDGES = ("edge",)
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
#: Refused client keys remembered (each is logged once), oldest forgotten first.
REMEMBERED_KEYS = 4096
#: What CURVE adds to a frame on the wire, which ``MAXMSGSIZE`` counts: the MESSAGE
#: command's name (8 bytes), its nonce (8), the box's tag (16) and a flags byte.
CURVE_FRAME_OVERHEAD = 33


class KeysError(ValueError):
    """A keys folder that cannot be used; the message names the file."""


@dataclass(frozen=True)
class ServerKeys:
    public: bytes
    secret: bytes
    edges: dict[bytes, str]  # each admitted client's public key (Z85) and its name
    folder: Path


@dataclass(frozen=True)
class EdgeKeys:
    public: bytes
    secret: bytes
    server: bytes  # the server's public key


def make_keys(root: Path, edges: Sequence[str] = DEFAULT_EDGES) -> list[Path]:
    """Write the server's pair (once) and one pair per new edge; the folders written."""
    for name in edges:
        if not _NAME.fullmatch(name) or name == SERVER_FOLDER:
            raise KeysError(f"edge name {name!r}: use letters, digits, '_', '-' or '.', not "
                            f"{SERVER_FOLDER!r}")  # fmt: skip
        if (root / name).exists() or (root / SERVER_FOLDER / EDGES_FOLDER / f"{name}.key").exists():
            raise KeysError(f"{root / name}: edge {name!r} has keys already")
    server = root / SERVER_FOLDER
    written = []
    if not (server / "server.key_secret").exists():
        _private_folder(server)
        zmq.auth.create_certificates(server, "server")
        os.chmod(server / "server.key_secret", 0o600)
        written.append(server)
    _private_folder(server / EDGES_FOLDER)
    for name in edges:
        folder = root / name
        _private_folder(folder)
        zmq.auth.create_certificates(folder, "edge")
        os.chmod(folder / "edge.key_secret", 0o600)
        shutil.copyfile(server / "server.key", folder / "server.key")
        shutil.copyfile(folder / "edge.key", server / EDGES_FOLDER / f"{name}.key")
        written.append(folder)
    return written


def _private_folder(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)
    os.chmod(path, 0o700)


def load_server_keys(folder: Path) -> ServerKeys:
    """The server's pair and its admitted edges, from a ``DIR/server`` folder."""
    public, secret = _pair(folder / "server.key_secret")
    edges = {}
    listed = folder / EDGES_FOLDER
    if not listed.is_dir():
        raise KeysError(f"{listed}: no such folder (the admitted edges' public keys go there)")
    for path in sorted(listed.glob("*.key")):
        edges[_public(path)] = path.stem
    if not edges:
        raise KeysError(f"{listed}: no edge's public key (*.key) is listed; no edge could connect")
    return ServerKeys(public, secret, edges, folder)


def load_edge_keys(folder: Path) -> EdgeKeys:
    """An edge's pair and the server's public key, from a ``DIR/NAME`` folder."""
    public, secret = _pair(folder / "edge.key_secret")
    return EdgeKeys(public, secret, _public(folder / "server.key"))


def _pair(path: Path) -> tuple[bytes, bytes]:
    public, secret = _load(path)
    if secret is None:
        raise KeysError(f"{path}: holds no secret key")
    return public, secret


def _public(path: Path) -> bytes:
    return _load(path)[0]


def _load(path: Path) -> tuple[bytes, bytes | None]:
    if not path.is_file():
        raise KeysError(f"{path}: no such file (make keys with `spo-des keys DIR`)")
    try:
        return zmq.auth.load_certificate(path)
    except (ValueError, OSError) as error:
        raise KeysError(f"{path}: not a ZeroMQ certificate ({error})") from None


def is_local(address: str) -> bool:
    """Whether a bind address is reachable from this machine only (loopback, ipc, inproc)."""
    transport, _, rest = address.partition("://")
    if transport in ("ipc", "inproc"):
        return True
    if transport != "tcp":
        return False
    host = rest.rsplit(":", 1)[0].strip("[]")
    if host in ("localhost", "lo"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class EdgeList:
    """The authenticator's credentials check: admits the listed keys, logs each refused
    key once (the ZAP thread calls ``callback`` at every handshake)."""

    def __init__(self, keys: ServerKeys) -> None:
        self.keys = keys
        self.refused = 0  # handshakes refused
        self._lock = threading.Lock()
        self._seen: OrderedDict[bytes, None] = OrderedDict()

    def callback(self, domain: str, key: bytes) -> bool:
        if key in self.keys.edges:
            return True
        with self._lock:
            self.refused += 1
            if key in self._seen:
                return False
            self._seen[key] = None
            if len(self._seen) > REMEMBERED_KEYS:
                self._seen.popitem(last=False)
        log.warning(
            "refused a connection whose key %s is not listed in %s (logged once per key)",
            key.decode(errors="replace"), self.keys.folder / EDGES_FOLDER,
        )  # fmt: skip
        return False


def start_authenticator(context: zmq.Context[Any], keys: ServerKeys) -> tuple[Any, EdgeList]:
    """A ZAP authenticator in a thread of ``context``, admitting ``keys.edges`` only."""
    authenticator = ThreadAuthenticator(context, log=logging.getLogger("zmq.auth"))
    authenticator.start()
    edges = EdgeList(keys)
    authenticator.configure_curve_callback("*", credentials_provider=edges)
    return authenticator, edges


def curve_server(socket: zmq.Socket[Any], keys: ServerKeys) -> None:
    """Make ``socket`` (before it binds) a CURVE server with the server's pair."""
    socket.curve_secretkey = keys.secret
    socket.curve_publickey = keys.public
    socket.curve_server = True


def curve_client(socket: zmq.Socket[Any], keys: EdgeKeys) -> None:
    """Make ``socket`` (before it connects) a CURVE client of the server's key."""
    socket.curve_secretkey = keys.secret
    socket.curve_publickey = keys.public
    socket.curve_serverkey = keys.server


#: ZMTP's reasons a handshake failed (libzmq's ZMQ_PROTOCOL_ERROR_ZMTP_*), as logged.
_PROTOCOL_ERRORS = {
    0x11000001: "a cryptographic error: it does not hold this server's public key",
    0x11000002: "a mechanism mismatch: one side uses CURVE keys, the other does not",
}


class HandshakeLog:
    """Watches a server socket's handshakes: counts the failed ones, logs each reason once.

    Refused client keys are the authenticator's (``EdgeList``); this sees the rest: a
    peer without CURVE at a server with keys (or the reverse), or with another server's
    public key.
    """

    EVENTS = zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL

    def __init__(self, socket: zmq.Socket[Any]) -> None:
        self.socket = socket
        self.monitor = socket.get_monitor_socket(self.EVENTS)
        self.failed = 0
        self._logged: set[int] = set()

    def read(self) -> None:
        """Take the events waiting on the monitor socket."""
        import zmq.utils.monitor

        while True:
            try:
                event = zmq.utils.monitor.recv_monitor_message(self.monitor, zmq.NOBLOCK)
            except zmq.Again:
                return
            self.failed += 1
            value = int(event["value"])
            if value in self._logged:
                continue
            self._logged.add(value)
            reason = _PROTOCOL_ERRORS.get(value, f"ZeroMQ's reason 0x{value:x}")
            log.warning("a peer failed the handshake: %s (logged once per reason)", reason)

    def close(self) -> None:
        self.socket.disable_monitor()
        self.monitor.close(0)
