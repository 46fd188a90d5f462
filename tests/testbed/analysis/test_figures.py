"""Figures from recordings: the same at run time and from the file, the run's own arrays, the layout."""

import dataclasses
import struct

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb

from testbed import cli
from testbed.analysis.figures import DPI, build_figures, compare_recording_series, save_figures
from testbed.config import get_scenario
from testbed.recording import read_recording, write_compare_recording, write_crosscheck_recording, write_run_recording
from testbed.recording.streams import wheel_colors
from testbed.run import run
from testbed.run.crosscheck import TARGETS, run_crosscheck

F32 = dict(rtol=1e-6, atol=1e-7)  # arrows are stored float32


def record(tmp_path, name, duration, **changes):
    scn = get_scenario(name).replace(duration=duration, **changes)
    result = run(scn)
    path = write_run_recording(result, scn, tmp_path / f"{name}-seed{scn.seed}.rrd", "cmd")
    return result, read_recording(path)


@pytest.fixture(scope="module")
def case3(tmp_path_factory):
    return record(tmp_path_factory.mktemp("fig"), "paper-case3", 12.0)


def lines(fig):
    return [line for ax in fig.axes for line in ax.get_lines()]


def png_size(path):
    width, height = struct.unpack(">II", path.read_bytes()[16:24])
    return width, height


def test_figures_at_run_time_are_the_files_drawn_from_the_recording(tmp_path):
    rrd = tmp_path / "r.rrd"
    assert cli.main(["run", "paper-case3", "--duration", "6", "--out", str(rrd), "--figures", str(tmp_path / "a")]) == 0
    assert cli.main(["figures", str(rrd), "--out", str(tmp_path / "b")]) == 0
    at_run = {p.name: p.read_bytes() for p in (tmp_path / "a").iterdir()}
    later = {p.name: p.read_bytes() for p in (tmp_path / "b").iterdir()}
    assert len(at_run) == 12 and at_run == later


def test_vector_formats_are_reproducible(tmp_path, case3):
    def two_figures():
        return {k: f for k, f in build_figures([case3[1]]).items() if k.endswith(("_param_error", "_axes"))}

    figures = two_figures(), two_figures()  # the same data drawn twice
    for fmt in ("svg", "pdf"):
        first, second = (save_figures(f, tmp_path / str(i), fmt) for i, f in enumerate(figures))
        assert len(first) == 2 and [p.read_bytes() for p in first] == [p.read_bytes() for p in second], fmt


def test_one_run_plots_the_runs_own_arrays(case3):
    result, rec = case3
    S = result.series
    figs = {k.split("_", 1)[1]: f for k, f in build_figures([rec]).items()}  # drop the "paper-case3-seed0_" prefix
    for name, expected, t in (("bus_rate", S.omega_BN_B, S.t), ("wheel_rates", S.nu, S.t),
                              ("param_error", S.theta_error, S.t), ("axis_error", S.axis_error_deg, S.t),
                              ("momentum_error", S.h_error, S.t), ("trace_P", S.trace_P[:, None], S.t),
                              ("gram_eig", S.gram_eig, S.t), ("excitation", S.n, S.t[:-1]),
                              ("param_error_norm", np.linalg.norm(S.theta_error, axis=1)[:, None], S.t)):
        plotted = lines(figs[name])
        assert len(plotted) == expected.shape[1], name
        for line, column in zip(plotted, expected.T):
            np.testing.assert_array_equal(line.get_ydata(), column, err_msg=name)
            np.testing.assert_allclose(line.get_xdata(), t, atol=1e-9, err_msg=name)
    est = [ln for ln in lines(figs["axes"]) if len(ln.get_xdata()) > 2]
    true = [ln for ln in lines(figs["axes"]) if len(ln.get_xdata()) == 2]  # axhline
    np.testing.assert_allclose(np.array([ln.get_ydata() for ln in est]).T, S.theta_hat, **F32)
    np.testing.assert_allclose([ln.get_ydata()[0] for ln in true], S.theta_true, **F32)
    assert "cf. paper Fig. 14" in figs["param_error"]._suptitle.get_text()


def test_twelve_parameter_errors_are_a_colour_per_wheel_and_a_style_per_component(case3):
    fig = next(f for k, f in build_figures([case3[1]]).items() if k.endswith("_param_error"))
    styles = [(to_rgb(ln.get_color()), ln.get_linestyle()) for ln in lines(fig)]
    assert len(set(styles)) == 12
    for i, color in enumerate(wheel_colors(4)):
        wheel = styles[3 * i: 3 * i + 3]
        assert {c for c, _ in wheel} == {tuple(v / 255 for v in color)}
        assert [s for _, s in wheel] == ["-", "--", ":"]
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        rf"$\tilde a_{{{i}{c}}}$" for i in range(1, 5) for c in "xyz"]


def test_every_figure_has_a_legend_outside_the_data_units_and_a_readable_size(tmp_path, case3):
    figs = build_figures([case3[1]])
    for name, fig in figs.items():
        canvas = FigureCanvasAgg(fig)
        canvas.draw()  # the layout is final only once drawn
        renderer = canvas.get_renderer()
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        data = [ax.get_window_extent(renderer) for ax in fig.axes if ax.get_visible()]
        assert box.x0 >= max(b.x1 for b in data) - 1, name  # right of every panel
        assert all(ax.get_xlabel() == "time [s]" for ax in fig.axes if ax.get_visible() and ax.get_xlabel()), name
        assert any("[" in ax.get_ylabel() for ax in fig.axes), name  # a unit
    one_panel, four_panels = (next(k for k in figs if k.endswith(end)) for end in ("_param_error", "_axes"))
    paths = save_figures({k: figs[k] for k in (one_panel, four_panels)}, tmp_path, "png")
    assert [png_size(p) for p in paths] == [(1600, 900), (1600, 900)] and DPI == 200


