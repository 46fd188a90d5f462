"""MJCF, the spacecraft's MuJoCo model, in one place: read a user's file and check it
(:mod:`~testbed.config.mjcf.read`), or build one from a configuration
(:mod:`~testbed.config.mjcf.build`); what MuJoCo is handed and what it says
(:mod:`~testbed.config.mjcf.source`). Nothing here writes a file: ``testbed export-model``
writes :func:`model_xml` (:func:`testbed.api.recordings.export_model`).

Importing this package imports MuJoCo; :mod:`testbed.config` imports it only where a
scenario names an MJCF file.
"""

from testbed.config.mjcf.build import build_model, build_spec, locked_inertia, model_xml
from testbed.config.mjcf.read import (EXACT_BUS_INERTIA, MjcfError, WheelLayout, compile_mjcf, read_mjcf,
                                      spacecraft_from_model, spin_axes, wheel_layout)

__all__ = ["EXACT_BUS_INERTIA", "MjcfError", "WheelLayout", "build_model", "build_spec", "compile_mjcf",
           "locked_inertia", "model_xml", "read_mjcf", "spacecraft_from_model", "spin_axes", "wheel_layout"]
