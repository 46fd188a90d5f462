"""The browser harness's own parts: the decoders against independent encoders, the layout check
against hand-made viewer answers (always run), and the browser's process handling (``browser``).
"""

import io
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.support.chromium import HeadlessChromium, find_chromium
from tests.support.png import decode_png, pixel_stats
from tests.support.processes import group_pids, pid_alive
from tests.support.rerun_web import (ViewerState, ViewerTimeline, ViewerView, decode_viewer_state, layout_problems,
                                     page_facts, time_axis_ranges)
from testbed.recording import Recording

CHROMIUM = find_chromium(("/usr/bin/chromium",))
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="needs /usr/bin/chromium (apt-get install chromium)")


def png_with_filter(rgb: np.ndarray, kind: int) -> bytes:
    """An RGB PNG whose every row uses filter ``kind``, encoded straight from the PNG specification."""
    h, w, _ = rgb.shape
    rows = rgb.reshape(h, w * 3).astype(np.int64)
    out = bytearray()
    for y in range(h):
        x = rows[y]
        up = rows[y - 1] if y else np.zeros_like(x)
        left = np.concatenate([np.zeros(3, np.int64), x[:-3]])
        up_left = np.concatenate([np.zeros(3, np.int64), up[:-3]])
        if kind == 4:
            p = left + up - up_left
            pa, pb, pc = abs(p - left), abs(p - up), abs(p - up_left)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, up_left))
        else:
            pred = [np.zeros_like(x), left, up, (left + up) // 2][kind]
        out += bytes([kind]) + ((x - pred) % 256).astype(np.uint8).tobytes()

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes(out))) + chunk(b"IEND", b""))


@pytest.mark.parametrize("kind", [0, 1, 2, 3, 4])
def test_decode_png_undoes_each_filter(kind):
    rgb = np.random.default_rng(kind).integers(0, 256, size=(7, 11, 3), dtype=np.uint8)
    w, h, data = decode_png(png_with_filter(rgb, kind))
    assert (w, h) == (11, 7)
    assert data == rgb.tobytes()


def test_decode_png_matches_pillow_on_rgba():
    rgba = np.random.default_rng(5).integers(0, 256, size=(40, 30, 4), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, format="PNG")  # Pillow picks the filters
    w, h, data = decode_png(buf.getvalue())
    assert (w, h) == (30, 40)
    assert data == np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB")).tobytes()


def test_decode_png_refuses_other_formats():
    buf = io.BytesIO()
    Image.fromarray(np.zeros((4, 4), np.uint8), "L").save(buf, format="PNG")
    with pytest.raises(ValueError, match="colour type 0"):
        decode_png(buf.getvalue())
    with pytest.raises(ValueError, match="signature"):
        decode_png(b"GIF89a")


def test_pixel_stats_counts_a_known_picture():
    # 300x200 white (six 100 px tiles); a 50x40 red block across the first two tiles (800 + 1200 px),
    # a 3x3 blue dot (9 px, fewer than min_tile_pixels) in the last tile, a grey line (not chromatic).
    rgb = np.full((200, 300, 3), 255, np.uint8)
    rgb[10:50, 80:130] = (220, 30, 30)
    rgb[150:153, 250:253] = (20, 40, 230)
    rgb[120, :] = (128, 128, 128)
    stats = pixel_stats(png_with_filter(rgb, 2), tile_px=100, min_tile_pixels=20)
    assert stats.distinct_colours == 4
    assert stats.background == "#ffffff"
    assert stats.background_fraction == pytest.approx((60000 - 2000 - 9 - 300) / 60000)
    assert stats.chromatic_fraction == pytest.approx(2009 / 60000)
    assert (stats.tiles, stats.chromatic_tiles) == (6, 2)
    assert pixel_stats(png_with_filter(rgb, 2), tile_px=100, min_tile_pixels=9).chromatic_tiles == 3
    with pytest.raises(ValueError, match="chroma_min=0"):
        pixel_stats(png_with_filter(rgb, 0), chroma_min=0)


