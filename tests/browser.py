"""A headless Chromium driven over its DevTools pipe, with the standard library only.

``chromium --remote-debugging-pipe`` reads DevTools Protocol commands (JSON, each ended
by a NUL byte) from file descriptor 3 and writes replies and events to descriptor 4, so
no driver package and no network port are needed. ``open_page`` loads a page at a
viewport size and says what a reader's browser would show: whether every image
decoded, how wide the page and its images are, and every URL the page asked for.

``python tests/browser.py REPORT.html OUT.png [WIDTH HEIGHT]`` writes a screenshot (the
one in docs/report.md).
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The Debian package's name first; other distributions name it otherwise.
NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: A closed machine: nothing in the background may reach for the network.
FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps", "--disable-extensions", "--mute-audio",
    "--remote-debugging-pipe", "about:blank",
)  # fmt: skip
PATIENCE_S = 120.0
#: What the page reports once loaded: its images, its width and the viewport's.
MEASURE = """JSON.stringify({
  images: Array.from(document.images).map(i => ({complete: i.complete,
    natural: i.naturalWidth, shown: i.getBoundingClientRect().width})),
  page: document.scrollingElement.scrollWidth, viewport: window.innerWidth})"""


#: Run first in the child: the pipe's ends moved to descriptors 3 and 4, then chromium.
_AT_3_AND_4 = (
    "import os, sys; os.dup2(int(sys.argv[1]), 3); os.dup2(int(sys.argv[2]), 4); "
    "os.execv(sys.argv[3], sys.argv[3:])"
)


def find_chromium() -> str | None:
    for name in NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


@dataclass
class Page:
    """What a loaded page showed at one viewport."""

    images: list[dict[str, Any]]
    page_width: int
    viewport_width: int
    requests: list[str] = field(default_factory=list)
    screenshot: bytes = b""


class Chromium:
    """One headless browser process; ``close`` (or the ``with`` block) ends it."""

    def __init__(self, binary: str) -> None:
        self._profile = tempfile.TemporaryDirectory(prefix="spo-des-chromium-")
        reading, self._send = os.pipe()
        self._receive, writing = os.pipe()
        # Above 9, so that moving them to 3 and 4 cannot close one of them.
        to_browser, from_browser = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (reading, writing))
        os.close(reading)
        os.close(writing)
        command = [binary, *FLAGS[:-1], f"--user-data-dir={self._profile.name}", FLAGS[-1]]
        self._process = subprocess.Popen(
            [sys.executable, "-c", _AT_3_AND_4, str(to_browser), str(from_browser), *command],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(to_browser, from_browser),
        )  # fmt: skip
        os.close(to_browser)
        os.close(from_browser)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def command(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        """Send one command and wait for its reply (events that come first are kept)."""
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._send, json.dumps(message).encode() + b"\0")
        while True:
            reply = self._read()
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                result: dict[str, Any] = reply.get("result", {})
                return result
            self.events.append(reply)

    def wait_for(self, method: str) -> dict[str, Any]:
        for index, event in enumerate(self.events):
            if event.get("method") == method:
                return self.events.pop(index)
        while True:
            event = self._read()
            if event.get("method") == method:
                return event
            self.events.append(event)

    def _read(self) -> dict[str, Any]:
        deadline = time.monotonic() + PATIENCE_S
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self._receive], [], [], max(left, 0))
            if not ready:
                raise TimeoutError(f"chromium said nothing for {PATIENCE_S:g} s")
            chunk = os.read(self._receive, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium exited ({self._process.poll()})")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        parsed: dict[str, Any] = json.loads(message)
        return parsed

    def close(self) -> None:
        if self._process.poll() is None:
            with contextlib.suppress(RuntimeError, TimeoutError, OSError):
                self.command("Browser.close")
            try:
                self._process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        for fd in (self._send, self._receive):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._profile.cleanup()

    def open_page(self, path: Path, width: int, height: int, *, mobile: bool) -> Page:
        """Load ``path`` at a ``width`` × ``height`` viewport (a phone's when ``mobile``)."""
        target = self.command("Target.createTarget", url="about:blank")["targetId"]
        session = self.command("Target.attachToTarget", targetId=target, flatten=True)
        sid = session["sessionId"]
        for domain in ("Page.enable", "Network.enable", "Runtime.enable"):
            self.command(domain, sid)
        self.command("Emulation.setDeviceMetricsOverride", sid, width=width, height=height,
                     deviceScaleFactor=1, mobile=mobile)  # fmt: skip
        self.events.clear()
        self.command("Page.navigate", sid, url=path.resolve().as_uri())
        self.wait_for("Page.loadEventFired")
        measured = self.command("Runtime.evaluate", sid, expression=MEASURE, returnByValue=True)
        values = json.loads(measured["result"]["value"])
        shot = self.command("Page.captureScreenshot", sid, format="png")
        requests = [e["params"]["request"]["url"] for e in self.events
                    if e.get("method") == "Network.requestWillBeSent"]  # fmt: skip
        self.command("Target.closeTarget", targetId=target)
        return Page(values["images"], values["page"], values["viewport"], requests,
                    base64.b64decode(shot["data"]))  # fmt: skip


def main(argv: list[str]) -> int:
    page, out = Path(argv[0]), Path(argv[1])
    width, height = (int(argv[2]), int(argv[3])) if len(argv) > 3 else (1280, 800)
    binary = find_chromium()
    if binary is None:
        print("no chromium found", file=sys.stderr)
        return 1
    with Chromium(binary) as browser:
        shown = browser.open_page(page, width, height, mobile=width < 600)
    out.write_bytes(shown.screenshot)
    print(f"{out}: {width}x{height}, {len(shown.images)} images")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
