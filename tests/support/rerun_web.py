"""Load the Rerun web viewer in headless Chromium and check what it shows against the recording.

Three independent witnesses say whether a recording was rendered:

- the page (:class:`PageFacts`): the viewer's WebAssembly app started (``window._handle``
  exists, the bundle's ``index.html`` sets it in ``on_app_started``), it has not panicked,
  and its ``<canvas id="the_canvas_id">`` is visible and fills the viewport;
- the viewer's own report (:class:`ViewerState`, the ``GetViewerStateResponse`` of Rerun's
  viewer-control API, read through ``window._handle.viewer_state()``): the active recording,
  its timelines with their type and time ranges, the blueprint's views and the errors they
  report, and what is still loading;
- the screenshot's pixels (:class:`~tests.support.png.PixelStats`): a blank or loading page
  has a handful of colours; the viewer chrome is grey; plotted data is coloured and spread
  over the screen.

:func:`layout_problems` then compares what the viewer holds with the file: the view titles
against the recording's blueprint, every time-series view's x range against the run's
span, and the timeline the time panel shows and its type.
"""

from __future__ import annotations

import collections
import contextlib
import json
import time
from dataclasses import dataclass

from tests.support.chromium import HeadlessChromium, ViewerBrowserError
from tests.support.png import PixelStats, pixel_stats

# Rendered-check thresholds, set from screenshots at 1600x1000 (numbers in the docstrings): the
# colour count sits between the welcome page's 985 and the fewest a recording drew on a fresh
# machine (1991, a compare recording); the viewer's own state is the stronger check.
MIN_DISTINCT_COLOURS = 1400
MIN_CHROMATIC_TILE_FRACTION = 0.10

TIME_TYPES = {1: "sequence", 2: "duration", 3: "timestamp"}  # viewer_control.proto TimeType, as measured

# --- Protocol buffers: just enough to read the viewer's GetViewerStateResponse -------------------

def _varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, i


def _fields(data: bytes) -> dict[int, list]:
    """Protobuf wire format → ``{field number: [values]}``: ints for varints, bytes otherwise."""
    out = collections.defaultdict(list)
    i = 0
    while i < len(data):
        key, i = _varint(data, i)
        wire = key & 7
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 2:
            n, i = _varint(data, i)
            value, i = data[i:i + n], i + n
        elif wire in (1, 5):
            n = 8 if wire == 1 else 4
            value, i = data[i:i + n], i + n
        else:
            raise ValueError(f"protobuf wire type {wire} at byte {i} is not one of 0, 1, 2, 5")
        out[key >> 3].append(value)
    return out


def _text(fields: dict, number: int) -> str | None:
    return fields[number][0].decode() if fields.get(number) else None


def _int64(fields: dict, number: int) -> int:
    v = fields[number][0] if fields.get(number) else 0  # proto3 omits zeros
    return v - (1 << 64) if v >= 1 << 63 else v


@dataclass(frozen=True)
class ViewerTimeline:
    """One timeline of an open recording: ``start``, ``end`` in its units (ns for durations), None
    if empty; ``time_type`` the viewer-control ``TimeType`` number (:data:`TIME_TYPES`)."""

    name: str
    start: int | None
    end: int | None
    time_type: int = 0

    @property
    def kind(self) -> str:
        """"sequence", "duration" or "timestamp" (how the viewer writes its times)."""
        return TIME_TYPES.get(self.time_type, f"unknown ({self.time_type})")


@dataclass(frozen=True)
class ViewerView:
    """One view of the viewer's current blueprint, with the ``(severity, summary)`` reports it shows."""

    view_id: str
    view_class: str
    name: str
    origin: str
    visible: bool
    reports: tuple


@dataclass(frozen=True)
class ViewerState:
    """What the viewer says it shows (Rerun's viewer-control ``GetViewerStateResponse``).

    Attributes
    ----------
    url : str
        The viewer's location, e.g. ``about:recording?app_id=...&recording_id=...``.
    active_store_id : str or None
        ``Recording:{application_id}:{recording_id}`` of the recording on screen.
    recordings : dict
        ``{store_id: (ViewerTimeline, ...)}`` for every open recording.
    views : tuple of ViewerView
    loading : tuple of str
        Sources still loading; empty once everything has arrived.
    viewer_version : str or None
    """

    url: str
    active_store_id: str | None
    recordings: dict
    views: tuple
    loading: tuple
    viewer_version: str | None

    @property
    def active_timelines(self) -> dict[str, ViewerTimeline]:
        """The active recording's timelines by name (empty without an active recording)."""
        return {t.name: t for t in self.recordings.get(self.active_store_id, ())}


