"""Load the Rerun web viewer in headless Chromium and check that it rendered a recording.

A small client of the Chrome DevTools protocol (CDP), standard library only: it starts
Chromium in its own process group with a fresh profile, drives one page over a WebSocket,
reads what the viewer reports about itself, takes screenshots, and kills the whole process
group on exit. :class:`BackgroundServer` runs the viewer's server the same way, in its own
session, and checks that everything it started is gone after the stop. The module imports
nothing from the testbed, so it can check any Rerun web viewer URL.

Three independent witnesses say whether a recording was rendered:

- the page (:class:`PageFacts`): the viewer's WebAssembly app started (``window._handle``
  exists, the bundle's ``index.html`` sets it in ``on_app_started``), it has not panicked,
  and its ``<canvas id="the_canvas_id">`` is visible and fills the viewport;
- the viewer's own report (:class:`ViewerState`, the ``GetViewerStateResponse`` of Rerun's
  viewer-control API, read through ``window._handle.viewer_state()``): the active recording,
  its timelines and their time ranges, the blueprint's views and the errors they report,
  and what is still loading;
- the screenshot's pixels (:class:`PixelStats`): a blank or loading page has a handful of
  colours; the viewer chrome is grey; plotted data is coloured and spread over the screen.

Only the standard library is used: the DevTools WebSocket needs a small subset of RFC 6455
(one client, localhost, text frames), which keeps this module free of a dependency that
the project does not declare.

Longer than the other modules (about 1000 lines) for that reason: the WebSocket framing, the
PNG decoding for the pixel check and the process-group handling live here, so that the
browser check needs nothing but Chromium.
"""

from __future__ import annotations

import base64
import collections
import contextlib
import hashlib
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request
import zlib
from dataclasses import dataclass
from pathlib import Path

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

# Rendered-check thresholds, set from screenshots at 1600x1000 (numbers in the docstrings).
MIN_DISTINCT_COLOURS = 2000
MIN_CHROMATIC_TILE_FRACTION = 0.10


class ViewerBrowserError(RuntimeError):
    """The browser, the DevTools connection, a page script or a served command failed."""


