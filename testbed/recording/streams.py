"""Rerun recording streams as the testbed writes them: the timeline, the ``testbed``
property that ``testbed info`` reads, colours, and scalar columns with their legend.

Every sample sits on one timeline, ``sim_time``: a duration of simulated time (seconds in
the API, exact nanoseconds in the file), the timeline the readers use and the viewer opens
on. A sequence timeline would read as counts ("#100") in the viewer, not as seconds.

The blueprint is sent active as well as default: served to the web viewer (``rerun
FILE.rrd --serve-web``, what ``testbed view --web`` runs), a blueprint sent only as the
default is not applied and the viewer builds its own layout; sent active, the recording's
views open as stored, in the web viewer, the desktop viewer and a user's own ``rerun FILE.rrd``.
"""

from __future__ import annotations

import uuid

import numpy as np
import rerun as rr

from testbed.outputs import strict_json

TIMELINE = "sim_time"  # duration [ns in the file, s in the API]
APP_RUN, APP_CROSSCHECK, APP_COMPARE = "testbed-run", "testbed-crosscheck", "testbed-compare"
PROPERTY = "testbed"  # the recording property that holds kind, summary and command
MOMENTUM_DISPLAY_M_PER_NMS = 5.0  # 0.2 N m s (a wheel at 200 rad/s) draws 1 m long
BUS_HALF_SIZE_M = 0.4
TIP_RADIUS_M = 0.02  # the points at arrow tips that carry the arrows' labels

GREEN, ORANGE, BLUE, PURPLE, WHITE, GREY = ((80, 200, 120), (255, 150, 40), (80, 160, 255),
                                            (200, 120, 255), (235, 235, 235), (160, 160, 160))
XYZ_COLORS = ((230, 80, 80), (80, 190, 80), (80, 130, 240))
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


COMPONENT_SHADES = (1.0, 0.72, 0.48)  # x, y, z of one wheel's axis: the wheel's hue, darker per component


def wheel_colors(n: int) -> list[tuple]:
    """One colour per wheel i = 1..n, the same in every plot of the viewer and of the figures."""
    return [PALETTE[i % len(PALETTE)] for i in range(n)]


def index_colors(n: int) -> list[tuple]:
    """Colours for ordered eigenvalues 1..n, apart from the wheel colours (they are not wheels)."""
    return [PALETTE[(4 + i) % len(PALETTE)] for i in range(n)]


def axis_component_colors(n: int) -> list[tuple]:
    """(3n,) colours of a1x, a1y, a1z, a2x, ...: wheel i's colour, darker for y and z."""
    return [tuple(round(c * f) for c in color) for color in wheel_colors(n) for f in COMPONENT_SHADES]


def readable_scale(values, unit: str) -> tuple[float, str]:
    """``(factor, label)`` that write ``values`` in ``unit`` as ``values / factor`` in "[1e-15 N m s]":
    the power of 1000 that puts the largest magnitude in [1, 1000), so that the viewer's tick
    labels read as numbers ("120"), not as "0.000 000 000 000 1". Factor 1 for all-zero or
    non-finite values."""
    v = np.abs(np.asarray(values, dtype=float))
    peak = v[np.isfinite(v)].max(initial=0.0)
    exponent = 0 if peak == 0 else 3 * int(np.floor(np.log10(peak) / 3))
    return 10.0 ** exponent, unit if exponent == 0 else f"1e{exponent} {unit}"


def time_columns(t_s) -> list:
    """The index column of samples at ``t_s`` (T,) [s] on ``sim_time``."""
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=float))]


def open_stream(application_id: str, name: str, blueprint, *, kind: str, summary, command: str, extra=None):
    """A recording stream into memory with the blueprint (active and default, see the module
    docstring) and the ``testbed`` property; :func:`close_stream` returns its bytes for an atomic write."""
    rec = rr.RecordingStream(application_id, recording_id=f"{kind}-{uuid.uuid4().hex}")
    stream = rec.binary_stream()
    rec.send_blueprint(blueprint, make_active=True, make_default=True)
    rec.send_recording_name(name)
    fields = {"kind": kind, "summary_json": strict_json(summary), "command": command}
    fields.update({f"{k}_json": strict_json(v) for k, v in (extra or {}).items()})
    rec.send_property(PROPERTY, rr.AnyValues(**fields))
    return rec, stream


def close_stream(rec, stream) -> bytes:
    """Flush everything, the footer included, and return the ``.rrd`` bytes."""
    rec.flush()
    rec.disconnect()
    return stream.read(flush=True) or b""


def send_scalars(rec, entity: str, t_s: np.ndarray, values: np.ndarray, names: list[str], *,
                  colors=None, widths=None, step: bool = False) -> None:
    """One column batch of scalars (T, k) at ``t_s`` (T,) [s] plus its static legend and style."""
    values = np.asarray(values, dtype=float).reshape(len(t_s), -1)
    rec.send_columns(entity, indexes=time_columns(t_s),
                     columns=rr.Scalars.columns(scalars=values))
    rec.log(entity, rr.SeriesLines(names=names, colors=colors, widths=widths,
                                   interpolation_mode="StepAfter" if step else None), static=True)
