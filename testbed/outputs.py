"""Output files: checked before a run, written atomically, and never left broken by a signal.

* :func:`check_output_file` and :func:`check_output_dir` refuse a bad output path before
  any simulation (ValueError, exit 2); :func:`check_not_input` refuses an output that would
  replace one of the command's inputs.
* :class:`AtomicFiles` writes each file to a temporary beside its target (same folder, so
  the rename cannot cross file systems), flushes and fsyncs it, and renames it into place
  with ``os.replace``: a file that exists is always whole, the previous version or the new
  one. A failed write (disk full, file-size limit) raises :class:`OutputError` (an OSError,
  exit 1) and replaces nothing.
* :func:`install_interrupt_handlers` makes SIGINT and SIGTERM raise KeyboardInterrupt;
  inside :func:`interrupts_held` they are held instead, polled by :func:`raise_if_interrupted`
  (a run's progress callback) and honoured when the outermost block ends, so the final
  write of a run always completes.
* :func:`strict_json` writes JSON that strict parsers accept: a NaN or infinite number is
  written as ``null``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import time
import uuid
from pathlib import Path


class OutputError(OSError):
    """An output file could not be written; nothing was replaced."""


# ------------------------------------------------------------------ checks before a run
def _first_existing(folder: Path) -> Path:
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def _check_folder(path: Path, folder: Path, create: bool) -> None:
    """``folder`` can hold ``path``: it is (or can be created as) a writable directory."""
    existing = _first_existing(folder)
    if not existing.is_dir():
        raise ValueError(f"output {path}: cannot create folder {folder}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"output {path}: cannot write into {existing}: Permission denied")
    if not create:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"output {path}: cannot create folder {folder}: {e.strerror}") from None
    probe = folder / f".{path.name}.{uuid.uuid4().hex[:8]}.probe"
    try:
        probe.touch()
        probe.unlink()
    except OSError as e:
        raise ValueError(f"output {path}: cannot write into {folder}: {e.strerror}") from None


def check_output_file(path, suffix: str, *, create: bool = True) -> Path:
    """Make sure ``path`` (ending in ``suffix``) can be written, before any work is done.

    With ``create`` the missing folders are made (as the write would) and a probe file is
    written and removed; without it (``testbed validate``) nothing is touched.

    Raises
    ------
    ValueError
        The suffix is wrong, the path is a directory, or the file or its folder cannot be
        created or written.
    """
    path = Path(path)
    if path.suffix != suffix:
        raise ValueError(f"output {path} must end in {suffix}")
    if path.is_dir():
        raise ValueError(f"output {path} is a directory; give a file name ending in {suffix}")
    _check_folder(path, path.parent, create)
    if path.exists() and not (path.is_file() and os.access(path, os.W_OK)):
        raise ValueError(f"output {path} exists and is not a writable regular file")
    return path


def check_output_path(path, *, create: bool = True) -> Path:
    """:func:`check_output_file` for a recording (``.rrd``: the Rerun viewer recognises recordings by it)."""
    return check_output_file(path, ".rrd", create=create)


def check_output_dir(path, *, create: bool = True) -> Path:
    """Make sure ``path`` is, or can be made, a writable directory (ValueError otherwise)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"output folder {path} exists and is not a directory")
    _check_folder(path, path, create)
    return path


def check_not_input(out, inputs) -> None:
    """Refuse an output that is one of the inputs: it would be replaced by the output."""
    out = Path(out)
    for p in map(Path, inputs):
        same = out.resolve() == p.resolve() or (out.exists() and p.exists() and os.path.samefile(out, p))
        if same:
            raise ValueError(f"output {out} is also an input ({p}); writing it would replace that input")


def summary_path(recording: Path) -> Path:
    """The summary JSON written beside a run recording: ``X.rrd`` -> ``X.json``."""
    return Path(recording).with_suffix(".json")