def find_chromium(candidates=CHROMIUM_CANDIDATES) -> str | None:
    """The first Chromium executable among ``candidates`` (paths or names on $PATH), or None."""
    for c in candidates:
        found = c if os.path.isabs(c) and os.access(c, os.X_OK) else shutil.which(c)
        if found:
            return found
    return None


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that nothing listens on now (the OS's choice; another process may take it later)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def port_open(port: int, host: str = "127.0.0.1") -> bool:
    """Whether something accepts TCP connections on ``host:port``."""
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((host, port)) == 0


def wait_for_port(port: int, timeout_s: float, host: str = "127.0.0.1", process=None) -> None:
    """Wait until ``host:port`` accepts connections.

    Raises
    ------
    TimeoutError
        Nothing listened within ``timeout_s`` [s].
    ViewerBrowserError
        ``process`` (a ``subprocess.Popen``) exited first.
    """
    deadline = time.monotonic() + timeout_s
    while not port_open(port, host):
        if process is not None and process.poll() is not None:
            raise ViewerBrowserError(f"process {process.pid} exited with {process.returncode} before {host}:{port} opened")
        if time.monotonic() > deadline:
            raise TimeoutError(f"nothing listens on {host}:{port} after {timeout_s:.0f} s")
        time.sleep(0.1)


def _processes():
    """``(pid, state, ppid, pgid, cmdline)`` of every process in /proc, skipping those that exit meanwhile."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        # The command name (field 2) is parenthesised and may hold spaces: split after it.
        state, ppid, pgid = stat[stat.rindex(")") + 2:].split()[:3]
        yield int(entry), state, int(ppid), int(pgid), cmdline


def pid_alive(pid: int) -> bool:
    """Whether ``pid`` names a live (not zombie) process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def group_pids(pgid: int, also_matching: str | None = None) -> set[int]:
    """Live processes of group ``pgid``, plus those whose command line holds ``also_matching``."""
    return {pid for pid, state, _, group, cmdline in _processes() if state != "Z" and (
        group == pgid or (also_matching is not None and also_matching in cmdline))}


def process_tree(pid: int) -> set[int]:
    """``pid`` and its live descendants, whatever their process group or session."""
    children = collections.defaultdict(set)
    for child, state, ppid, _, _ in _processes():
        if state != "Z":
            children[ppid].add(child)
    tree, todo = set(), [pid] if pid_alive(pid) else []
    while todo:
        p = todo.pop()
        tree.add(p)
        todo += children[p] - tree
    return tree


def stop_process_group(pgid: int, timeout_s: float = 5.0, also_matching: str | None = None) -> None:
    """SIGTERM every process of group ``pgid``, SIGKILL what is left after ``timeout_s`` [s].

    ``also_matching`` extends the kill to processes whose command line holds that string
    (helpers that left the group with setsid). Returns once none is left alive; the caller
    reaps its own child (``Popen.wait``), init reaps the others.

    Raises
    ------
    ViewerBrowserError
        A process survived SIGKILL.
    """
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in group_pids(pgid, also_matching):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + timeout_s
        while group_pids(pgid, also_matching):
            if time.monotonic() > deadline:
                break
            time.sleep(0.05)
        else:
            return
    raise ViewerBrowserError(f"processes {sorted(group_pids(pgid, also_matching))} survived SIGKILL")


class BackgroundServer:
    """A command that serves on TCP ports, run in its own session, stopped with all it started.

    Use as a context manager. Its output (stdout and stderr) goes to a log file, so a chatty
    server cannot block on a full pipe.

    Parameters
    ----------
    argv : list of str
        The command.
    ports : sequence of int
        Ports it must listen on (127.0.0.1) before it counts as started.
    start_timeout_s : float
        How long that may take [s].

    Attributes
    ----------
    tree : set of int
        The command and its descendants, taken just before :meth:`stop`.
    survivors : set of int
        Those still alive ``stop_timeout_s`` after the command's process group was sent
        SIGTERM: what the command failed to stop (they are then killed).
    """

    def __init__(self, argv, ports, *, start_timeout_s: float = 30.0, stop_timeout_s: float = 10.0):
        self.argv = [str(a) for a in argv]
        self.ports = tuple(ports)
        self.start_timeout_s, self.stop_timeout_s = start_timeout_s, stop_timeout_s
        self.proc = None
        self.tree = set()
        self.survivors = set()
        self._log = None
        self._output = ""

    def __enter__(self) -> BackgroundServer:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        """Start the command and wait for its ports.

        Raises
        ------
        ViewerBrowserError
            The command exited first (its output is in the message).
        TimeoutError
            A port did not open in time.
        """
        self._log = tempfile.NamedTemporaryFile(prefix="server-", suffix=".log", delete=False)
        self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + self.start_timeout_s
        try:
            for port in self.ports:
                wait_for_port(port, max(deadline - time.monotonic(), 0.1), process=self.proc)
        except ViewerBrowserError as exc:
            raise ViewerBrowserError(f"{exc}; its output:\n{self.output()[-2000:]}") from None

    def output(self) -> str:
        """Everything the command printed so far (kept after :meth:`stop`)."""
        return Path(self._log.name).read_text(errors="replace") if self._log else self._output

    def stop(self) -> None:
        """SIGTERM the command's process group, wait for everything it started, kill leftovers."""
        if self.proc is None:
            return
        try:
            self.tree = process_tree(self.proc.pid)
        finally:
            stop_process_group(self.proc.pid, timeout_s=self.stop_timeout_s)
            self.proc.wait(timeout=5)
        deadline = time.monotonic() + self.stop_timeout_s
        while any(map(pid_alive, self.tree)) and time.monotonic() < deadline:
            time.sleep(0.05)
        self.survivors = {p for p in self.tree if pid_alive(p)}
        for pid in self.survivors:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.proc = None
        self._output = self.output()
        self._log.close()
        os.unlink(self._log.name)
        self._log = None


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


class HeadlessChromium:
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

    def __enter__(self) -> HeadlessChromium:
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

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
            # share one process group that close() kills at once. The crash handlers setsid
            # out of it; with HOME in the profile their command lines name it, so close()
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
        r = self.call("Page.captureScreenshot", format="png", optimizeForSpeed=True)
        return base64.b64decode(r["data"])

    def close(self) -> None:
        """Kill the browser's process group and remove its profile (safe to call twice)."""
        if self._ws is not None:
            self._ws.close()
            self._ws = None
        if self._proc is not None:
            stop_process_group(self.pgid, also_matching=str(self._profile))
            self._proc.wait(timeout=5)
            self._proc = None
        if self._profile is not None:
            shutil.rmtree(self._profile, ignore_errors=True)
            self._profile = None


# --- Protocol buffers: just enough to read the viewer's GetViewerStateResponse -------------------

def _varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, i


def _fields(data: bytes) -> dict[int, list]:
    """Protobuf wire format → ``{field number: [values]}``: ints for varints, bytes otherwise."""
    out = collections.defaultdict(list)
    i = 0
    while i < len(data):
        key, i = _varint(data, i)
        wire = key & 7
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 2:
            n, i = _varint(data, i)
            value, i = data[i:i + n], i + n
        elif wire in (1, 5):
            n = 8 if wire == 1 else 4
            value, i = data[i:i + n], i + n
        else:
            raise ValueError(f"protobuf wire type {wire} at byte {i} is not one of 0, 1, 2, 5")
        out[key >> 3].append(value)
    return out


def _text(fields: dict, number: int) -> str | None:
    return fields[number][0].decode() if fields.get(number) else None


def _int64(fields: dict, number: int) -> int:
    v = fields[number][0] if fields.get(number) else 0  # proto3 omits zeros
    return v - (1 << 64) if v >= 1 << 63 else v


@dataclass(frozen=True)
class ViewerTimeline:
    """One timeline of an open recording: ``start``, ``end`` in its units (ns for durations), None if empty."""

    name: str
    start: int | None
    end: int | None


@dataclass(frozen=True)
class ViewerView:
    """One view of the viewer's current blueprint, with the ``(severity, summary)`` reports it shows."""

    view_id: str
    view_class: str
    name: str
    origin: str
    visible: bool
    reports: tuple


@dataclass(frozen=True)
class ViewerState:
    """What the viewer says it shows (Rerun's viewer-control ``GetViewerStateResponse``).

    Attributes
    ----------
    url : str
        The viewer's location, e.g. ``about:recording?app_id=...&recording_id=...``.
    active_store_id : str or None
        ``Recording:{application_id}:{recording_id}`` of the recording on screen.
    recordings : dict
        ``{store_id: (ViewerTimeline, ...)}`` for every open recording.
    views : tuple of ViewerView
    loading : tuple of str
        Sources still loading; empty once everything has arrived.
    viewer_version : str or None
    """

    url: str
    active_store_id: str | None
    recordings: dict
    views: tuple
    loading: tuple
    viewer_version: str | None

    @property
    def active_timelines(self) -> dict[str, ViewerTimeline]:
        """The active recording's timelines by name (empty without an active recording)."""
        return {t.name: t for t in self.recordings.get(self.active_store_id, ())}


def decode_viewer_state(data: bytes) -> ViewerState:
    """Decode an encoded ``GetViewerStateResponse`` (Rerun 0.41 viewer_control.proto field numbers)."""
    m = _fields(data)
    recordings = {}
    for raw in m.get(3, []):
        r = _fields(raw)
        timelines = []
        for raw_t in r.get(2, []):
            t = _fields(raw_t)
            span = _fields(t[3][0]) if t.get(3) else None
            timelines.append(ViewerTimeline(name=_text(_fields(t[1][0]), 1), start=None if span is None else
                                            _int64(span, 1), end=None if span is None else _int64(span, 2)))
        recordings[_text(r, 1)] = tuple(timelines)
    views = []
    for raw in m.get(5, []):
        v = _fields(raw)
        reports = tuple((_text(f, 1), _text(f, 2)) for f in map(_fields, v.get(6, [])))
        views.append(ViewerView(view_id=_text(v, 1), view_class=_text(v, 2), name=_text(v, 3) or "",
                                origin=_text(v, 4) or "", visible=bool(v.get(5, [0])[0]), reports=reports))
    loading = tuple(_text(_fields(raw), 2) or _text(_fields(raw), 1) for raw in m.get(7, []))
    return ViewerState(url=_text(m, 1) or "", active_store_id=_text(m, 2), recordings=recordings,
                       views=tuple(views), loading=loading, viewer_version=_text(m, 6))


# --- PNG pixels -------------------------------------------------------------------------------

def decode_png(png: bytes) -> tuple[int, int, bytes]:
    """``(width, height, rgb)`` of an 8-bit, non-interlaced RGB or RGBA PNG (alpha dropped).

    Raises
    ------
    ValueError
        Not a PNG, or a format other than 8-bit RGB/RGBA without interlacing.
    """
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("png does not start with the PNG signature")
    i, idat, header = 8, [], None
    while i < len(png):
        n, kind = struct.unpack(">I4s", png[i:i + 8])
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", png[i + 8:i + 8 + n])
        elif kind == b"IDAT":
            idat.append(png[i + 8:i + 8 + n])
        i += 12 + n
    width, height, depth, colour, _, _, interlace = header
    if depth != 8 or colour not in (2, 6) or interlace:
        raise ValueError(f"png has bit depth {depth}, colour type {colour}, interlace {interlace}: "
                         "only 8-bit RGB (2) or RGBA (6) without interlacing is read")
    bpp = 3 if colour == 2 else 4
    stride = width * bpp
    raw = zlib.decompress(b"".join(idat))
    pixels = bytearray(stride * height)
    prev = bytes(stride)
    # Byte-wise addition mod 256 of whole rows as big integers (the "Up" filter, all Chromium's
    # fast screenshots use): add the low 7 bits, then XOR the top bits back in.
    low7 = int.from_bytes(b"\x7f" * stride, "big")
    top = int.from_bytes(b"\x80" * stride, "big")
    for y in range(height):
        kind, row = raw[y * (stride + 1)], raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)]
        if kind == 0:
            cur = row
        elif kind == 2:
            a, b = int.from_bytes(row, "big"), int.from_bytes(prev, "big")
            cur = (((a & low7) + (b & low7)) ^ ((a ^ b) & top)).to_bytes(stride, "big")
        elif kind in (1, 3, 4):
            out = bytearray(row)
            for x in range(stride):
                left = out[x - bpp] if x >= bpp else 0
                up = prev[x]
                if kind == 1:
                    pred = left
                elif kind == 3:
                    pred = (left + up) >> 1
                else:  # Paeth
                    up_left = prev[x - bpp] if x >= bpp else 0
                    p = left + up - up_left
                    pa, pb, pc = abs(p - left), abs(p - up), abs(p - up_left)
                    pred = left if pa <= pb and pa <= pc else up if pb <= pc else up_left
                out[x] = (out[x] + pred) & 0xFF
            cur = bytes(out)
        else:
            raise ValueError(f"png row {y} has filter type {kind}, not one of 0-4")
        pixels[y * stride:(y + 1) * stride] = cur
        prev = cur
    if bpp == 4:
        rgb = bytearray(width * height * 3)
        for c in range(3):
            rgb[c::3] = pixels[c::4]
        return width, height, bytes(rgb)
    return width, height, bytes(pixels)


