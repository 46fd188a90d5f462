"""Input paths: what a path is when it is not a regular file, and files checked before they are read.

A FIFO would block the reader, a device (``/dev/zero``) never ends, a directory or a symlink
loop gives errno text: each is refused with one line that says what the path is
(:func:`regular_file`), and :func:`read_limited` reads at most a given number of bytes.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def path_kind(path) -> str | None:
    """None for a regular file (or a symlink to one), else what ``path`` is, in words:
    "missing", "a directory", "a FIFO (named pipe)", "a symlink to /dev/zero, a character
    device", "a symlink loop", "a broken symlink to X", ...
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as e:
        if e.errno == errno.ELOOP:
            return "a symlink loop"
        if path.is_symlink():
            return f"a broken symlink to {os.readlink(path)}"
        if e.errno in (errno.ENOENT, errno.ENOTDIR):
            return "missing"
        return f"unreadable ({e.strerror})"
    if stat.S_ISREG(st.st_mode):
        return None
    kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
    return f"a symlink to {os.path.realpath(path)}, {kind}" if path.is_symlink() else kind


def regular_file(path, what: str, missing_ok: bool = False) -> Path:
    """``path`` if it is a regular file (a symlink to one included); ``what`` ("scenario file",
    "MJCF file", "recording") names it in the error. ``missing_ok``: nothing there is left to
    the reader to say (in its own words).

    Raises
    ------
    FileNotFoundError
        Nothing is there (exit 2, like every bad input).
    ValueError
        Something that is not a regular file is there, named for what it is.
    """
    path = Path(path)
    kind = path_kind(path)
    if kind == "missing" and missing_ok:
        return path
    if kind == "missing":
        raise FileNotFoundError(f"{what} {str(path)!r} does not exist")
    if kind is not None:
        raise ValueError(f"{what} {str(path)!r} is {kind}, not a regular file; give the path of a file")
    return path


def read_limited(path, what: str, max_bytes: int) -> bytes:
    """The bytes of the regular file ``path``, refused (ValueError) beyond ``max_bytes``."""
    path = regular_file(path, what)
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise ValueError(f"{what} {str(path)!r} cannot be read: {e.strerror}") from None
    if len(data) > max_bytes:
        raise ValueError(f"{what} {str(path)!r} is larger than the limit of {max_bytes} bytes")
    return data
