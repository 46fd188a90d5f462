"""What reproduces a recording: package versions, git revision, the command line."""

from __future__ import annotations

import importlib
import platform
import shlex
import subprocess
from pathlib import Path

PACKAGES = {"mujoco": "mujoco", "numpy": "numpy", "scipy": "scipy", "filterpy": "filterpy",
            "rerun-sdk": "rerun"}  # distribution -> module


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on (their ``__version__``: a run has them imported)."""
    out = {"python": platform.python_version()}
    for dist, module in PACKAGES.items():
        try:
            out[dist] = importlib.import_module(module).__version__
        except (ImportError, AttributeError):
            out[dist] = "unknown"
    return out


def git_revision() -> str:
    """``git rev-parse HEAD`` of the checkout holding this file, marked when it has local changes."""
    here = Path(__file__).resolve().parent

    def git(*args):
        return subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return "unknown"
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def shell_command(argv: list[str]) -> str:
    """A ``testbed ...`` command line, quoted for a POSIX shell."""
    return shlex.join(["testbed", *argv])


def command_writing_elsewhere(command: str) -> str:
    """``command`` with its ``--out`` moved to a name that does not exist yet (``NAME-2.rrd``,
    ``NAME-3.rrd``, ... beside it), so that the command runs as printed next to the file it
    made instead of being refused for an existing output; unchanged without ``--out`` or when
    it cannot be parsed."""
    try:
        argv = shlex.split(command)
    except ValueError:
        return command
    if "--out" not in argv[:-1]:
        return command
    i = argv.index("--out") + 1
    out = Path(argv[i])
    n = 2
    while (candidate := out.with_name(f"{out.stem}-{n}{out.suffix}")).exists():
        n += 1
    argv[i] = str(candidate)
    return shlex.join(argv)
