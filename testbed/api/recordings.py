"""Files made from recordings: a comparison recording, figures, and a preset's MJCF.

``testbed compare``, ``testbed figures`` and ``testbed export-model`` are one call each. Every
output is checked before any work and refused where it exists (unless ``force``); each is
written atomically with signals held, so a file that exists is whole.
"""

from __future__ import annotations

from pathlib import Path

from testbed.api.runs import refuse_existing
from testbed.inputs import regular_file
from testbed.outputs import check_not_input, check_output_dir, check_output_file, check_output_path, replacing
from testbed.signals import interrupts_held


def compare(paths: list[str | Path], out: str | Path | None = None, force: bool = False) -> Path:
    """Overlay run recordings ``paths`` in one recording (default ``compare_<A>_vs_<B>.rrd`` beside
    the first); returns its path. An output that is one of the inputs is refused, even with ``force``."""
    from testbed.recording import compare_name, shell_command, write_compare_recording

    for path in paths:
        regular_file(path, "recording", missing_ok=True)
    out = check_output_path(out or Path(paths[0]).parent / f"compare_{compare_name(paths)}.rrd")
    check_not_input(out, paths)  # not even with force: it would replace a run's recording
    refuse_existing([out], force)
    command = shell_command(["compare", *map(str, paths), "--out", str(out)])
    with interrupts_held(), replacing(force):  # claimed: of two writers of one name, one wins
        return write_compare_recording(paths, out, command)


def figures(paths: list[str | Path], out: str | Path = "figures", fmt: str = "png", force: bool = False) -> list[Path]:
    """The figures of run, compare and cross-check recordings (several runs overlaid) into the
    folder ``out`` as ``fmt`` (png, svg, pdf); returns the files written."""
    from testbed.analysis.figures import build_figures, save_figures
    from testbed.recording import read_recording

    recordings = [read_recording(regular_file(p, "recording", missing_ok=True)) for p in paths]  # before the folder
    out = check_output_dir(out)
    built = build_figures(recordings)
    refuse_existing([out / f"{stem}.{fmt}" for stem in built], force)
    with interrupts_held(), replacing(force):  # the folder's files claimed together
        return save_figures(built, out, fmt)


def export_model(preset: str, path: str | Path, force: bool = False) -> Path:
    """Write spacecraft preset ``preset`` as MJCF at full precision (:func:`testbed.config.mjcf.model_xml`)."""
    from testbed.config.spacecraft import PRESETS
    from testbed.outputs import write_bytes_atomic

    if preset not in PRESETS:
        raise ValueError(f"unknown spacecraft preset {preset!r}; choose from {sorted(PRESETS)}")
    path = check_output_file(path, ".xml")
    refuse_existing([path], force)
    from testbed.config.mjcf import model_xml

    with interrupts_held():
        return write_bytes_atomic(path, model_xml(PRESETS[preset]).encode(), replace=force)
