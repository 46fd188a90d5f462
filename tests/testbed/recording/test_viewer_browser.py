"""The headless-browser check of the Rerun web viewer.

The tests marked ``browser`` start Chromium and are deselected by default: run them with
``pytest -m browser tests/testbed/recording/test_viewer_browser.py``. They skip where /usr/bin/chromium
is absent. The others check the decoders against independent encoders and run always.
"""

import io
import re
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from testbed.recording import read_recording
from testbed.recording.viewer_browser import (BackgroundServer, HeadlessChromium, capture_viewer, decode_png,
                                    decode_viewer_state, find_chromium, free_port, group_pids, page_facts, pid_alive,
                                    pixel_stats, port_open, time_axis_ranges)

CHROMIUM = find_chromium(("/usr/bin/chromium",))
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="needs /usr/bin/chromium (apt-get install chromium)")
RUN_S = 30.0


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
    assert state.active_timelines["sim_time"].start == -5
    assert state.active_timelines["sim_time"].end == 30_000_000_000
    assert state.active_timelines["log_tick"].end is None
    (v,) = state.views
    assert (v.view_class, v.name, v.origin, v.visible, v.reports) == (
        "TimeSeries", "wheel rates ν [rad/s]", "/telemetry/nu", True, (("error", "no data"),))
    assert state.loading == ("Loading run.rrd…",)
    assert state.viewer_version == "0.41.0"


@pytest.fixture(scope="module")
def run_rrd(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("browser") / "run.rrd"
    subprocess.run([sys.executable, "-m", "testbed", "run", "paper-case3", "--duration", str(RUN_S), "--plant",
                    "analytic", "--out", str(path)], check=True, capture_output=True, timeout=120)
    return path


@pytest.mark.browser
@needs_chromium
def test_web_viewer_renders_the_recording(run_rrd):
    rec = read_recording(run_rrd)
    web_port, grpc_port = free_port(), free_port()
    argv = [sys.executable, "-m", "testbed", "view", run_rrd, "--web", "--port", web_port, "--grpc-port", grpc_port]
    with BackgroundServer(argv, [web_port, grpc_port]) as server:
        url = re.search(r"serving the web viewer at (\S+)", server.output()).group(1)
        assert f"127.0.0.1:{web_port}" in url and f"127.0.0.1%3A{grpc_port}" in url
        capture = capture_viewer(url, executable=CHROMIUM, timeout_s=60)  # about 15 s idle, 25 s on a loaded machine

    assert capture.problems == (), capture.problems
    # The page: the app runs and its canvas fills the viewport.
    page = capture.page
    assert page.title == "Rerun Viewer" and page.app_started and not page.panicked
    assert (page.canvas_width, page.canvas_height) == (1600, 1000) and page.canvas_visible
    # The viewer's own report names this file's recording, its 30 s and its blueprint's views.
    state = capture.state
    assert state.active_store_id == f"Recording:{rec.application_id}:{rec.recording_id}"
    assert state.active_timelines["sim_time"].start == 0
    assert state.active_timelines["sim_time"].end == pytest.approx(RUN_S * 1e9, abs=1e6)
    assert sorted((v.view_class, v.name, v.origin.lstrip("/")) for v in state.views) == sorted(
        (v["class"], v["name"], v["origin"].lstrip("/")) for v in rec.views)
    assert not [v.reports for v in state.views if v.reports]
    # The blueprint the viewer holds has the same views (time_axis_ranges reads it).
    assert {view_id: name for view_id, (_, name, _) in time_axis_ranges(capture.blueprint).items()} == {
        v.view_id: v.name for v in state.views}
    # The pixels: far more colours than the welcome page (985) and coloured data all over.
    assert capture.pixels.distinct_colours > 5000
    assert capture.pixels.chromatic_tiles > 0.25 * capture.pixels.tiles
    # The server: `testbed view` and the rerun server it started are gone, both ports free.
    assert len(server.tree) >= 2
    assert server.survivors == set()
    assert not any(map(pid_alive, server.tree))
    assert not port_open(web_port) and not port_open(grpc_port)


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