# ------------------------------------------------------------------ atomic writes
def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # a platform without directory fsync
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class AtomicFiles:
    """Stage files next to their targets, then rename them all into place.

    ``with AtomicFiles() as files: files.stage(a, data); files.stage(b, data); files.commit()``;
    leaving the block without :meth:`commit` (an exception) removes the temporaries and
    leaves every target as it was.
    """

    def __init__(self):
        self._staged: list[tuple[Path, Path]] = []

    def __enter__(self) -> "AtomicFiles":
        return self

    def __exit__(self, *exc) -> None:
        self.discard()

    def stage(self, path, data: bytes) -> Path:
        """Write ``data`` to a temporary beside ``path`` and fsync it; return the temporary."""
        path = Path(path)
        tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:8]}.tmp"
        try:
            with open(tmp, "wb") as f:
                self._staged.append((tmp, path))
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            raise OutputError(f"cannot write {path}: {e.strerror or e}; it was left as it was") from None
        return tmp

    def commit(self) -> list[Path]:
        """Rename every staged file onto its target; return the targets."""
        targets = []
        try:
            while self._staged:
                tmp, path = self._staged[0]
                os.replace(tmp, path)
                self._staged.pop(0)
                targets.append(path)
        except OSError as e:
            raise OutputError(f"cannot write {self._staged[0][1]}: {e.strerror or e}") from None
        for folder in {p.parent for p in targets}:
            _fsync_folder(folder)
        return targets

    def discard(self) -> None:
        for tmp, _ in self._staged:
            with contextlib.suppress(OSError):
                tmp.unlink()
        self._staged.clear()


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write one file atomically (see :class:`AtomicFiles`); return its path."""
    with AtomicFiles() as files:
        files.stage(path, data)
        return files.commit()[0]


def _finite_or_null(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(v) for v in value]
    return value


def strict_json(value, **kwargs) -> str:
    """``json.dumps`` that strict parsers accept: NaN and infinities become ``null``."""
    return json.dumps(_finite_or_null(value), allow_nan=False, **kwargs)


# ------------------------------------------------------------------ signals
INTERRUPT_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_held = 0  # depth of interrupts_held blocks
_pending: int | None = None  # a signal that arrived while held


def _on_signal(signum, frame) -> None:
    global _pending
    if _held:
        _pending = signum
        return
    raise KeyboardInterrupt  # SIGTERM stops a command the way Ctrl-C does


def install_interrupt_handlers() -> dict:
    """SIGINT and SIGTERM raise KeyboardInterrupt (held inside :func:`interrupts_held`);
    returns the previous handlers for :func:`restore_handlers`."""
    previous = {sig: signal.getsignal(sig) for sig in INTERRUPT_SIGNALS}
    for sig in INTERRUPT_SIGNALS:
        signal.signal(sig, _on_signal)
    return previous


def restore_handlers(previous: dict) -> None:
    global _pending
    for sig, handler in previous.items():
        signal.signal(sig, handler)
    _pending = None


@contextlib.contextmanager
def interrupts_held():
    """Hold SIGINT/SIGTERM while the block runs; honour one (KeyboardInterrupt) when the
    outermost block ends normally. Work inside polls with :func:`raise_if_interrupted`."""
    global _held, _pending
    _held += 1
    try:
        yield
    finally:
        _held -= 1
    if not _held and _pending is not None:
        _pending = None
        raise KeyboardInterrupt


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt if a held signal arrived (and forget it: it is being honoured)."""
    global _pending
    if _pending is not None:
        _pending = None
        raise KeyboardInterrupt


PAUSE_ENV = "TESTBED_PAUSE_AT"  # test hook: the name of a pause point to wait at
PAUSE_MAX_S = 60.0


def pause_point(name: str) -> None:
    """Test hook: with ``TESTBED_PAUSE_AT=name`` in the environment, say so on stderr and wait
    (at most a minute) until a signal arrives, so that a test signals this exact moment.
    Held signals stay held; an unheld one raises KeyboardInterrupt here."""
    if os.environ.get(PAUSE_ENV) != name:
        return
    print(f"testbed: paused at {name}", file=sys.stderr, flush=True)
    end = time.monotonic() + PAUSE_MAX_S
    while _pending is None and time.monotonic() < end:
        time.sleep(0.005)
