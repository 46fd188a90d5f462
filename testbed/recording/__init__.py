"""Rerun recordings: writing runs, cross-checks and comparisons, reading them back, the viewer.

Modules: :mod:`~testbed.recording.streams` (timelines, property, colours, scalar columns),
:mod:`~testbed.recording.blueprints` (view layouts), :mod:`~testbed.recording.documents`
(markdown documents), :mod:`~testbed.recording.provenance` (versions, git revision, command),
:mod:`~testbed.recording.write` (the three writers), :mod:`~testbed.recording.read` (reader and
``testbed info``), :mod:`~testbed.recording.viewer` (the viewer command).
"""

from testbed.recording.provenance import shell_command
from testbed.recording.read import Recording, describe, read_recording
from testbed.recording.viewer import viewer_command
from testbed.recording.write import (compare_name, run_labels, run_recording_bytes, write_compare_recording,
                                     write_crosscheck_recording, write_run_recording)

__all__ = ["Recording", "compare_name", "describe", "read_recording", "run_labels", "run_recording_bytes",
           "shell_command", "viewer_command",
           "write_compare_recording", "write_crosscheck_recording", "write_run_recording"]
