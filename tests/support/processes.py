"""Processes and ports for the browser tests: free ports, process trees, a background server.

:class:`BackgroundServer` runs a command that serves on TCP ports in its own session and
stops it with everything it started (the product's :func:`testbed.recording.viewer.stop_process_group`),
recording which of its processes outlived the stop.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from testbed.recording.viewer import stop_process_group


class ServerError(RuntimeError):
    """A served command exited before it listened."""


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


def listeners(port: int) -> str:
    """What listens on TCP ``port`` (``ss`` lines with the owning processes), empty when nothing does."""
    try:
        return subprocess.run(["ss", "-Hltnp", f"sport = :{port}"], capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (no ss)" if port_open(port) else ""


def wait_ports_closed(ports, timeout_s: float = 5.0) -> dict[int, str]:
    """Wait up to ``timeout_s`` [s] until nothing accepts connections on ``ports``; ``{port: listeners}``
    of those still open."""
    deadline = time.monotonic() + timeout_s
    while any(map(port_open, ports)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return {p: listeners(p) for p in ports if port_open(p)}


def wait_for_port(port: int, timeout_s: float, host: str = "127.0.0.1", process=None) -> None:
    """Wait until ``host:port`` accepts connections.

    Raises
    ------
    TimeoutError
        Nothing listened within ``timeout_s`` [s].
    ServerError
        ``process`` (a ``subprocess.Popen``) exited first.
    """
    deadline = time.monotonic() + timeout_s
    while not port_open(port, host):
        if process is not None and process.poll() is not None:
            raise ServerError(f"process {process.pid} exited with {process.returncode} before {host}:{port} opened")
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


def kill_matching(text: str, timeout_s: float = 5.0) -> set[int]:
    """SIGKILL the live processes whose command line holds ``text`` and wait until they are gone.

    For helpers that left a process group with setsid (Chromium's crash handlers), which no
    signal to the group reaches. Returns their pids.
    """
    pids = {pid for pid, state, _, _, cmdline in _processes() if state != "Z" and text in cmdline}
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    wait_gone(pids, timeout_s)
    return pids


def wait_gone(pids, timeout_s: float) -> set[int]:
    """Wait up to ``timeout_s`` [s] for ``pids`` to exit; the ones still alive."""
    deadline = time.monotonic() + timeout_s
    while any(map(pid_alive, pids)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return {p for p in pids if pid_alive(p)}


class Managed:
    """A context manager that calls ``start()`` on entering and ``stop()`` on leaving, also when
    ``start`` fails half-way (``stop`` must then clean up what there is)."""

    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


class BackgroundServer(Managed):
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
    cwd : path, optional
        Folder the command runs in (default: this process's).

    Attributes
    ----------
    tree : set of int
        The command and its descendants, taken just before :meth:`stop`.
    survivors : set of int
        Those still alive ``stop_timeout_s`` after the command's process group was sent
        SIGTERM: what the command failed to stop (they are then killed).
    """

    def __init__(self, argv, ports, *, start_timeout_s: float = 30.0, stop_timeout_s: float = 10.0, cwd=None):
        self.argv = [str(a) for a in argv]
        self.cwd = cwd
        self.ports = tuple(ports)
        self.start_timeout_s, self.stop_timeout_s = start_timeout_s, stop_timeout_s
        self.proc = None
        self.tree = set()
        self.survivors = set()
        self._log = None
        self._output = ""

    def start(self) -> None:
        """Start the command and wait for its ports.

        Raises
        ------
        ServerError
            The command exited first (its output is in the message).
        TimeoutError
            A port did not open in time.
        """
        self._log = tempfile.NamedTemporaryFile(prefix="server-", suffix=".log", delete=False)
        self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True, cwd=self.cwd)
        deadline = time.monotonic() + self.start_timeout_s
        try:
            for port in self.ports:
                wait_for_port(port, max(deadline - time.monotonic(), 0.1), process=self.proc)
        except ServerError as exc:
            raise ServerError(f"{exc}; its output:\n{self.output()[-2000:]}") from None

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
            stop_process_group(self.proc, timeout_s=self.stop_timeout_s)
            self.proc.wait(timeout=5)
        self.survivors = wait_gone(self.tree, self.stop_timeout_s)
        for pid in self.survivors:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.proc = None
        self._output = self.output()
        self._log.close()
        os.unlink(self._log.name)
        self._log = None