@dataclass(frozen=True)
class PixelStats:
    """Colour statistics of a screenshot.

    Attributes
    ----------
    width, height : int
        Pixels.
    distinct_colours : int
        Distinct RGB values. A blank page has 1, the viewer's loading page 2, the viewer
        with no recording (welcome page) about 1000, a run recording at 1600x1000 about 13000.
    background : str
        The most common colour as ``#rrggbb``.
    background_fraction : float
        Share of pixels in the background colour.
    chromatic_fraction : float
        Share of pixels whose channels spread by at least ``chroma_min`` (max - min of R, G, B):
        plotted series, legends and 3-D arrows are coloured, the viewer's chrome is grey.
    tiles, chromatic_tiles : int
        The screenshot cut into ``tile_px`` squares, and how many hold at least
        ``min_tile_pixels`` chromatic pixels: data spreads over many, UI accents fill few.
    """

    width: int
    height: int
    distinct_colours: int
    background: str
    background_fraction: float
    chromatic_fraction: float
    tiles: int
    chromatic_tiles: int


def pixel_stats(png: bytes, *, tile_px: int = 100, chroma_min: int = 64, min_tile_pixels: int = 20) -> PixelStats:
    """Colour statistics of a PNG screenshot (see :class:`PixelStats`)."""
    if tile_px < 1 or not 0 < chroma_min <= 255 or min_tile_pixels < 1:
        raise ValueError(f"tile_px={tile_px}, chroma_min={chroma_min}, min_tile_pixels={min_tile_pixels}: "
                         "need tile_px >= 1, 0 < chroma_min <= 255, min_tile_pixels >= 1")
    width, height, rgb = decode_png(png)
    n = width * height
    # One 32-bit integer per pixel, so counting colours runs in C.
    rgbx = bytearray(4 * n)
    for c in range(3):
        rgbx[c::4] = rgb[c::3]
    pixels = memoryview(rgbx).cast("I")
    counts = collections.Counter(pixels)
    background, background_n = counts.most_common(1)[0]

    def spread(v):
        channels = (v & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF)
        return max(channels) - min(channels)

    chromatic = {v for v in counts if spread(v) >= chroma_min}
    tiles = chromatic_tiles = 0
    for ty in range(0, height, tile_px):
        for tx in range(0, width, tile_px):
            tiles += 1
            x1 = min(tx + tile_px, width)
            k = sum(sum(1 for v in pixels[y * width + tx:y * width + x1] if v in chromatic)
                    for y in range(ty, min(ty + tile_px, height))) if chromatic else 0
            chromatic_tiles += k >= min_tile_pixels
    b = background.to_bytes(4, "little")
    return PixelStats(width=width, height=height, distinct_colours=len(counts),
                      background=f"#{b[0]:02x}{b[1]:02x}{b[2]:02x}", background_fraction=background_n / n,
                      chromatic_fraction=sum(counts[v] for v in chromatic) / n, tiles=tiles,
                      chromatic_tiles=chromatic_tiles)


