"""dualarm-report on synthetic run directories built from closed-form signals.

Every signal is a closed-form function of t, so each metric has a closed-form value; metrics.json
is
written from those values (not by the project's metrics code). The checks: the table of report.md
(parsed with markdown-it, an independent markdown parser) shows exactly metrics.json to 4
significant digits; the figures exist and are valid PNG images; a run with one controller, a parent
directory with both plant models, and a run with only bags (decoded by the report, its metrics
computed from the bag and equal to the closed form) all work.
"""

from __future__ import annotations

import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util import layouts
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_engine.timeseries import COLUMNS, write_csv, write_events

DT = 0.01
T_END = 4.0
N = int(round(T_END / DT))
A = {"pi_pd": np.array([1e-4, 2e-4, 3e-4, 4e-4]), "pd": np.array([5e-3, 6e-3, 7e-3, 8e-3])}  # rad
U = np.array([100.0, 900.0, 400.0, 950.0])  # N m
F0 = {"pi_pd": 20.0, "pd": 30.0}  # N
FIG_NAMES = (
    "fig07_disturbances",
    "fig08_tip_paths",
    "fig09_joint_angles",
    "fig10_tracking_errors",
    "fig11_interaction_forces",
    "fig12_control_torques",
)


def synthetic_series(c: str) -> dict[str, np.ndarray]:
    """e_j = A_j t / t_end (a ramp), u_j = U_j cos(pi t), F1 = F0 (1 - exp(-t)), F2 = F1 / 2 for
    t >= 2 (0 before), friction margin 5 - t N while grasped (t >= 2), +inf before."""
    k = np.arange(N + 1)
    t = k * DT
    s = {col: np.zeros(N + 1) for col in COLUMNS}
    s["t_s"] = t
    grasped = t >= 2.0 - 1e-12
    robot, task = RobotParams.default(), TaskParams.default()
    for i, j in enumerate(JOINT_NAMES):
        s[f"q_ref_{j}"] = task.q0[i] + 0.5 * np.sin(np.pi * t / 4.0)
        s[f"dq_ref_{j}"] = 0.5 * np.pi / 4.0 * np.cos(np.pi * t / 4.0)
        s[f"e_{j}"] = A[c][i] * t / T_END
        s[f"q_{j}"] = s[f"q_ref_{j}"] - s[f"e_{j}"]
        s[f"de_{j}"] = np.full(N + 1, A[c][i] / T_END)
        s[f"dq_{j}"] = s[f"dq_ref_{j}"] - s[f"de_{j}"]
        s[f"u_ff_{j}"] = np.where(grasped, 2.0 * (i + 1), 0.0)
        s[f"u_pi_{j}"] = np.zeros(N + 1) if c == "pd" else 10.0 * np.sin(t)
        s[f"u_{j}"] = U[i] * np.cos(np.pi * t)
        s[f"u_pd_{j}"] = s[f"u_{j}"] - s[f"u_pi_{j}"] - s[f"u_ff_{j}"]
        s[f"tau_noise_{j}"] = 2.0 * np.sin(37.0 * t + i)
        s[f"tau_elastic_{j}"] = (
            np.where(t >= 2.2, -67.0 * (1 - np.exp(-10 * (t - 2.2))), 0.0) if i == 0 else 0.0 * t
        )
    s["F1_N"] = np.where(grasped, F0[c] * (1 - np.exp(-t)), 0.0)
    s["F2_N"] = s["F1_N"] / 2
    s["Fs1y_N"] = np.where(grasped, 3.0 * np.cos(t), 0.0)
    s["Fs2y_N"] = s["Fs1y_N"]
    s["friction_margin_N"] = np.where(grasped, 5.0 - t, np.inf)
    s["mismatch_x_m"] = np.where(grasped, 1e-3 * np.sin(t), 0.0)
    s["mismatch_y_m"] = np.zeros(N + 1)
    s["grasped"] = grasped.astype(float)
    from dualarm_model.kinematics import fk
    from dualarm_model.load_reference import LoadReference

    for kk in range(N + 1):
        q = [s[f"q_{j}"][kk] for j in JOINT_NAMES]
        s["tip1_x_m"][kk], s["tip1_y_m"][kk] = fk(robot, 0, q[0:2])
        s["tip2_x_m"][kk], s["tip2_y_m"][kk] = fk(robot, 1, q[2:4])
        s["load_ref_x_m"][kk], s["load_ref_y_m"][kk] = LoadReference(task).position(t[kk])
    s["load_x_m"] = (s["tip1_x_m"] + s["tip2_x_m"]) / 2
    s["load_y_m"] = (s["tip1_y_m"] + s["tip2_y_m"]) / 2
    return s


