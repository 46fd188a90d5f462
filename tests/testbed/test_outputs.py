"""Output files: atomic writes, checks before a run, strict JSON, and failures of the disk.

A failed write (disk full, file-size limit) gives one line, exit 1, no "wrote", and leaves
the previous outputs as they were.
"""

import errno
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from testbed.cli import main
from testbed.outputs import (AtomicFiles, OutputError, check_not_input, check_output_dir, check_output_file,
                             strict_json, write_bytes_atomic)
from tests.helpers import strict_json_loads

ROOT = Path(__file__).resolve().parents[2]


def listing(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_atomic_files_replace_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.rrd", tmp_path / "a.json"
    write_bytes_atomic(a, b"old rrd")
    write_bytes_atomic(b, b"old json")
    with pytest.raises(RuntimeError):
        with AtomicFiles() as files:
            files.stage(a, b"new rrd")
            files.stage(b, b"new json")
            raise RuntimeError("stopped before the commit")
    assert listing(tmp_path) == {"a.rrd": b"old rrd", "a.json": b"old json"}  # no temporaries left
    with AtomicFiles(replace=True) as files:  # as with --force
        files.stage(a, b"new rrd")
        files.stage(b, b"new json")
        assert files.commit() == [a, b]
    assert listing(tmp_path) == {"a.rrd": b"new rrd", "a.json": b"new json"}


def test_a_write_the_disk_refuses_raises_output_error_and_replaces_nothing(tmp_path, monkeypatch):
    target = tmp_path / "x.rrd"
    write_bytes_atomic(target, b"previous")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)  # fsync reports a full disk for delayed allocation
    with pytest.raises(OutputError, match="cannot write .*x.rrd: No space left on device; it was left as it was"):
        write_bytes_atomic(target, b"new", replace=True)
    assert listing(tmp_path) == {"x.rrd": b"previous"}


def test_cli_run_on_a_full_disk_gives_one_line_and_no_false_wrote(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r.rrd"
    assert main(["run", "paper-fig18", "--duration", "3", "--out", str(out)]) == 0
    before = listing(tmp_path)
    capsys.readouterr()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    code = main(["run", "paper-fig18", "--duration", "4", "--out", str(out), "--force"])
    captured = capsys.readouterr()
    assert code == 1
    assert captured.err.strip().splitlines() == [f"testbed: error: cannot write {out}: No space left on device; "
                                                 "it was left as it was"]
    assert "wrote" not in captured.err + captured.out
    assert listing(tmp_path) == before


def test_cli_run_under_a_file_size_limit_gives_one_line_and_keeps_the_previous_outputs(tmp_path):
    out = tmp_path / "r.rrd"
    assert main(["run", "paper-fig18", "--duration", "3", "--out", str(out)]) == 0
    before = listing(tmp_path)
    limit = 20_000  # bytes: the summary fits, the recording (~200 kB) does not

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = subprocess.run([sys.executable, "-m", "testbed", "run", "paper-fig18", "--duration", "4", "--out", str(out),
                        "--force"], cwd=ROOT, capture_output=True, text=True, timeout=120, preexec_fn=limited)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines() == [f"testbed: error: cannot write {out}: File too large; it was left as it was"]
    assert "wrote" not in r.stdout
    assert listing(tmp_path) == before


def test_full_tmpfs_if_one_can_be_mounted(tmp_path):
    """A real full file system, where this machine allows mounting one (root); skipped elsewhere."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = mnt / "r.rrd"
        argv = [sys.executable, "-m", "testbed", "run", "paper-fig18", "--duration", "3", "--out", str(out)]
        r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        stat = os.statvfs(mnt)
        (mnt / "filler").write_bytes(b"x" * (stat.f_bavail * stat.f_frsize - 16_384))  # 16 kB left
        before = listing(mnt)
        r = subprocess.run([*argv, "--force"], cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert r.returncode == 1
        assert r.stderr.strip().splitlines() == [f"testbed: error: cannot write {out}: No space left on device; "
                                                 "it was left as it was"]
        assert listing(mnt) == before
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def test_strict_json_writes_null_for_nan_and_infinity():
    text = strict_json({"a": float("nan"), "b": [1.0, float("inf"), -float("inf")], "c": {"d": 2.5}, "e": None})
    assert strict_json_loads(text) == {"a": None, "b": [1.0, None, None], "c": {"d": 2.5}, "e": None}


def test_output_checks(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir.rrd").mkdir()
    for path, needle in ((tmp_path / "r.txt", "must end in .rrd"), (tmp_path / "dir.rrd", "is a directory"),
                         (tmp_path / "file" / "r.rrd", "file is not a directory")):
        with pytest.raises(ValueError, match=needle):
            check_output_file(path, ".rrd")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        check_output_dir(tmp_path / "file")
    # Without create nothing is made; with it the folders are.
    check_output_file(tmp_path / "new" / "deeper" / "r.rrd", ".rrd", create=False)
    assert not (tmp_path / "new").exists()
    check_output_file(tmp_path / "new" / "deeper" / "r.rrd", ".rrd")
    assert (tmp_path / "new" / "deeper").is_dir() and not list((tmp_path / "new" / "deeper").iterdir())


def test_an_output_that_is_an_input_is_refused(tmp_path):
    a = tmp_path / "a.rrd"
    a.write_bytes(b"run")
    os.link(a, tmp_path / "hard.rrd")
    (tmp_path / "soft.rrd").symlink_to(a)
    for out in (a, tmp_path / "hard.rrd", tmp_path / "soft.rrd", tmp_path / "." / "a.rrd"):
        with pytest.raises(ValueError, match="is also an input"):
            check_not_input(out, [tmp_path / "b.rrd", a])
    check_not_input(tmp_path / "c.rrd", [a])