def decode_viewer_state(data: bytes) -> ViewerState:
    """Decode an encoded ``GetViewerStateResponse`` (Rerun 0.41 viewer_control.proto field numbers)."""
    m = _fields(data)
    recordings = {}
    for raw in m.get(3, []):
        r = _fields(raw)
        timelines = []
        for raw_t in r.get(2, []):
            t = _fields(raw_t)
            span = _fields(t[3][0]) if t.get(3) else None
            timelines.append(ViewerTimeline(name=_text(_fields(t[1][0]), 1), start=None if span is None else
                                            _int64(span, 1), end=None if span is None else _int64(span, 2),
                                            time_type=t.get(2, [0])[0]))
        recordings[_text(r, 1)] = tuple(timelines)
    views = []
    for raw in m.get(5, []):
        v = _fields(raw)
        reports = tuple((_text(f, 1), _text(f, 2)) for f in map(_fields, v.get(6, [])))
        views.append(ViewerView(view_id=_text(v, 1), view_class=_text(v, 2), name=_text(v, 3) or "",
                                origin=_text(v, 4) or "", visible=bool(v.get(5, [0])[0]), reports=reports))
    loading = tuple(_text(_fields(raw), 2) or _text(_fields(raw), 1) for raw in m.get(7, []))
    return ViewerState(url=_text(m, 1) or "", active_store_id=_text(m, 2), recordings=recordings,
                       views=tuple(views), loading=loading, viewer_version=_text(m, 6))


# --- The Rerun web viewer -------------------------------------------------------------------------

@dataclass(frozen=True)
class PageFacts:
    """What the page's DOM says about the viewer app.

    Attributes
    ----------
    title : str
        ``document.title`` ("Rerun Viewer").
    app_started : bool
        ``window._handle`` is set: the WebAssembly loaded and the app started.
    panicked : bool
    panic_message : str
    canvas_visible : bool
        The ``#the_canvas_id`` canvas carries the class ``visible`` (``index.html`` swaps it in).
    canvas_width, canvas_height : int
        The canvas's drawing buffer [px].
    center_text : str
        The text of the loading/error box in the middle (empty once the app runs).
    """

    title: str
    app_started: bool
    panicked: bool
    panic_message: str
    canvas_visible: bool
    canvas_width: int
    canvas_height: int
    center_text: str


_PAGE_FACTS_JS = """(() => {
  const c = document.getElementById('the_canvas_id');
  const t = document.getElementById('center_text');
  const h = window._handle;
  const panicked = !!(h && h.has_panicked());
  return {title: document.title, app_started: !!h, panicked: panicked,
          panic_message: panicked ? String(h.panic_message()) : '',
          canvas_visible: !!c && c.classList.contains('visible'),
          canvas_width: c ? c.width : 0, canvas_height: c ? c.height : 0,
          center_text: t ? t.innerText.trim() : ''};
})()"""


@dataclass(frozen=True)
class ViewerCapture:
    """One load of the web viewer: what it showed and how long each stage took.

    Attributes
    ----------
    png : bytes
        The last screenshot.
    page : PageFacts
    state : ViewerState
    pixels : PixelStats
    blueprint : dict or None
        The active blueprint (:func:`viewer_blueprint`), None if the app never ran.
    problems : tuple of str
        Why the page does not count as a rendered recording; empty when it does.
    browser_start_s, app_start_s, data_loaded_s, rendered_s : float or None
        Seconds from browser launch to DevTools ready, and from navigation until the app
        started (WebAssembly downloaded, compiled and running), until the recording had
        arrived, and until the screenshot passed the checks. None for a stage not reached.
    """

    png: bytes
    page: PageFacts
    state: ViewerState | None
    pixels: PixelStats
    blueprint: dict | None
    problems: tuple
    browser_start_s: float
    app_start_s: float | None
    data_loaded_s: float | None
    rendered_s: float | None


def page_facts(browser: HeadlessChromium) -> PageFacts:
    """Read :class:`PageFacts` from the page."""
    return PageFacts(**browser.evaluate(_PAGE_FACTS_JS))


def viewer_state(browser: HeadlessChromium) -> ViewerState:
    """The viewer's :class:`ViewerState` (needs a started app)."""
    return decode_viewer_state(bytes(browser.evaluate("Array.from(window._handle.viewer_state())")))


def viewer_blueprint(browser: HeadlessChromium) -> dict:
    """The active blueprint as JSON, keyed by blueprint entity path (viewer-control ``GetBlueprint``).

    E.g. ``{"/view/<id>": {"ViewBlueprint": {"class_identifier": "TimeSeries", "display_name":
    "trace P", "space_origin": "estimate/trace_P"}}, "/view/<id>/TimeAxis": {"TimeAxis":
    {"view_range": {"start": {"Absolute": 0}, "end": {"Absolute": 100000000000}}}}, ...}``.
    """
    # ViewerControlRequest{get_blueprint (field 12) = GetBlueprintRequest{}}: tag 12 << 3 | 2, length 0.
    raw = browser.evaluate("window._handle.viewer_control(new Uint8Array([98, 0])).then(r => Array.from(r))",
                           await_promise=True)
    response = _fields(_fields(bytes(raw))[12][0])  # ViewerControlResponse.get_blueprint
    return json.loads(_text(response, 2))