# --- The Rerun web viewer -------------------------------------------------------------------------

@dataclass(frozen=True)
class PageFacts:
    """What the page's DOM says about the viewer app.

    Attributes
    ----------
    title : str
        ``document.title`` ("Rerun Viewer").
    app_started : bool
        ``window._handle`` is set: the WebAssembly loaded and the app started.
    panicked : bool
    panic_message : str
    canvas_visible : bool
        The ``#the_canvas_id`` canvas carries the class ``visible`` (``index.html`` swaps it in).
    canvas_width, canvas_height : int
        The canvas's drawing buffer [px].
    center_text : str
        The text of the loading/error box in the middle (empty once the app runs).
    """

    title: str
    app_started: bool
    panicked: bool
    panic_message: str
    canvas_visible: bool
    canvas_width: int
    canvas_height: int
    center_text: str


_PAGE_FACTS_JS = """(() => {
  const c = document.getElementById('the_canvas_id');
  const t = document.getElementById('center_text');
  const h = window._handle;
  const panicked = !!(h && h.has_panicked());
  return {title: document.title, app_started: !!h, panicked: panicked,
          panic_message: panicked ? String(h.panic_message()) : '',
          canvas_visible: !!c && c.classList.contains('visible'),
          canvas_width: c ? c.width : 0, canvas_height: c ? c.height : 0,
          center_text: t ? t.innerText.trim() : ''};
})()"""


