"""The whole workflow from Python, as a Basilisk scenario script: configure, execute, read, plot.

    python examples/python_api.py            # 300 s of Case 3, figures in runs/python-api/

``run()`` takes the knobs a study changes; the ``testbed`` command line is the same calls
(``testbed run``, ``testbed figures``).
"""

import dataclasses
from pathlib import Path

import matplotlib.pyplot as plt

from testbed.analysis.figures import write_figures
from testbed.config import get_scenario
from testbed.recording import read_recording, write_run_recording
from testbed.run import run as simulate


def run(show_plots: bool = False, duration_s: float = 300.0, horizon: int = 20, out_dir: str = "runs/python-api"):
    """Case 3 (RLS + RH-NME) with a longer planning horizon; returns the final |theta_hat - theta|."""
    scn = get_scenario("paper-case3")                                    # or testbed.config.files.scenario_from_toml
    scn = scn.replace(duration=duration_s, planner=dataclasses.replace(scn.planner, horizon=horizon))
    result = simulate(scn)                                               # MuJoCo truth, seeded sensors
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    rrd = write_run_recording(result, scn, Path(out_dir) / "case3-horizon.rrd", "python examples/python_api.py")

    rec = read_recording(rrd)                                            # what `testbed view` shows, as arrays
    t_s, err = rec.scalars["estimate/theta_error_norm"]                  # (T,) [s], (T, 1) [-]
    t_s, axis_deg = rec.scalars["estimate/axis_error_deg"]               # (T, 4) [deg]
    write_figures([rec], out_dir)                                        # the `testbed figures` set, PNG

    fig, ax = plt.subplots()
    ax.plot(t_s, axis_deg, label=[f"wheel {i + 1}" for i in range(axis_deg.shape[1])])
    ax.set(xlabel="time [s]", ylabel="axis error [deg]", title=f"{scn.name}, horizon {horizon}")
    ax.legend()
    fig.savefig(Path(out_dir) / "axis_errors.png", dpi=150)
    if show_plots:
        plt.show()
    plt.close(fig)
    return float(err[-1, 0])


if __name__ == "__main__":
    print(f"final |theta_hat - theta| = {run(show_plots=True):.4g}")