def _varint(v: int) -> bytes:
    v &= (1 << 64) - 1
    out = bytearray()
    while True:
        out.append((v & 0x7F) | (0x80 if v > 0x7F else 0))
        v >>= 7
        if not v:
            return bytes(out)


def _field(number: int, value) -> bytes:
    if isinstance(value, int):
        return _varint(number << 3) + _varint(value)
    value = value.encode() if isinstance(value, str) else value
    return _varint(number << 3 | 2) + _varint(len(value)) + value


def test_decode_viewer_state_reads_the_fields_it_names():
    # GetViewerStateResponse as viewer_control.proto numbers it; field 9 is one this decoder does not know.
    timeline = (_field(1, _field(1, "sim_time")) + _field(2, 2)
                + _field(3, _field(1, -5) + _field(2, 30_000_000_000)))
    empty_timeline = _field(1, _field(1, "log_tick"))
    recording = _field(1, "Recording:app:rid") + _field(2, timeline) + _field(2, empty_timeline)
    view = (_field(1, "id-1") + _field(2, "TimeSeries") + _field(3, "wheel rates ν [rad/s]")
            + _field(4, "/telemetry/nu") + _field(5, 1) + _field(6, _field(1, "error") + _field(2, "no data")))
    data = (_field(1, "about:recording") + _field(2, "Recording:app:rid") + _field(3, recording) + _field(5, view)
            + _field(6, "0.41.0") + _field(7, _field(1, "run.rrd") + _field(2, "Loading run.rrd…")) + _field(9, 7))
    state = decode_viewer_state(data)
    assert state.active_store_id == "Recording:app:rid"
    assert state.active_timelines["sim_time"].kind == "duration" and state.active_timelines["log_tick"].kind != "duration"
    assert state.active_timelines["sim_time"].start == -5
    assert state.active_timelines["sim_time"].end == 30_000_000_000
    assert state.active_timelines["log_tick"].end is None
    (v,) = state.views
    assert (v.view_class, v.name, v.origin, v.visible, v.reports) == (
        "TimeSeries", "wheel rates ν [rad/s]", "/telemetry/nu", True, (("error", "no data"),))
    assert state.loading == ("Loading run.rrd…",)
    assert state.viewer_version == "0.41.0"


def test_time_axis_ranges_reads_the_viewer_blueprint_json():
    # GetBlueprint's answer for a TimeSeriesView with axis_x=TimeAxis(view_range=0..100 s) beside one
    # without, as the Rerun 0.41 web viewer returned it.
    blueprint = {
        "/container/9f49": {"ContainerBlueprint": {"container_kind": "Horizontal", "contents": ["view/5429",
                                                                                              "view/a069"]}},
        "/time_panel": {"TimePanelBlueprint": {"play_state": "Following"}},
        "/view/5429": {"ViewBlueprint": {"class_identifier": "TimeSeries", "display_name": "ranged",
                                         "space_origin": "s"}},
        "/view/5429/TimeAxis": {"TimeAxis": {"view_range": {"start": {"Absolute": 0},
                                                            "end": {"Absolute": 100000000000}}}},
        "/view/5429/ViewContents": {"ViewContents": {"query": "$origin/**"}},
        "/view/a069": {"ViewBlueprint": {"class_identifier": "TimeSeries", "display_name": "default",
                                         "space_origin": "s"}},
        "/view/a069/ViewContents": {"ViewContents": {"query": "$origin/**"}},
        "/viewport": {"ViewportBlueprint": {"root_container": "9f49"}},
    }
    assert time_axis_ranges(blueprint) == {
        "5429": ("TimeSeries", "ranged", {"start": {"Absolute": 0}, "end": {"Absolute": 100000000000}}),
        "a069": ("TimeSeries", "default", None)}