@dataclass(frozen=True)
class ViewerCapture:
    """One load of the web viewer: what it showed and how long each stage took.

    Attributes
    ----------
    png : bytes
        The last screenshot.
    page : PageFacts
    state : ViewerState
    pixels : PixelStats
    blueprint : dict or None
        The active blueprint (:func:`viewer_blueprint`), None if the app never ran.
    problems : tuple of str
        Why the page does not count as a rendered recording; empty when it does.
    browser_start_s, app_start_s, data_loaded_s, rendered_s : float or None
        Seconds from browser launch to DevTools ready, and from navigation until the app
        started (WebAssembly downloaded, compiled and running), until the recording had
        arrived, and until the screenshot passed the checks. None for a stage not reached.
    """

    png: bytes
    page: PageFacts
    state: ViewerState | None
    pixels: PixelStats
    blueprint: dict | None
    problems: tuple
    browser_start_s: float
    app_start_s: float | None
    data_loaded_s: float | None
    rendered_s: float | None


def page_facts(browser: HeadlessChromium) -> PageFacts:
    """Read :class:`PageFacts` from the page."""
    return PageFacts(**browser.evaluate(_PAGE_FACTS_JS))


def viewer_state(browser: HeadlessChromium) -> ViewerState:
    """The viewer's :class:`ViewerState` (needs a started app)."""
    return decode_viewer_state(bytes(browser.evaluate("Array.from(window._handle.viewer_state())")))