def synthetic_events(c: str) -> list[dict]:
    ev = [{"t_s": 2.0, "kind": "grasp_engaged", "detail": {"model": "closed_chain"}}]
    if c == "pd":
        ev.append({"t_s": 3.0, "kind": "slip", "detail": {"margin_N": -1.0}})
    return ev


def closed_form_metrics(c: str) -> dict:
    """The metrics of :func:`synthetic_series` in closed form (approach = t < 2 s, last sample
    1.99 s)."""
    a = A[c]
    t_last_approach = 2.0 - DT
    rms = a / N * math.sqrt(sum(k * k for k in range(N + 1)) / (N + 1))  # sqrt(mean((a k / N)^2))
    return {
        "final_abs_error_rad": a.tolist(),
        "max_abs_error_rad": {
            "approach": (a * t_last_approach / T_END).tolist(),
            "transport": a.tolist(),
        },
        "rms_error_rad": rms.tolist(),
        "final_forces_N": {
            "F1": F0[c] * (1 - math.exp(-T_END)),
            "F2": F0[c] * (1 - math.exp(-T_END)) / 2,
            "Fs1y": 3.0 * math.cos(T_END),
            "Fs2y": 3.0 * math.cos(T_END),
        },
        "min_friction_margin_N": 5.0 - T_END,
        "grasp_held": c != "pd",
        "slip_events": 1 if c == "pd" else 0,
        "first_slip_t_s": 3.0 if c == "pd" else None,
        "max_abs_torque_Nm": U.tolist(),
        # mismatch 1e-3 sin(t) while grasped, t in [2, 4]: |sin| is largest at t = 2
        "max_grasp_mismatch_m": 1e-3 * math.sin(2.0),
        "load_drop_m": 0.0,  # a planar model: the load stays in the plane
        "drop_t_s": None,
        # u = U cos(pi t) on the grid k DT, which holds its extrema t = 0, 1, 2, 3, 4: the largest
        # step is 2 U sin(pi DT / 2) cos(pi DT / 2) = U sin(pi DT) (around t = 0.5, 1.5, ..., clear
        # of the skipped windows), the total variation the continuous one, 2 U per second, and the
        # steps reverse at t = 1, 2, 3 only, of N - 1 pairs.
        "max_abs_torque_step_Nm": (U * math.sin(math.pi * DT)).tolist(),
        "max_abs_torque_step_checked_Nm": (U * math.sin(math.pi * DT)).tolist(),
        "torque_total_variation_Nm_per_s": (2.0 * U).tolist(),
        "torque_sign_reversal_fraction": [3.0 / (N - 1)] * 4,
        "limit_cycle": False,
    }


def make_run(
    d: Path,
    controllers=("pi_pd", "pd"),
    model="closed_chain",
    csv=True,
    metrics=True,
    bag=False,
    lost: dict | None = None,
) -> dict:
    d.mkdir(parents=True, exist_ok=True)
    runs = {}
    for c in controllers:
        s = synthetic_series(c)
        if csv:
            write_csv(s, d / f"timeseries_{c}.csv")
            write_events(synthetic_events(c), d / f"events_{c}.json")
        if bag:
            write_bag(d / "bag" / c, s, synthetic_events(c), lost=(lost or {}).get(c))
        runs[c] = closed_form_metrics(c)
    doc = {
        "scenario": "paper",
        "plant_model": model,
        "engine": "inprocess",
        "dt": DT,
        "t_end": T_END,
        "mg_over_2mu_N": RobotParams.default().min_grip_force_N,
        "runs": runs,
    }
    if metrics:
        (d / "metrics.json").write_text(json.dumps(doc, indent=2))
    return doc


