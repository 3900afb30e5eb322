"""Every script of ``examples/`` runs, as a researcher runs it (``python examples/X.py``, a real
subprocess), in its short form, and says what it claims: the figures exist, grip-force control
holds the grasp the paper's design loses, the sweep's runs are all ok, the controller side tracks
the stand-in robot, a bag's arrays equal the run's CSV. The ROS examples run on the test's own
domain with localhost-only discovery (``ros_env``); every process is reaped (``procs``)."""

from __future__ import annotations

import csv
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_engine import read_csv

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
#: wall-time limit of one example, s (the short forms take 2-20 s)
TIMEOUT_S = 180


def _env(base=None) -> dict:
    """``base`` (default the test's environment) with this tree first on the path: a script's
    own directory is examples/, and the venv's install may point at another checkout."""
    env = dict(os.environ if base is None else base)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _run(procs, script: str, *args, env=None) -> str:
    """Run ``examples/<script>`` with ``args`` to its end; its stdout (exit code 0 asserted)."""
    p = subprocess.Popen(
        [sys.executable, str(EXAMPLES / script), *map(str, args)],
        cwd=ROOT,
        env=_env(env),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(p)  # stopped (SIGINT: the script cleans up) if the test ends before it does
    out, err = p.communicate(timeout=TIMEOUT_S)
    assert p.returncode == 0, f"{script} exited {p.returncode}:\n{out[-2000:]}\n{err[-3000:]}"
    return out


def _table(out: str) -> dict[str, list[str]]:
    """The markdown table rows of ``out``: first cell -> the other cells."""
    rows = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if line.startswith("| ") and not set(cells[0]) <= set(":-"):
            rows[cells[0].replace("\\|", "|")] = cells[1:]
    return rows


def test_every_example_is_in_the_readme_with_a_docstring_and_its_options():
    readme = (EXAMPLES / "README.md").read_text()
    for f in sorted(EXAMPLES.glob("*.py")):
        assert f"[{f.name}]({f.name})" in readme and f"python examples/{f.name}" in readme, f.name
        text = f.read_text()
        assert text.startswith('"""') and f"python examples/{f.name}" in text, f.name
        assert '"--out"' in text, f"{f.name}: no --out option"


def test_paper_figures_draws_the_six_figures_and_pi_pd_tracks_better(tmp_path, procs):
    out = _run(procs, "paper_figures.py", "--t-end", "1.0", "--out", tmp_path)
    pngs = sorted((tmp_path / "figures").glob("*.png"))
    assert [p.stem[:5] for p in pngs] == ["fig07", "fig08", "fig09", "fig10", "fig11", "fig12"]
    for p in pngs:  # a real image with something drawn in it
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, (p.name, len(data))
        assert f"figure: {p}" in out
    rows = _table(out)
    assert float(rows["pi_pd"][0]) < 0.1 * float(rows["pd"][0])  # max |e(t_end)|, rad


def test_grip_off_on_the_grasp_holds_only_with_grip_force_control(tmp_path, procs):
    out = _run(procs, "grip_off_on.py", "--t-end", "2.5", "--out", tmp_path)
    rows = _table(out)
    assert rows["metric"] == ["pi_pd (grip off)", "pi_pd_grip (grip on)"]
    off, on = (float(x) for x in rows["min friction margin N"])
    assert on > 0.0 > off
    assert rows["grasp held"] == ["no", "yes"]
    assert int(rows["slip events"][0]) >= 1 and rows["slip events"][1] == "0"
    assert float(rows["internal shear rms N"][1]) < float(rows["internal shear rms N"][0])
    assert "| min friction margin N |" in (tmp_path / "grip_off_on.md").read_text()
    assert (tmp_path / "fig_grip_control.png").stat().st_size > 20_000


def test_robustness_sweep_runs_every_sample_on_the_local_cluster(tmp_path, procs):
    n = 6
    out = _run(procs, "robustness_sweep.py", "--runs", n, "--t-end", "2.1", "--out", tmp_path)
    m = re.search(r"(\d+) runs, (\d+) ok, (\d+) failed; grasp held in (\d+)", out)
    assert m and m.groups()[:3] == (str(n), str(n), "0"), out
    with open(tmp_path / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n and all(r["status"] == "ok" for r in rows)
    # without grip-force control the closed chain slips at the grasp in every sample (the full
    # 50-run sweep: min friction margin -68 .. -26 N), the paper's design lacking a squeeze loop
    assert m[4] == "0" and not any(r["grasp_held"] == "True" for r in rows)
    assert all(float(r["min_friction_margin_N"]) < 0.0 for r in rows)
    summary = (tmp_path / "summary.md").read_text()
    assert f"{n} of {n} runs finished: {n} ok, 0 failed" in summary


#: The stand-in example's bound on the largest tracking error over 0.5 s of the approach, rad.
#: Measured on a 2-core machine at load 5-6: 2.0e-4 and 3.1e-4 rad (the lockstep engine: 1.6e-4
#: over 0.3 s); one start-up burst of commands 26 updates late gave 0.055 over 0.3 s. Standing
#: still (no command ever answered) leaves 0.28 rad, so the bound still tells tracking from none.
HARDWARE_T_END_S = 0.5
HARDWARE_MAX_ERROR_RAD = 0.05


@pytest.mark.ros
def test_hardware_stand_in_tracks_the_free_running_robot(tmp_path, ros_env, ros_domain, procs):
    out = _run(
        procs,
        "hardware_stand_in.py",
        *("--t-end", HARDWARE_T_END_S, "--domain-id", ros_domain, "--out", tmp_path),
        env=ros_env,
    )
    assert "robot exited 0" in out
    err = float(re.search(r"tracking error: (\S+) rad", out)[1])
    assert math.isfinite(err) and err < HARDWARE_MAX_ERROR_RAD, out
    assert int(re.search(r"(\d+) commands sent", out)[1]) > 0


@pytest.mark.ros
def test_read_bag_records_a_run_and_its_arrays_equal_the_csv(tmp_path, ros_env, ros_domain, procs):
    t_end, dt = 0.2, 0.0005
    n = round(t_end / dt) + 1
    args = ("--t-end", t_end, "--out", tmp_path)
    out = _run(procs, "read_bag.py", "--composed", "--domain-id", ros_domain, *args, env=ros_env)
    assert f"{n} rows" in out
    ref = read_csv(tmp_path / "timeseries_pi_pd.csv")
    arrays = np.load(tmp_path / "series_from_bag.npz")
    assert arrays["t_s"].shape == (n,) and set(ref) <= set(arrays.files)
    for c in ref:
        assert np.array_equal(arrays[c], ref[c], equal_nan=True), c
    assert f"equal to timeseries_pi_pd.csv: {len(ref)} of {len(ref)} columns" in out
    # the same bag given as the argument: read, not recorded again
    again = _run(procs, "read_bag.py", tmp_path / "bag" / "pi_pd", *args)
    assert f"{n} rows" in again and f"{len(ref)} of {len(ref)} columns" in again