def viewer_blueprint(browser: HeadlessChromium) -> dict:
    """The active blueprint as JSON, keyed by blueprint entity path (viewer-control ``GetBlueprint``).

    E.g. ``{"/view/<id>": {"ViewBlueprint": {"class_identifier": "TimeSeries", "display_name":
    "trace P", "space_origin": "estimate/trace_P"}}, "/view/<id>/TimeAxis": {"TimeAxis":
    {"view_range": {"start": {"Absolute": 0}, "end": {"Absolute": 100000000000}}}}, ...}``.
    """
    # ViewerControlRequest{get_blueprint (field 12) = GetBlueprintRequest{}}: tag 12 << 3 | 2, length 0.
    raw = browser.evaluate("window._handle.viewer_control(new Uint8Array([98, 0])).then(r => Array.from(r))",
                           await_promise=True)
    response = _fields(_fields(bytes(raw))[12][0])  # ViewerControlResponse.get_blueprint
    return json.loads(_text(response, 2))


def time_axis_ranges(blueprint: dict) -> dict[str, tuple]:
    """``{view_id: (class, display name, view_range)}`` for every view of a :func:`viewer_blueprint`.

    ``view_range`` is the view's ``TimeAxis`` range as the blueprint JSON has it, e.g.
    ``{"start": {"Absolute": 0}, "end": {"Absolute": 100000000000}}`` (ns), or None where the
    blueprint sets none: a time-series view then opens on the viewer's default window, a few
    tens of seconds around the time cursor.
    """
    views = {}
    for path, archetypes in blueprint.items():
        parts = path.strip("/").split("/")
        if len(parts) == 2 and parts[0] == "view" and "ViewBlueprint" in archetypes:
            vb = archetypes["ViewBlueprint"]
            axis = blueprint.get(f"{path}/TimeAxis", {}).get("TimeAxis", {})
            views[parts[1]] = (vb.get("class_identifier"), vb.get("display_name"), axis.get("view_range"))
    return views


