"""The web viewer shows each recording as the file lays it out, checked in headless Chromium.

Marked ``browser`` and deselected by default: ``pytest -m browser`` (about 2 minutes on 2 cores;
skipped where /usr/bin/chromium is absent, Debian: ``apt-get install chromium``). Each test
serves a recording as a user would, loads the printed URL in a fresh browser profile, and
checks the viewer's own report and blueprint against the file (:func:`layout_problems`): the
views and their titles, every time series on 0 .. the run's end, the time panel on
``sim_time``, a duration. The screenshot must show a rendered recording.
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.chromium import HeadlessChromium, find_chromium
from tests.support.processes import BackgroundServer, free_port, pid_alive, wait_ports_closed
from tests.support.rerun_web import capture_viewer
from testbed.recording import read_recording
from testbed.recording.viewer import RERUN_CLI

ROOT = Path(__file__).resolve().parents[3]
CHROMIUM = find_chromium(("/usr/bin/chromium",))
pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(CHROMIUM is None, reason="needs /usr/bin/chromium (apt-get install chromium)")]
RUN_S = 30.0


def run_cli(*args) -> None:
    subprocess.run([sys.executable, "-m", "testbed", *map(str, args)], check=True, capture_output=True, timeout=180,
                   cwd=ROOT)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("browser")
    paths = {"run": tmp / "case3-best.rrd", "other": tmp / "case2.rrd", "compare": tmp / "compare.rrd",
             "crosscheck": tmp / "crosscheck.rrd"}
    run_cli("run", "case3-best", "--duration", RUN_S, "--plant", "analytic", "--out", paths["run"])
    run_cli("run", "paper-case2", "--duration", RUN_S / 2, "--plant", "analytic", "--out", paths["other"])
    run_cli("compare", paths["run"], paths["other"], "--out", paths["compare"])
    run_cli("crosscheck", "--duration", 20, "--out", paths["crosscheck"])
    return paths


@pytest.fixture(scope="module")
def browser():
    """One browser for the module's loads, and one web port: the viewer's WebAssembly is fetched and
    compiled once."""
    with HeadlessChromium(CHROMIUM) as b:
        yield b


@pytest.fixture(scope="module")
def web_port() -> int:
    return free_port()


def load(browser, argv, rec, ports, url=None):
    """Serve with ``argv`` on ``ports``, load the URL it prints (or ``url``) and check it against ``rec``."""
    with BackgroundServer(argv, ports, cwd=ROOT) as server:
        if url is None:
            lines = [line for line in server.output().splitlines() if "http" in line]
            assert len(lines) == 1, server.output()  # one URL, no second `localhost` one
            url = re.search(r"serving the web viewer at (\S+)", lines[0]).group(1)
            assert "\x1b[" not in server.output()  # no colour codes into a log
        capture = capture_viewer(url, browser=browser, timeout_s=90, expected=rec)
    assert capture.problems == (), capture.problems
    assert capture.state.active_store_id == f"Recording:{rec.application_id}:{rec.recording_id}"
    # The server and everything it started are gone, both ports free.
    assert len(server.tree) >= 2 and server.survivors == set() and not any(map(pid_alive, server.tree))
    assert wait_ports_closed(ports) == {}
    return capture


@pytest.mark.parametrize("kind", ["run", "compare", "crosscheck"])
def test_testbed_view_web_shows_the_files_layout_over_the_whole_run(recordings, browser, web_port, kind):
    rec = read_recording(recordings[kind])
    assert rec.kind == kind
    assert sum(v["class"] == "TimeSeries" for v in rec.views) >= 5
    web, grpc = web_port, free_port()
    capture = load(browser, [sys.executable, "-m", "testbed", "view", recordings[kind], "--web", "--port", web,
                    "--grpc-port", grpc], rec, [web, grpc])
    if kind == "run":
        assert capture.pixels.distinct_colours > 5000  # the welcome page has about 1000
        assert capture.pixels.chromatic_tiles > 0.25 * capture.pixels.tiles


def test_a_users_own_rerun_serve_web_shows_the_files_layout(recordings, browser, web_port):
    # `rerun FILE.rrd --serve-web`, the wheel's own command, without the testbed in between.
    rec = read_recording(recordings["run"])
    web, grpc = web_port, free_port()
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    load(browser, [*RERUN_CLI, recordings["run"], "--serve-web", "--web-viewer-port", web, "--port", grpc], rec, [web, grpc],
         url=url)