def write_bag(path: Path, s: dict, events: list[dict], lost: dict | None = None) -> None:
    """The run as the ROS graph publishes it (docs/architecture.md topic table), serialized with
    the
    rosbags type store and written with the project's BagWriter; ``lost``: what the bag reports as
    never received ({topic: n})."""
    from rosbags.typesys import Stores, get_typestore

    from dualarm_recording.bag import BagWriter, graph_topics

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    JS, FMA, String = (
        T["sensor_msgs/msg/JointState"],
        T["std_msgs/msg/Float64MultiArray"],
        T["std_msgs/msg/String"],
    )
    Layout, Dim = T["std_msgs/msg/MultiArrayLayout"], T["std_msgs/msg/MultiArrayDimension"]

    def js(k, pos, vel, eff, names=JOINT_NAMES):
        ns = int(round(k * DT * 1e9))
        return JS(
            header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
            name=list(names),
            position=np.array(pos, dtype=float),
            velocity=np.array(vel, dtype=float),
            effort=np.array(eff, dtype=float),
        )

    def vec(fields, values):
        return FMA(
            layout=Layout(
                dim=[Dim(label=layouts.label(fields), size=len(fields), stride=len(fields))],
                data_offset=0,
            ),
            data=np.array(values, dtype=float),
        )

    with BagWriter(path, graph_topics(), checkpoint_period_s=0) as bag:
        bag.lost.update(lost or {})

        def w(topic, k, msg, typ):
            bag.write(topic, int(round(k * DT * 1e9)), ts.serialize_cdr(msg, typ))

        for e in events:
            w(
                "/plant/events",
                int(round(e["t_s"] / DT)),
                String(data=json.dumps(e)),
                "std_msgs/msg/String",
            )
        for k in range(N + 1):
            col = lambda p: [s[f"{p}_{j}"][k] for j in JOINT_NAMES]  # noqa: E731
            w(
                "/joint_states",
                k,
                js(k, col("q"), col("dq"), col("u")),
                "sensor_msgs/msg/JointState",
            )
            w(
                "/reference/joint_states",
                k,
                js(k, col("q_ref"), col("dq_ref"), col("u_ff")),
                "sensor_msgs/msg/JointState",
            )
            for j in JOINT_NAMES:
                w(
                    f"/fuzzy/{j}/command",
                    k,
                    js(k, [], [], [s[f"u_{j}"][k]], names=[j]),
                    "sensor_msgs/msg/JointState",
                )
                w(
                    f"/fuzzy/{j}/terms",
                    k,
                    vec(
                        layouts.TERMS_FIELDS,
                        [
                            k * DT,
                            s[f"u_pd_{j}"][k],
                            s[f"u_pi_{j}"][k],
                            s[f"u_ff_{j}"][k],
                            s[f"e_{j}"][k],
                            s[f"de_{j}"][k],
                        ],
                    ),
                    "std_msgs/msg/Float64MultiArray",
                )
            w(
                "/disturbance/components",
                k,
                vec(layouts.DISTURBANCE_FIELDS, [k * DT] + col("tau_noise") + col("tau_elastic")),
                "std_msgs/msg/Float64MultiArray",
            )
            w(
                "/plant/interaction",
                k,
                vec(
                    layouts.INTERACTION_FIELDS,
                    [k * DT] + [s[f][k] for f in layouts.INTERACTION_FIELDS[1:]],
                ),
                "std_msgs/msg/Float64MultiArray",
            )


# ---- checks
# ----------------------------------------------------------------------------------------------