def test_several_runs_overlay_a_colour_per_run_and_match_the_compare_recording(tmp_path, case3):
    result2, rec2 = record(tmp_path, "paper-case2", 8.0)
    result3, rec3 = case3
    figs = build_figures([rec2, rec3])
    prefix = f"{rec2.path.stem}_vs_{rec3.path.stem}"
    param = figs[f"{prefix}_param_error"]
    visible = [ax for ax in param.axes if ax.get_visible()]
    assert len(visible) == 12
    for m, ax in enumerate(visible):
        l2, l3 = ax.get_lines()
        np.testing.assert_array_equal(l2.get_ydata(), result2.series.theta_error[:, m])
        np.testing.assert_array_equal(l3.get_ydata(), result3.series.theta_error[:, m])
        assert to_rgb(l2.get_color()) != to_rgb(l3.get_color())
    assert [t.get_text() for t in param.legends[0].get_texts()] == ["paper-case2-seed0", "paper-case3-seed0"]

    cmp = read_recording(write_compare_recording([rec2.path, rec3.path], tmp_path / "cmp.rrd", "cmd"))
    from_runs = figs[f"{prefix}_compare"]
    from_file = build_figures([cmp])["cmp_compare"]
    assert set(compare_recording_series(cmp)) == {"paper-case2-seed0", "paper-case3-seed0"}
    ours, theirs = lines(from_runs), lines(from_file)
    assert len(ours) == len(theirs) == 2 * 5 - 1  # the gradient law has no trace P
    for a, b in zip(ours, theirs):
        np.testing.assert_array_equal(a.get_ydata(), b.get_ydata())
        assert a.get_label() == b.get_label()
    assert from_runs._suptitle.get_text() == "2 runs overlaid, a colour per run"

    # One truth for both runs (the paper's spacecraft): one dashed line per component, black, as the legend says.
    axes_fig = figs[f"{prefix}_axes"]
    dashed = [ln for ln in lines(axes_fig) if ln.get_linestyle() == "--"]
    assert len(dashed) == 12 and {to_rgb(ln.get_color()) for ln in dashed} == {(0.0, 0.0, 0.0)}
    np.testing.assert_allclose([ln.get_ydata()[0] for ln in dashed], result3.series.theta_true, **F32)
    legend = {t.get_text(): h for t, h in zip(axes_fig.legends[0].get_texts(), axes_fig.legends[0].legend_handles)}
    assert to_rgb(legend["true (dashed)"].get_color()) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("rho", [1e-5, 1 - 3e-5])
def test_rho_reads_as_its_value_without_an_offset(case3, rho):
    # A nearly constant rho on a linear axis read as 1 with a "1e-5" offset beside the ticks.
    _, rec = case3
    t_s, _ = rec.scalars["excitation/rho"]
    rec = dataclasses.replace(rec, scalars={**rec.scalars, "excitation/rho": (
        t_s, np.full((len(t_s), 1), rho) + 1e-9 * np.arange(len(t_s))[:, None])})
    fig = build_figures([rec])[f"{rec.path.stem}_rho"]
    (ax,) = [a for a in fig.axes if a.get_visible()]
    assert ax.get_yscale() == "log"
    FigureCanvasAgg(fig).draw()
    assert ax.yaxis.get_offset_text().get_text() == ""
    labels = [t.get_text() for t in ax.get_yticklabels() + ax.get_yticklabels(minor=True) if t.get_text()]
    assert labels, "no tick label on the rho axis"


def test_crosscheck_figure_plots_the_errors_against_the_targets(tmp_path):
    summaries, traces = run_crosscheck(4.0)
    rec = read_recording(write_crosscheck_recording(summaries, traces, tmp_path / "cc.rrd", "cmd"))
    (fig,) = build_figures([rec]).values()
    axes = np.array(fig.axes).reshape(4, 2)
    for c, start in enumerate(("rest", "tumble")):
        tr = traces[start]
        nu_lines = [ln for ln in axes[1, c].get_lines() if ln.get_label() != "target"]
        np.testing.assert_array_equal(np.array([ln.get_ydata() for ln in nu_lines]).T, np.abs(tr.nu_mj - tr.nu_an))
        (target,) = [ln for ln in axes[1, c].get_lines() if ln.get_label() == "target"]
        assert target.get_ydata()[0] == TARGETS["max_nu_err"]
        assert axes[1, c].get_yscale() == "log"


def test_a_recording_not_written_by_the_testbed_is_refused(tmp_path, capsys):
    import rerun as rr

    rec = rr.RecordingStream("other", recording_id="x")
    rec.save(tmp_path / "x.rrd")
    rec.log("a", rr.Scalars(1.0))
    rec.flush()
    rec.disconnect()
    assert cli.main(["figures", str(tmp_path / "x.rrd"), "--out", str(tmp_path)]) == 2
    assert "not a testbed recording" in capsys.readouterr().err