def time_axis_ranges(blueprint: dict) -> dict[str, tuple]:
    """``{view_id: (class, display name, view_range)}`` for every view of a :func:`viewer_blueprint`.

    ``view_range`` is the view's ``TimeAxis`` range as the blueprint JSON has it, e.g.
    ``{"start": {"Absolute": 0}, "end": {"Absolute": 100000000000}}`` (ns), or None where the
    blueprint sets none: a time-series view then opens on the viewer's default window, a few
    tens of seconds around the time cursor.
    """
    views = {}
    for path, archetypes in blueprint.items():
        parts = path.strip("/").split("/")
        if len(parts) == 2 and parts[0] == "view" and "ViewBlueprint" in archetypes:
            vb = archetypes["ViewBlueprint"]
            axis = blueprint.get(f"{path}/TimeAxis", {}).get("TimeAxis", {})
            views[parts[1]] = (vb.get("class_identifier"), vb.get("display_name"), axis.get("view_range"))
    return views


def rendered_problems(page: PageFacts, state: ViewerState | None, pixels: PixelStats, *,
                      min_distinct_colours: int = MIN_DISTINCT_COLOURS,
                      min_chromatic_tile_fraction: float = MIN_CHROMATIC_TILE_FRACTION) -> list[str]:
    """Why the page does not show a rendered recording (an empty list when it does).

    The page must run the app (no panic, canvas visible and filling the viewport), the viewer
    must report an active recording whose timelines hold data, nothing still loading, views
    without error reports, and the screenshot must hold at least ``min_distinct_colours``
    colours with chromatic pixels in at least ``min_chromatic_tile_fraction`` of its tiles.
    The defaults separate a recording (about 13000 colours, 46 % of tiles for a run; 1991
    colours seen for a compare) from the welcome page (985 colours, 2 % of tiles) and the
    loading page (2 colours, no tiles).
    """
    problems = []
    if not page.app_started:
        problems.append(f"the viewer app has not started (page shows {page.center_text!r})")
    if page.panicked:
        problems.append(f"the viewer panicked: {page.panic_message}")
    if not page.canvas_visible or (page.canvas_width, page.canvas_height) != (pixels.width, pixels.height):
        problems.append(f"canvas visible={page.canvas_visible} at {page.canvas_width}x{page.canvas_height}, "
                        f"viewport {pixels.width}x{pixels.height}")
    if state is not None:
        timelines = state.active_timelines
        if state.active_store_id is None or not state.active_store_id.startswith("Recording:"):
            problems.append(f"no active recording (active store {state.active_store_id!r})")
        elif not any(t.end is not None for t in timelines.values()):
            problems.append(f"the active recording has no data on any timeline ({sorted(timelines)})")
        if state.loading:
            problems.append(f"still loading: {'; '.join(state.loading)}")
        if not any(v.visible for v in state.views):
            problems.append(f"no visible view (of {len(state.views)})")
        problems += [f"view {v.name!r} reports {s}: {summary}" for v in state.views for s, summary in v.reports
                     if s == "error"]
    if pixels.distinct_colours < min_distinct_colours:
        problems.append(f"screenshot has {pixels.distinct_colours} distinct colours (< {min_distinct_colours})")
    if pixels.chromatic_tiles < min_chromatic_tile_fraction * pixels.tiles:
        problems.append(f"coloured data in {pixels.chromatic_tiles} of {pixels.tiles} tiles "
                        f"(< {min_chromatic_tile_fraction:.0%})")
    return problems


def time_panel_timeline(blueprint: dict) -> str | None:
    """The timeline the time panel of a :func:`viewer_blueprint` is set to (None: the viewer's choice)."""
    return blueprint.get("/time_panel", {}).get("TimePanelBlueprint", {}).get("timeline")