def png_size(path: Path) -> tuple[int, int]:
    """Width, height of a PNG from its IHDR chunk; fails unless the signature and IHDR are
    right."""
    b = path.read_bytes()
    assert b[:8] == b"\x89PNG\r\n\x1a\n", path
    length, kind = struct.unpack(">I4s", b[8:16])
    assert kind == b"IHDR" and length == 13, path
    w, h = struct.unpack(">II", b[16:24])
    assert b[-8:-4] == b"IEND", path
    return w, h


def parse_report(path: Path):
    """(tables, images, links) of a markdown file parsed with markdown-it (CommonMark + tables):
    tables as lists of rows of cell texts, images and links as their target paths."""
    from markdown_it import MarkdownIt

    toks = MarkdownIt("commonmark").enable("table").parse(path.read_text())
    tables, images, links = [], [], []
    row = None
    for tok in toks:
        if tok.type == "table_open":
            tables.append([])
        elif tok.type == "tr_open":
            row = []
        elif tok.type == "tr_close":
            tables[-1].append(row)
            row = None
        elif tok.type == "inline":
            if row is not None:
                row.append(tok.content.strip())
            for ch in tok.children or []:
                if ch.type == "image":
                    images.append(ch.attrs["src"])
                elif ch.type == "link_open":
                    links.append(ch.attrs["href"])
    return tables, images, links


def _lookup(run: dict, key: str):
    cur = run
    for part in key.replace("]", "").replace("[", ".").split("."):
        cur = cur[int(part)] if isinstance(cur, list) else cur[part]
    return cur


def check_table_matches(report: Path, doc: dict, controllers) -> int:
    """Every metrics cell of the report's table equals metrics.json to 4 significant digits;
    returns
    the number of cells checked."""
    tables, _, _ = parse_report(report)
    assert len(tables) == 1
    header, *rows = tables[0]
    assert len(header) == 4 + len(controllers)
    labels = {"pi_pd": "PI+PD fuzzy", "pd": "PD fuzzy only"}
    assert header[3 : 3 + len(controllers)] == [labels[c] for c in controllers]
    n = 0
    keys = set()
    for r in rows:
        assert len(r) == len(header), r
        key = r[-1].strip("`").removeprefix("runs.<c>.")
        keys.add(key)
        for c, cell in zip(controllers, r[3 : 3 + len(controllers)]):
            want = _lookup(doc["runs"][c], key)
            if want is None:
                assert cell == "–"
            elif isinstance(want, bool):
                assert cell == ("yes" if want else "no"), (key, c, cell)
            elif isinstance(want, int):
                assert int(cell) == want, (key, c, cell)
            else:
                assert float(cell) == pytest.approx(want, rel=5e-4, abs=0), (key, c, cell, want)
            n += 1
    # all the quantities the issue asks for are in the table
    for i in range(4):
        for k in (
            "final_abs_error_rad",
            "max_abs_error_rad.approach",
            "max_abs_error_rad.transport",
            "rms_error_rad",
            "max_abs_torque_Nm",
            "max_abs_torque_step_Nm",
            "torque_total_variation_Nm_per_s",
            "torque_sign_reversal_fraction",
        ):
            assert f"{k}[{i}]" in keys
    assert {
        "final_forces_N.F1",
        "final_forces_N.F2",
        "min_friction_margin_N",
        "grasp_held",
        "slip_events",
        "limit_cycle",
    } <= keys
    return n


def check_figures(d: Path, report: Path):
    _, images, _ = parse_report(report)
    anims = [i for i in images if i.startswith("animation")]
    images = [i for i in images if not i.startswith("animation")]
    assert [Path(i).stem for i in images] == list(FIG_NAMES)
    # an animation of every run: the first's animation.gif, animation_<run>.gif of the others
    runs = sorted(p.stem[len("timeseries_") :] for p in d.glob("timeseries_*.csv"))
    runs = runs or sorted(p.name for p in (d / "bag").iterdir())  # a report from bags only
    assert anims[0] == "animation.gif" and len(anims) == len(runs) == len(set(anims))
    for a in anims[1:]:
        assert a[len("animation_") : -len(".gif")] in runs and (d / a).stat().st_size > 0
    for i in images:
        assert not Path(i).is_absolute()
        w, h = png_size(report.parent / i)
        assert w >= 600 and h >= 400
    import matplotlib.image as mpimg

    img = mpimg.imread(d / "figures" / "fig10_tracking_errors.png")
    assert img.ndim == 3 and img.std() > 0.05  # not a blank canvas


