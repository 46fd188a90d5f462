"""Headless Chromium driven over the DevTools protocol (CDP), standard library only.

It starts Chromium in its own process group with a fresh profile, drives one page over a
WebSocket (the small subset of RFC 6455 that one local client needs), evaluates scripts,
takes screenshots and kills the whole process group on exit.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from tests.support.processes import Managed, kill_matching, process_tree, wait_gone
from testbed.recording.viewer import stop_process_group

# Flags that render WebGL on the CPU in a container: no sandbox (root, no user namespaces),
# ANGLE on SwiftShader for WebGL, and nothing that phones home or updates itself.
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-quic",
    "--mute-audio",
    "--remote-debugging-port=0",
)
CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")

class ViewerBrowserError(RuntimeError):
    """The browser, the DevTools connection, a page script or a served command failed."""


def find_chromium(candidates=CHROMIUM_CANDIDATES) -> str | None:
    """The first Chromium executable among ``candidates`` (paths or names on $PATH), or None."""
    for c in candidates:
        found = c if os.path.isabs(c) and os.access(c, os.X_OK) else shutil.which(c)
        if found:
            return found
    return None


class _WebSocket:
    """The client side of RFC 6455 that the DevTools endpoint needs: masked text frames out,
    text frames (possibly fragmented) in, pings answered."""

    _GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"

    def __init__(self, url: str, timeout_s: float):
        if not url.startswith("ws://"):
            raise ValueError(f"url {url!r} must start with ws:// (the DevTools endpoint is plain HTTP)")
        hostport, _, path = url[len("ws://"):].partition("/")
        host, _, port = hostport.partition(":")
        self._sock = socket.create_connection((host, int(port or 80)), timeout=timeout_s)
        key = base64.b64encode(os.urandom(16)).decode()
        self._sock.sendall((f"GET /{path} HTTP/1.1\r\nHost: {hostport}\r\nUpgrade: websocket\r\n"
                            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                            "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self._sock.recv(4096)
            if not chunk:
                raise ViewerBrowserError(f"{url}: connection closed during the WebSocket handshake")
            head += chunk
        head, _, rest = head.partition(b"\r\n\r\n")
        self._buf = bytearray(rest)
        accept = base64.b64encode(hashlib.sha1((key + self._GUID).encode()).digest()).decode()
        lines = head.decode("latin-1").split("\r\n")
        if " 101 " not in lines[0] + " " or f"sec-websocket-accept: {accept}".lower() not in (
                h.lower() for h in lines[1:]):
            raise ViewerBrowserError(f"{url}: WebSocket handshake refused: {lines[0]}")

    def _read(self, n: int) -> bytes:
        while len(self._buf) < n:
            chunk = self._sock.recv(max(65536, n - len(self._buf)))
            if not chunk:
                raise ViewerBrowserError("the DevTools connection closed")
            self._buf += chunk
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        # XOR with the repeated mask as one big integer: fast for any payload size.
        masked = (int.from_bytes(payload, "big") ^ int.from_bytes((mask * (n // 4 + 1))[:n], "big")).to_bytes(n, "big")
        self._sock.sendall(head + mask + masked)

    def send_text(self, text: str) -> None:
        self._send_frame(0x1, text.encode())

    def recv_text(self, timeout_s: float) -> str:
        """One whole text message.

        Raises
        ------
        TimeoutError
            Nothing complete arrived within ``timeout_s`` [s].
        """
        self._sock.settimeout(max(timeout_s, 1e-3))
        parts = []
        try:
            while True:
                b0, b1 = self._read(2)
                opcode, n = b0 & 0x0F, b1 & 0x7F
                if n == 126:
                    n = struct.unpack(">H", self._read(2))[0]
                elif n == 127:
                    n = struct.unpack(">Q", self._read(8))[0]
                mask = self._read(4) if b1 & 0x80 else None
                payload = self._read(n)
                if mask:
                    payload = bytes(c ^ mask[i % 4] for i, c in enumerate(payload))
                if opcode == 0x9:
                    self._send_frame(0xA, payload)
                elif opcode == 0x8:
                    raise ViewerBrowserError("the browser closed the DevTools connection")
                elif opcode in (0x0, 0x1, 0x2):
                    parts.append(payload)
                    if b0 & 0x80:
                        return b"".join(parts).decode()
        except socket.timeout as exc:
            raise TimeoutError(f"no DevTools message within {timeout_s:.1f} s") from exc

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._send_frame(0x8, b"")
        self._sock.close()


class HeadlessChromium(Managed):
    """Headless Chromium with one page, driven over the DevTools protocol.

    Use as a context manager: leaving it kills the browser's whole process group and
    removes its temporary profile, also after an exception.

    Parameters
    ----------
    executable : str, optional
        Chromium binary or launcher; default :func:`find_chromium`.
    width, height : int
        Viewport size [CSS px] (device scale factor 1, so also the screenshot size).
    start_timeout_s : float
        How long the browser may take to open its DevTools port [s].

    Attributes
    ----------
    pgid : int
        Process group of the browser (its launcher's pid); None before :meth:`start`.
    start_s : float
        Seconds from launch to the DevTools page being ready.
    """

    def __init__(self, executable: str | None = None, *, width: int = 1600, height: int = 1000,
                 start_timeout_s: float = 30.0):
        for name, v in (("width", width), ("height", height)):
            if not (isinstance(v, int) and 100 <= v <= 8192):
                raise ValueError(f"{name}={v!r} must be an integer number of pixels in [100, 8192]")
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise FileNotFoundError(f"no Chromium found (looked for {', '.join(CHROMIUM_CANDIDATES)})")
        self.width, self.height = width, height
        self.start_timeout_s = start_timeout_s
        self.pgid = None
        self.start_s = None
        self._proc = None
        self._ws = None
        self._profile = None
        self._next_id = 0

    def start(self) -> None:
        """Launch the browser and connect to its page.

        Raises
        ------
        ViewerBrowserError
            The browser exited or refused the connection (its stderr tail is in the message).
        TimeoutError
            No DevTools port within ``start_timeout_s``.
        """
        t0 = time.monotonic()
        self._profile = Path(tempfile.mkdtemp(prefix="chromium-profile-"))
        log = open(self._profile / "chromium.log", "wb")
        with log:
            # Own session: the launcher, the browser and its zygote, GPU and renderer processes
            # share one process group that stop() kills at once. The crash handlers setsid
            # out of it; with HOME in the profile their command lines name it, so stop()
            # finds them too (and nothing is written to the real home).
            env = dict(os.environ, HOME=str(self._profile), XDG_CONFIG_HOME=str(self._profile / "config"),
                       XDG_CACHE_HOME=str(self._profile / "cache"))
            self._proc = subprocess.Popen(
                [self.executable, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}",
                 f"--window-size={self.width},{self.height}", "about:blank"],
                stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env, start_new_session=True)
        self.pgid = self._proc.pid
        active = self._profile / "DevToolsActivePort"
        deadline = t0 + self.start_timeout_s
        while not (active.exists() and len(active.read_text().split()) >= 2):
            if self._proc.poll() is not None:
                raise ViewerBrowserError(f"{self.executable} exited with {self._proc.returncode}:\n{self._log_tail()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.executable} opened no DevTools port in {self.start_timeout_s:.0f} s")
            time.sleep(0.05)
        port = int(active.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            pages = [t for t in json.load(r) if t.get("type") == "page"]
        if not pages:
            raise ViewerBrowserError(f"{self.executable} has no page target")
        self._ws = _WebSocket(pages[0]["webSocketDebuggerUrl"], timeout_s=10)
        self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)
        self.start_s = time.monotonic() - t0

    def _log_tail(self, n: int = 2000) -> str:
        try:
            return (self._profile / "chromium.log").read_text(errors="replace")[-n:]
        except OSError:
            return ""

    def call(self, method: str, timeout_s: float = 30.0, **params) -> dict:
        """Send one DevTools command and return its ``result`` (events in between are dropped).

        Raises
        ------
        ViewerBrowserError
            The command failed.
        TimeoutError
            No answer within ``timeout_s`` [s].
        """
        if self._ws is None:
            raise ViewerBrowserError("the browser is not started")
        self._next_id += 1
        msg_id = self._next_id
        self._ws.send_text(json.dumps({"id": msg_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout_s
        while True:
            msg = json.loads(self._ws.recv_text(deadline - time.monotonic()))
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise ViewerBrowserError(f"{method}: {msg['error'].get('message')} {msg['error'].get('data', '')}")
                return msg["result"]

    def evaluate(self, expression: str, *, await_promise: bool = False, timeout_s: float = 30.0):
        """The JSON value of a JavaScript expression in the page.

        Raises
        ------
        ViewerBrowserError
            The script threw (the exception's text is in the message), or the page is navigating.
        """
        r = self.call("Runtime.evaluate", timeout_s=timeout_s, expression=expression, returnByValue=True,
                      awaitPromise=await_promise)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise ViewerBrowserError(f"script failed: {d.get('exception', {}).get('description') or d.get('text')}")
        return r["result"].get("value")

    def navigate(self, url: str) -> None:
        """Open ``url`` in the page (returns once the navigation has started).

        Raises
        ------
        ViewerBrowserError
            The URL could not be loaded (e.g. nothing listens on its port).
        """
        r = self.call("Page.navigate", url=url)
        if r.get("errorText"):
            raise ViewerBrowserError(f"{url}: {r['errorText']}")

    def screenshot_png(self) -> bytes:
        """A PNG of the viewport (``width`` x ``height`` pixels)."""
        # optimizeForSpeed: zlib level 1 and one PNG filter, several times faster to encode and decode.
        r = self.call("Page.captureScreenshot", timeout_s=90.0, format="png", optimizeForSpeed=True)
        return base64.b64decode(r["data"])

    def stop(self) -> None:
        """Kill the browser's process group and remove its profile (safe to call twice)."""
        if self._ws is not None:
            self._ws.close()
            self._ws = None
        if self._proc is not None:
            tree = process_tree(self.pgid)
            stop_process_group(self._proc)
            self._proc.wait(timeout=5)
            kill_matching(str(self._profile))  # the crash handlers, outside the group
            wait_gone(tree, 5.0)
            self._proc = None
        if self._profile is not None:
            shutil.rmtree(self._profile, ignore_errors=True)
            self._profile = None
