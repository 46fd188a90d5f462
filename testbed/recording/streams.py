"""Rerun recording streams as the testbed writes them: the timeline, the ``testbed``
property that ``testbed info`` reads, colours, and scalar columns with their legend."""

from __future__ import annotations

import uuid

import numpy as np
import rerun as rr

from testbed.outputs import strict_json

TIMELINE = "sim_time"
APP_RUN, APP_CROSSCHECK, APP_COMPARE = "testbed-run", "testbed-crosscheck", "testbed-compare"
PROPERTY = "testbed"  # the recording property that holds kind, summary and command
MOMENTUM_DISPLAY_M_PER_NMS = 5.0  # 0.2 N m s (a wheel at 200 rad/s) draws 1 m long
BUS_HALF_SIZE_M = 0.4

GREEN, ORANGE, BLUE, PURPLE, WHITE, GREY = ((80, 200, 120), (255, 150, 40), (80, 160, 255),
                                            (200, 120, 255), (235, 235, 235), (160, 160, 160))
XYZ_COLORS = ((230, 80, 80), (80, 190, 80), (80, 130, 240))
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))



def open_stream(application_id: str, name: str, blueprint, *, kind: str, summary, command: str, extra=None):
    """A recording stream into memory with the blueprint (as the default) and the ``testbed``
    property; :func:`close_stream` returns its bytes for an atomic write."""
    rec = rr.RecordingStream(application_id, recording_id=f"{kind}-{uuid.uuid4().hex}")
    stream = rec.binary_stream()
    rec.send_blueprint(blueprint, make_active=False, make_default=True)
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
    """One column batch of scalars (T, k) on ``sim_time`` plus its static legend and style."""
    values = np.asarray(values, dtype=float).reshape(len(t_s), -1)
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t_s)],
                     columns=rr.Scalars.columns(scalars=values))
    rec.log(entity, rr.SeriesLines(names=names, colors=colors, widths=widths,
                                   interpolation_mode="StepAfter" if step else None), static=True)