def check_animation(d: Path, report: Path):
    """animation.gif: linked from the report, one frame per 40 ms of sim time from 0 to 4 s
    (101), 40 ms each (real time) and the last held 2 s, looping, under 5 MB, and moving."""
    from PIL import Image, ImageChops

    _, images, _ = parse_report(report)
    assert "animation.gif" in images
    gif = d / "animation.gif"
    assert 0 < gif.stat().st_size < 5_000_000
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.size == (800, 400) and im.info.get("loop") == 0
        assert im.n_frames == int(round(T_END / 0.04)) + 1 == 101
        durations, first = [], im.convert("RGB")
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
        last = im.convert("RGB")
    assert durations == [40] * 100 + [2000]
    assert ImageChops.difference(first, last).getbbox() is not None  # the robot moved


# ---- tests
# -----------------------------------------------------------------------------------------------


def test_closed_form_metrics_agree_with_metrics_module():
    """The closed-form metrics are what the project's metrics code computes from the same series
    (so a report that computes metrics from a bag must show the closed-form values)."""
    from dualarm_engine.metrics import compare_metrics, run_metrics

    task = TaskParams.default()
    import dataclasses

    task = dataclasses.replace(task, dt=DT, t_end=T_END)
    for c in ("pi_pd", "pd"):
        got = run_metrics(synthetic_series(c), synthetic_events(c), task)
        want = closed_form_metrics(c)
        # 1e-9 absolute: the torque metrics are differences of ~1e3 N m values (rounding ~1e-12)
        assert compare_metrics({k: got[k] for k in want}, want, tol=1e-9) == []


def test_report_both_controllers(tmp_path):
    from dualarm_reporting.report import main

    d = tmp_path / "run"
    doc = make_run(d)
    assert main([str(d)]) == 0
    report = d / "report.md"
    # 9 per-joint quantities, 12 scalars (the load's drop and its time included)
    assert check_table_matches(report, doc, ["pi_pd", "pd"]) == 2 * (9 * 4 + 12)
    check_figures(d, report)
    check_animation(d, report)
    text = report.read_text()
    assert "`slip` x1 (first at 3.000 s)" in text  # the pd run's slip event


def test_report_one_controller_and_parent(tmp_path):
    """A run with only PI+PD, inside a parent that also has a paper-model run: both reports, and a
    parent report.md whose links resolve."""
    from dualarm_reporting.report import build_report

    doc_cc = make_run(tmp_path / "closed_chain", controllers=("pi_pd",))
    doc_p = make_run(tmp_path / "paper", model="paper")
    top = build_report(tmp_path)
    assert top == tmp_path / "report.md"
    _, images, links = parse_report(top)
    assert sorted(links) == ["closed_chain/report.md", "paper/report.md"]
    for target in links + images:
        assert (tmp_path / target).is_file(), target
    check_table_matches(tmp_path / "closed_chain" / "report.md", doc_cc, ["pi_pd"])
    check_table_matches(tmp_path / "paper" / "report.md", doc_p, ["pi_pd", "pd"])
    check_figures(tmp_path / "closed_chain", tmp_path / "closed_chain" / "report.md")
    assert "Not in this run: `pd`" in (tmp_path / "closed_chain" / "report.md").read_text()


