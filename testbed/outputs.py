"""Output files: checked before a run, so a bad path is refused before minutes of simulation."""

from __future__ import annotations

import os
import uuid
from pathlib import Path


def check_output_path(path) -> Path:
    """Create the folder of an ``.rrd`` output path and make sure it can be written.

    Called before a run so that a bad ``--out`` is refused before minutes of simulation.

    Raises
    ------
    ValueError
        The path does not end in ``.rrd``, is a directory, or cannot be created or written.
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"output {path} must end in .rrd (the Rerun viewer recognises recordings by it)")
    if path.is_dir():
        raise ValueError(f"output {path} is a directory; give a file name ending in .rrd")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"output {path}: cannot create folder {path.parent}: {e.strerror}") from None
    probe = path.parent / f".{path.name}.{uuid.uuid4().hex[:8]}.probe"
    try:
        probe.touch()
        probe.unlink()
    except OSError as e:
        raise ValueError(f"output {path}: cannot write into {path.parent}: {e.strerror}") from None
    if path.exists() and not (path.is_file() and os.access(path, os.W_OK)):
        raise ValueError(f"output {path} exists and is not a writable regular file")
    return path