def rendered_problems(page: PageFacts, state: ViewerState | None, pixels: PixelStats, *,
                      min_distinct_colours: int = MIN_DISTINCT_COLOURS,
                      min_chromatic_tile_fraction: float = MIN_CHROMATIC_TILE_FRACTION) -> list[str]:
    """Why the page does not show a rendered recording (an empty list when it does).

    The page must run the app (no panic, canvas visible and filling the viewport), the viewer
    must report an active recording whose timelines hold data, nothing still loading, views
    without error reports, and the screenshot must hold at least ``min_distinct_colours``
    colours with chromatic pixels in at least ``min_chromatic_tile_fraction`` of its tiles.
    The defaults separate a run recording (about 13000 colours, 46 % of tiles) from the
    welcome page (985 colours, 2 % of tiles) and the loading page (2 colours, no tiles).
    """
    problems = []
    if not page.app_started:
        problems.append(f"the viewer app has not started (page shows {page.center_text!r})")
    if page.panicked:
        problems.append(f"the viewer panicked: {page.panic_message}")
    if not page.canvas_visible or (page.canvas_width, page.canvas_height) != (pixels.width, pixels.height):
        problems.append(f"canvas visible={page.canvas_visible} at {page.canvas_width}x{page.canvas_height}, "
                        f"viewport {pixels.width}x{pixels.height}")
    if state is not None:
        timelines = state.active_timelines
        if state.active_store_id is None or not state.active_store_id.startswith("Recording:"):
            problems.append(f"no active recording (active store {state.active_store_id!r})")
        elif not any(t.end is not None for t in timelines.values()):
            problems.append(f"the active recording has no data on any timeline ({sorted(timelines)})")
        if state.loading:
            problems.append(f"still loading: {'; '.join(state.loading)}")
        if not any(v.visible for v in state.views):
            problems.append(f"no visible view (of {len(state.views)})")
        problems += [f"view {v.name!r} reports {s}: {summary}" for v in state.views for s, summary in v.reports
                     if s == "error"]
    if pixels.distinct_colours < min_distinct_colours:
        problems.append(f"screenshot has {pixels.distinct_colours} distinct colours (< {min_distinct_colours})")
    if pixels.chromatic_tiles < min_chromatic_tile_fraction * pixels.tiles:
        problems.append(f"coloured data in {pixels.chromatic_tiles} of {pixels.tiles} tiles "
                        f"(< {min_chromatic_tile_fraction:.0%})")
    return problems


def capture_viewer(url: str, *, executable: str | None = None, width: int = 1600, height: int = 1000,
                   timeout_s: float = 60.0, poll_s: float = 0.5) -> ViewerCapture:
    """Open a Rerun web viewer URL in headless Chromium, wait until it renders, screenshot it.

    Polls the page until the app starts, then the viewer state until the recording has
    arrived, then screenshots until :func:`rendered_problems` finds none, all within
    ``timeout_s`` [s] from navigation. The browser is killed before this returns.

    Returns
    -------
    ViewerCapture
        With the problems of the last screenshot when the deadline passed first.

    Raises
    ------
    ViewerBrowserError
        The browser failed or the URL could not be loaded.
    """
    with HeadlessChromium(executable, width=width, height=height) as browser:
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        browser.navigate(url)
        app_start_s = data_loaded_s = None
        state = None
        while True:
            try:
                page = page_facts(browser)
            except ViewerBrowserError:  # the page's first document is still being replaced
                page = None
            if page is not None and page.app_started and app_start_s is None:
                app_start_s = time.monotonic() - t0
            if page is not None and page.app_started and not page.panicked:
                state = viewer_state(browser)
                if (data_loaded_s is None and not state.loading and state.views
                        and any(t.end is not None for t in state.active_timelines.values())):
                    data_loaded_s = time.monotonic() - t0
            if data_loaded_s is not None or (page is not None and page.panicked) or time.monotonic() > deadline:
                png = browser.screenshot_png()
                pixels = pixel_stats(png)
                problems = rendered_problems(page, state, pixels) if page else ["the page never ran a script"]
                if not problems or (page is not None and page.panicked) or time.monotonic() > deadline:
                    rendered_s = None if problems else time.monotonic() - t0
                    blueprint = viewer_blueprint(browser) if state is not None and state.views else None
                    return ViewerCapture(png=png, page=page, state=state, pixels=pixels, blueprint=blueprint,
                                         problems=tuple(problems),
                                         browser_start_s=browser.start_s, app_start_s=app_start_s,
                                         data_loaded_s=data_loaded_s, rendered_s=rendered_s)
            time.sleep(poll_s)