def test_report_from_bags_only(tmp_path):
    """No CSV, no metrics.json: the series are decoded from the bags (equal to the CSV columns),
    the metrics computed from them equal the closed form, and the table shows them."""
    from dualarm_recording.reader import series_from_bag
    from dualarm_reporting.report import build_report

    d = tmp_path / "run"
    doc = make_run(d, csv=False, metrics=False, bag=True)
    import dataclasses

    task = dataclasses.replace(TaskParams.default(), dt=DT, t_end=T_END)
    s_bag, ev = series_from_bag(d / "bag" / "pd", RobotParams.default(), task)
    want = synthetic_series("pd")
    assert ev == synthetic_events("pd")
    for col in COLUMNS:
        if col == "friction_margin_N":
            assert np.array_equal(s_bag[col], want[col]), col  # inf before the grasp survives
        else:
            np.testing.assert_allclose(s_bag[col], want[col], rtol=0, atol=1e-12, err_msg=col)
    report = build_report(d)
    assert (d / "metrics_from_bag.json").exists() and not (d / "metrics.json").exists()
    check_table_matches(report, doc, ["pi_pd", "pd"])
    check_figures(d, report)
    assert "metrics_from_bag.json" in report.read_text() and "bag/pd/" in report.read_text()


def test_report_says_per_bag_whether_the_recorder_missed_messages(tmp_path):
    from dualarm_recording.bag import bag_lost
    from dualarm_reporting.report import build_report

    d = tmp_path / "run"
    make_run(d, bag=True, lost={"pd": {"/joint_states": 7, "/plant/interaction": 2}})
    assert bag_lost(d / "bag" / "pd") == {"/joint_states": 7, "/plant/interaction": 2}
    assert bag_lost(d / "bag" / "pi_pd") == {}
    text = build_report(d, animation=False).read_text()
    assert "**Warning:** `bag/pd` lacks 9 messages that never reached the recorder" in text
    assert "`/joint_states` 7" in text and "`/plant/interaction` 2" in text
    assert (
        "`bag/pi_pd`: every message published on its reliable topics reached the recorder." in text
    )
    # a bag without the record (not written by dualarm-record) claims nothing
    meta = d / "bag" / "pi_pd" / "metadata.yaml"
    meta.write_text(
        "\n".join(ln for ln in meta.read_text().splitlines() if "dualarm.lost_messages" not in ln)
        + "\n"
    )
    assert bag_lost(d / "bag" / "pi_pd") is None
    assert "`bag/pi_pd`" not in build_report(d, animation=False).read_text()


def test_report_cli_errors(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_reporting.report", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and str(tmp_path) in r.stderr and "nothing to report" not in r.stdout
    (tmp_path / "metrics.json").write_text(json.dumps({"runs": {}}))
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_reporting.report", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "nothing to report" in r.stderr


def test_report_without_animation(tmp_path):
    from dualarm_reporting.report import main

    d = tmp_path / "run"
    make_run(d, controllers=("pd",))
    assert main([str(d), "--no-animation"]) == 0
    assert not (d / "animation.gif").exists()
    assert "animation" not in (d / "report.md").read_text()


def _ffmpeg():
    from dualarm_reporting.animation import find_ffmpeg

    return find_ffmpeg()


@pytest.mark.skipif(_ffmpeg() is None, reason="no ffmpeg (PATH or imageio-ffmpeg)")
def test_animation_mp4_where_ffmpeg_exists(tmp_path):
    """With ffmpeg the same frames also go into animation.mp4: an ISO media file whose H.264
    stream ffmpeg itself reads back as 101 frames of 800 x 400 at 25 frames/s."""
    from dualarm_reporting.report import load_run, write_run_animation

    d = tmp_path / "run"
    make_run(d, controllers=("pi_pd",))
    anim = write_run_animation(load_run(d))
    assert anim.mp4 == d / "animation.mp4" and anim.frames == 101
    assert anim.mp4.read_bytes()[4:8] == b"ftyp"
    probe = subprocess.run(
        [_ffmpeg(), "-i", str(anim.mp4), "-map", "0:v", "-f", "null", "-"],
        capture_output=True,
        text=True,
        timeout=60,
    ).stderr
    assert "h264" in probe and "800x400" in probe and "25 fps" in probe, probe[-800:]
    assert re.search(r"frame=\s*101\b", probe), probe[-800:]
