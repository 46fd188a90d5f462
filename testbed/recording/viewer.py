"""The Rerun viewer shipped in the ``rerun-sdk`` wheel, on the desktop or served to a browser."""

from __future__ import annotations

import sys
from urllib.parse import quote

from testbed.recording.read import read_recording


def viewer_command(paths, web: bool = False, web_port: int = 9090,
                   grpc_port: int = 9876) -> tuple[list[str], str | None]:
    """The command line of the Rerun viewer shipped in the ``rerun-sdk`` wheel, and the URL with ``web``.

    Every file is read first, so a missing or corrupt one is refused before a viewer starts.

    Raises
    ------
    FileNotFoundError, ValueError
        As :func:`read_recording`.
    """
    for p in paths:
        read_recording(p)
    argv = [sys.executable, "-m", "rerun_cli", *(str(p) for p in paths)]
    if not web:
        return argv, None
    argv += ["--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    proxy = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    return argv, f"http://127.0.0.1:{web_port}/?url={proxy}"
