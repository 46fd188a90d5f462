"""Outputs claimed exclusively: of any number of concurrent writers of one new name exactly one
wins and the others are told it exists; a group is claimed all or none; --force replaces
atomically; a temporary left by a killed writer is removed by the next write to that name."""

import os
import subprocess
import sys
import threading

import pytest
from hypothesis import given, settings, strategies as st

from testbed.cli import main
from testbed.outputs import (AtomicFiles, OutputExistsError, check_output_file, move_no_replace, name_max,
                             replacing, write_bytes_atomic)


def race(writers: list):
    """Start every writer at once (a barrier); return each one's outcome: None or the exception."""
    barrier, outcome = threading.Barrier(len(writers)), [None] * len(writers)

    def go(i, write):
        barrier.wait()
        try:
            write()
        except Exception as e:  # noqa: BLE001 - the outcome is the test's subject
            outcome[i] = e

    threads = [threading.Thread(target=go, args=(i, w)) for i, w in enumerate(writers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return outcome


def listing(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 8), group=st.integers(1, 4), size=st.integers(0, 200_000))
def test_exactly_one_of_n_concurrent_writers_claims_a_new_group(tmp_path_factory, n, group, size):
    folder = tmp_path_factory.mktemp("race")
    names = [folder / f"out{j}.rrd" for j in range(group)]

    def writer(i):
        def write():
            with AtomicFiles(replace=False) as files:  # as a command without --force
                for path in names:
                    files.stage(path, bytes([i]) * size + path.name.encode())
                files.commit()
        return write

    outcome = race([writer(i) for i in range(n)])
    winners = [i for i, e in enumerate(outcome) if e is None]
    assert len(winners) == 1, outcome
    assert all(isinstance(e, OutputExistsError) and "exists" in str(e) for e in outcome if e is not None)
    # The whole group is the winner's, and no temporary is left behind by anyone.
    assert listing(folder) == {p.name: bytes([winners[0]]) * size + p.name.encode() for p in names}


@settings(max_examples=15, deadline=None)
@given(group=st.integers(1, 5), taken=st.data())
def test_a_group_is_claimed_all_or_none_and_the_taken_file_is_kept(tmp_path_factory, group, taken):
    folder = tmp_path_factory.mktemp("group")
    names = [folder / f"f{j}.png" for j in range(group)]
    k = taken.draw(st.integers(0, group - 1))
    names[k].write_bytes(b"someone else's")
    with pytest.raises(OutputExistsError, match=f"{names[k].name} exists"), replacing(False):
        with AtomicFiles() as files:
            for path in names:
                files.stage(path, b"mine")
            files.commit()
    assert listing(folder) == {names[k].name: b"someone else's"}
    with replacing(True):  # --force: every name replaced
        with AtomicFiles() as files:
            for path in names:
                files.stage(path, b"mine")
            files.commit()
    assert listing(folder) == {p.name: b"mine" for p in names}


def test_move_no_replace_never_replaces(tmp_path):
    (tmp_path / "a").write_text("a")
    (tmp_path / "b").write_text("b")
    with pytest.raises(FileExistsError):
        move_no_replace(tmp_path / "a", tmp_path / "b")
    assert listing(tmp_path) == {"a": b"a", "b": b"b"}
    move_no_replace(tmp_path / "a", tmp_path / "c")
    assert listing(tmp_path) == {"b": b"b", "c": b"a"}


def test_a_dead_writers_temporary_goes_with_the_next_write_a_live_ones_stays(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".x.rrd.{int(dead.stdout)}-0123abcd.tmp"
    live = tmp_path / f".x.rrd.{os.getpid()}-4567abcd.tmp"
    other = tmp_path / f".y.rrd.{int(dead.stdout)}-89abcdef.tmp"  # another name's: not this write's business
    for p in (stale, live, other):
        p.write_bytes(b"partial")
    write_bytes_atomic(tmp_path / "x.rrd", b"whole")
    assert sorted(listing(tmp_path)) == sorted(["x.rrd", live.name, other.name])


@settings(max_examples=30, deadline=None)
@given(name=st.text(st.characters(blacklist_categories=("Cs", "Cc"), blacklist_characters="/\\.\0"),
                    min_size=1, max_size=200))
def test_output_names_are_checked_in_bytes_against_the_file_system(tmp_path_factory, name):
    folder = tmp_path_factory.mktemp("names")
    path = folder / f"{name}.rrd"
    if len(os.fsencode(path.name)) > name_max(folder):
        with pytest.raises(ValueError, match=f"bytes and its file system holds at most {name_max(folder)}"):
            check_output_file(path, ".rrd")
    else:
        check_output_file(path, ".rrd")
        write_bytes_atomic(path, b"x")  # the temporary's name fits too
        assert path.read_bytes() == b"x" and listing(folder) == {path.name: b"x"}


def test_export_model_obeys_force(tmp_path, capsys):
    out = tmp_path / "m.xml"
    out.write_text("mine")
    assert main(["export-model", "paper", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err and out.read_text() == "mine"
    assert main(["export-model", "paper", str(out), "--force"]) == 0
    assert out.read_text().startswith("<mujoco")
