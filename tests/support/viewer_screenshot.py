"""Serve a recording with ``testbed view --web``, load it in headless Chromium, save a screenshot.

    python -m tests.support.viewer_screenshot RUN.rrd OUT.png [--port P] [--grpc-port G]
        [--width W] [--height H] [--timeout S] [--chromium PATH]
    python -m tests.support.viewer_screenshot --scenario case3-best --duration 1000 OUT.png

From the repository root. With ``--scenario`` it first records that scenario with ``testbed
run`` into a temporary folder (how docs/images/viewer-case3-best.png is made). Prints what
it checked (the page, the viewer's own state, the screenshot's pixels, the layout against
the file's blueprint) and how long each stage took. The server and the browser are stopped,
with every process they started, before it exits. Exit status: 0 when the page shows the
rendered recording in the file's layout (its views, titled, every plot over the whole run,
the time panel on the ``sim_time`` duration), 1 when a check failed (each printed as a
PROBLEM line) or a server process outlived the stop, 2 on bad usage. Needs Chromium
(Debian: ``apt-get install chromium``).
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tests.support.chromium import find_chromium
from tests.support.processes import BackgroundServer, free_port, port_open
from tests.support.rerun_web import capture_viewer
from testbed.recording import read_recording


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("paths", type=Path, nargs="+", metavar="[RUN.rrd] OUT.png")
    p.add_argument("--scenario", help="record this scenario first (testbed run, MuJoCo truth, seed 0)")
    p.add_argument("--duration", type=float, default=1000.0, help="seconds of --scenario (default 1000)")
    p.add_argument("--port", type=int, default=None, help="web viewer port (default: a free one)")
    p.add_argument("--grpc-port", type=int, default=None, help="data port (default: a free one)")
    p.add_argument("--width", type=int, default=1600, help="viewport width [px] (default 1600)")
    p.add_argument("--height", type=int, default=1000, help="viewport height [px] (default 1000)")
    p.add_argument("--timeout", type=float, default=90.0, help="seconds the viewer may take to render (default 90)")
    p.add_argument("--chromium", default=None, help="Chromium executable (default /usr/bin/chromium or on $PATH)")
    args = p.parse_args(argv)
    if len(args.paths) != (1 if args.scenario else 2):
        p.error("give RUN.rrd OUT.png, or --scenario NAME OUT.png")
    args.out = args.paths[-1]
    if not args.scenario:
        return shoot(args.paths[0], args, p)
    root = Path(__file__).resolve().parents[2]
    with tempfile.TemporaryDirectory() as tmp:  # run there: the document shows the default runs/... name
        done = subprocess.run([sys.executable, "-m", "testbed", "run", args.scenario, "--duration", repr(args.duration),
                               "--quiet", "--json"], check=True, capture_output=True, text=True, cwd=tmp,
                              env=dict(os.environ, PYTHONPATH=str(root)))
        (run,) = Path(tmp, "runs").glob("*.rrd")
        print(done.stderr.strip())
        return shoot(run, args, p)


def shoot(recording: Path, args, p) -> int:
    """Serve ``recording``, load it, save the screenshot, print the checks; the exit status."""
    expected = read_recording(recording)
    chromium = args.chromium or find_chromium()
    if chromium is None:
        p.error("no Chromium found: install it (Debian: apt-get install chromium) or pass --chromium")
    web_port = args.port or free_port()
    grpc_port = args.grpc_port or free_port()
    if web_port == grpc_port:
        p.error(f"--port and --grpc-port are both {web_port}: the viewer needs two ports")

    t0 = time.monotonic()
    server = BackgroundServer([sys.executable, "-m", "testbed", "view", recording, "--web",
                               "--port", web_port, "--grpc-port", grpc_port], [web_port, grpc_port])
    with server:
        serve_s = time.monotonic() - t0
        found = re.search(r"serving the web viewer at (\S+)", server.output())
        if not found:
            print(f"testbed view printed no URL:\n{server.output()}", file=sys.stderr)
            return 1
        url = found.group(1)
        capture = capture_viewer(url, executable=chromium, width=args.width, height=args.height,
                                 timeout_s=args.timeout, expected=expected)
    ports_free = not port_open(web_port) and not port_open(grpc_port)
    args.out.write_bytes(capture.png)

    page, state, px = capture.page, capture.state, capture.pixels
    print(f"url             {url}")
    print(f"screenshot      {args.out} ({px.width}x{px.height})")
    if page is not None:
        print(f"page            title {page.title!r}, app started {page.app_started}, panicked {page.panicked}, "
              f"canvas {page.canvas_width}x{page.canvas_height} visible {page.canvas_visible}")
    if state is not None:
        timelines = ", ".join(f"{t.name} ({t.kind}) {t.start / 1e9:g}..{t.end / 1e9:g} s" if t.end is not None
                              else t.name for t in state.active_timelines.values())
        classes = sorted({v.view_class for v in state.views})
        reports = sum(len(v.reports) for v in state.views)
        print(f"viewer          {state.viewer_version}, active {state.active_store_id}, timelines {timelines}")
        print(f"views           {len(state.views)} ({', '.join(classes)}) of the file's {len(expected.views)}, "
              f"{sum(v.visible for v in state.views)} visible, {reports} reports")
    print(f"pixels          {px.distinct_colours} colours, background {px.background} "
          f"({px.background_fraction:.1%}), chromatic {px.chromatic_fraction:.2%}, "
          f"coloured tiles {px.chromatic_tiles}/{px.tiles}")

    def secs(v):
        return "-" if v is None else f"{v:.1f} s"

    print(f"timings         server {serve_s:.1f} s, browser {secs(capture.browser_start_s)}, app started "
          f"{secs(capture.app_start_s)}, data {secs(capture.data_loaded_s)}, rendered {secs(capture.rendered_s)}")
    print(f"stopped         {len(server.tree)} server processes, {len(server.survivors)} outlived the stop, "
          f"ports free {ports_free}")
    problems = list(capture.problems)
    if server.survivors:
        problems.append(f"server processes {sorted(server.survivors)} outlived SIGTERM to `testbed view`")
    if not ports_free:
        problems.append(f"port {web_port} or {grpc_port} still open after the stop")
    for problem in problems:
        print(f"PROBLEM         {problem}")
    print("rendered" if not problems else "NOT rendered")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