@pytest.mark.browser
@needs_chromium
def test_headless_chromium_leaves_no_process_behind():
    with HeadlessChromium(CHROMIUM, width=640, height=480) as browser:
        browser.navigate("about:blank")
        pgid, profile = browser.pgid, browser._profile
        pids = group_pids(pgid, also_matching=str(profile))  # the crash handlers setsid out of the group
        assert pgid in pids
        assert page_facts(browser).app_started is False  # a page without the viewer
        w, h, _ = decode_png(browser.screenshot_png())
        assert (w, h) == (640, 480)
    assert not any(map(pid_alive, pids))
    assert not profile.exists()
    with pytest.raises(ValueError, match="width=50"):
        HeadlessChromium(CHROMIUM, width=50)


def _recording(views, end_s=30.0, timeline="sim_time") -> Recording:
    t = np.linspace(0.0, end_s, 4)
    return Recording(path=Path("r.rrd"), application_id="a", recording_id="r", kind="run", summary={}, command="c",
                     properties={}, scalars={}, temporal={("s", "Scalars:scalars"): (t, t[:, None])}, static={},
                     views=views, timeline=timeline)


def _viewer(views, ranges, timelines, panel="sim_time"):
    """A viewer state and blueprint JSON for ``views`` [(class, name, origin)] with x ``ranges``."""
    state = ViewerState(url="", active_store_id="Recording:a:r", recordings={"Recording:a:r": tuple(timelines)},
                        views=tuple(ViewerView(f"v{i}", c, n, "/" + o, True, ()) for i, (c, n, o) in enumerate(views)),
                        loading=(), viewer_version="0.41.0")
    blueprint = {"/time_panel": {"TimePanelBlueprint": {"timeline": panel}}}
    for i, ((c, n, o), r) in enumerate(zip(views, ranges)):
        blueprint[f"/view/v{i}"] = {"ViewBlueprint": {"class_identifier": c, "display_name": n, "space_origin": o}}
        if r is not None:
            blueprint[f"/view/v{i}/TimeAxis"] = {"TimeAxis": {"view_range": r}}
    return state, blueprint


FILE_VIEWS = [("TimeSeries", "wheel rates ν [rad/s]", "telemetry/nu"), ("3D", "bus", "world")]
WHOLE = {"start": {"Absolute": 0}, "end": {"Absolute": 30_000_000_000}}
DURATION = ViewerTimeline("sim_time", 0, 30_000_000_000, 2)


def test_layout_check_accepts_the_files_layout_and_names_each_difference():
    rec = _recording([{"class": c, "name": n, "origin": o, "view_range": None} for c, n, o in FILE_VIEWS])
    assert layout_problems(rec, *_viewer(FILE_VIEWS, [WHOLE, None], [DURATION])) == []
    # The viewer's own heuristic layout: views named by entity path.
    heuristic = [("TimeSeries", "telemetry/nu", "telemetry/nu"), ("3D", "/", "")]
    (p,) = layout_problems(rec, *_viewer(heuristic, [WHOLE, None], [DURATION]))
    assert "shows 2 views" in p and "missing" in p
    # A plot on the last seconds, or on a window at the cursor.
    for bad in ({"start": {"Absolute": 25_000_000_000}, "end": {"Absolute": 30_000_000_000}}, None):
        (p,) = layout_problems(rec, *_viewer(FILE_VIEWS, [bad, None], [DURATION]))
        assert "'wheel rates ν [rad/s]' opens on" in p
    # A sequence timeline ("#30"), or the time panel on another timeline.
    seq = ViewerTimeline("sim_time", 0, 30_000_000_000, 1)
    assert layout_problems(rec, *_viewer(FILE_VIEWS, [WHOLE, None], [seq])) == [
        "'sim_time' is a sequence timeline, not a duration (it would not read as seconds)"]
    problems = layout_problems(rec, *_viewer(FILE_VIEWS, [WHOLE, None], [DURATION, ViewerTimeline("sim_seconds", 0, 30, 1)],
                                             panel="sim_seconds"))
    assert problems == ["the time panel is on 'sim_seconds', not 'sim_time'", "other timelines hold data: ['sim_seconds']"]