def layout_problems(rec, state: ViewerState, blueprint: dict | None, timeline: str = "sim_time") -> list[str]:
    """Where what the viewer holds differs from the recording ``rec`` (a
    :class:`testbed.recording.Recording`); an empty list when it shows the file's layout.

    The viewer's views must be the blueprint's, with the same class, title and origin; every
    time-series view's x range must be absolute and span 0 .. the end of ``rec``'s data (ns,
    to 1 ms); the time panel must be on ``timeline``, a duration (the viewer writes it in
    seconds, minutes, hours) holding the same span, and no other timeline may hold data.
    """
    problems = []
    shown = collections.Counter((v.view_class, v.name, v.origin.lstrip("/")) for v in state.views)
    stored = collections.Counter((v["class"], v["name"], v["origin"].lstrip("/")) for v in rec.views)
    if shown != stored:
        missing, extra = stored - shown, shown - stored
        problems.append(f"the viewer shows {sum(shown.values())} views, the file's blueprint has "
                        f"{sum(stored.values())}: missing {sorted(missing)[:4]}, not in the file {sorted(extra)[:4]}")
    if blueprint is None:
        return problems + ["the viewer returned no blueprint"]
    end_ns = round(rec.time_range_s[1] * 1e9)
    whole = {"start": {"Absolute": 0}, "end": {"Absolute": end_ns}}
    for view_class, name, view_range in time_axis_ranges(blueprint).values():
        if view_class != "TimeSeries":
            continue
        ends = view_range and {k: v.get("Absolute") for k, v in view_range.items()}
        if not ends or ends["start"] != 0 or ends["end"] is None or abs(ends["end"] - end_ns) > 1e6:
            problems.append(f"time series {name!r} opens on {view_range}, not the whole run {whole}")
    panel = time_panel_timeline(blueprint)
    if panel != timeline:
        problems.append(f"the time panel is on {panel!r}, not {timeline!r}")
    timelines = {t.name: t for t in state.active_timelines.values() if t.end is not None}
    t = timelines.get(timeline)
    if t is None:
        problems.append(f"no {timeline!r} timeline with data (timelines {sorted(timelines)})")
    else:
        if t.kind != "duration":
            problems.append(f"{timeline!r} is a {t.kind} timeline, not a duration (it would not read as seconds)")
        if t.start != 0 or abs(t.end - end_ns) > 1e6:
            problems.append(f"{timeline!r} holds {t.start} .. {t.end} ns, the file 0 .. {end_ns} ns")
    if set(timelines) - {timeline}:
        problems.append(f"other timelines hold data: {sorted(set(timelines) - {timeline})}")
    return problems


def capture_viewer(url: str, *, executable: str | None = None, width: int = 1600, height: int = 1000,
                   timeout_s: float = 60.0, poll_s: float = 0.5, expected=None, browser=None) -> ViewerCapture:
    """Open a Rerun web viewer URL in headless Chromium, wait until it renders, screenshot it.

    Polls the page until the app starts, then the viewer state until the recording has
    arrived, then screenshots until :func:`rendered_problems` finds none and, given the
    ``expected`` recording (a :class:`testbed.recording.Recording`), :func:`layout_problems`
    finds none either, all within ``timeout_s`` [s] from navigation. Without a started
    ``browser`` (a :class:`HeadlessChromium`, which several loads may share: it caches the
    viewer's WebAssembly) one is started and killed before this returns.

    Returns
    -------
    ViewerCapture
        With the problems of the last screenshot when the deadline passed first.

    Raises
    ------
    ViewerBrowserError
        The browser failed or the URL could not be loaded.
    """
    with contextlib.nullcontext(browser) if browser else HeadlessChromium(executable, width=width,
                                                                           height=height) as browser:
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        browser.navigate(url)
        app_start_s = data_loaded_s = None
        state = None
        while True:
            try:
                page = page_facts(browser)
            except ViewerBrowserError:  # the page's first document is still being replaced
                page = None
            if page is not None and page.app_started and app_start_s is None:
                app_start_s = time.monotonic() - t0
            if page is not None and page.app_started and not page.panicked:
                state = viewer_state(browser)
                if (data_loaded_s is None and not state.loading and state.views
                        and any(t.end is not None for t in state.active_timelines.values())):
                    data_loaded_s = time.monotonic() - t0
            if data_loaded_s is not None or (page is not None and page.panicked) or time.monotonic() > deadline:
                png = browser.screenshot_png()
                pixels = pixel_stats(png)
                problems = rendered_problems(page, state, pixels) if page else ["the page never ran a script"]
                blueprint = viewer_blueprint(browser) if state is not None and state.views else None
                if expected is not None and state is not None:
                    problems += layout_problems(expected, state, blueprint)
                if not problems or (page is not None and page.panicked) or time.monotonic() > deadline:
                    rendered_s = None if problems else time.monotonic() - t0
                    return ViewerCapture(png=png, page=page, state=state, pixels=pixels, blueprint=blueprint,
                                         problems=tuple(problems),
                                         browser_start_s=browser.start_s, app_start_s=app_start_s,
                                         data_loaded_s=data_loaded_s, rendered_s=rendered_s)
            time.sleep(poll_s)
