"""dualarm-sweep's spec: validation before anything runs (exit 2 naming key and value), the design,
and each run's params file (what dualarm-run reads). No Dask here."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from dualarm_msgs_util.params import check_files, read_params_file, resolve_node_params
from dualarm_studies.sweep.spec import design, load_spec, params_yaml, run_params_doc
from dualarm_studies.sweep.cli import main

GOOD = """
base: {scenario: paper, plant: closed_chain, controller: pi_pd}
samples: 20
seed: 4
axes:
  /**.load_mass_kg: {uniform: [0.5, 3.0]}
  /**.friction_coefficient: {loguniform: [0.25, 0.6]}
  disturbance.noise_seed: {integers: [0, 100000]}
  disturbance.elastic_stiffness_N_per_m: {values: [0.0, 1000.0, 2000.0]}
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "axes,key,value",
    [
        (
            "/**.load_mass_kg: {uniform: [-1.0, 3.0]}",
            "/**.load_mass_kg",
            "-1.0",
        ),  # out of the schema's range
        (
            "/**.load_mas_kg: {uniform: [1.0, 3.0]}",
            "/**.load_mas_kg",
            "no node has a parameter 'load_mas_kg'",
        ),
        ("plantt.substeps: {values: [4, 8]}", "plantt.substeps", "names no node"),
        ("plant.substeps: {values: [4, 0]}", "plant.substeps", "0"),  # substeps >= 1
        (
            "plant.substeps: {uniform: [4.0, 8.0]}",
            "plant.substeps",
            "integers",
        ),  # an int parameter
        ("plant.slip_policy: {values: [warn, drop]}", "plant.slip_policy", "'drop'"),
        ("disturbance.noise_seed: {integers: [5, 5]}", "disturbance.noise_seed", "[5, 5]"),
        ("disturbance.noise_std_N_m: {normal: [0.0, 1.0]}", "disturbance.noise_std_N_m", "normal"),
        ("plant.model: {values: [paper]}", "plant.model", "base.plant"),
        (
            "/**.initial_joint_positions_rad: {values: [[0.0, 1.0, 2.0, 3.0]]}",
            "initial_joint_positions_rad",
            "array",
        ),
    ],
)
def test_bad_axis_exits_2_naming_key_and_value(tmp_path, capsys, axes, key, value):
    spec = write(tmp_path, f"base: {{plant: paper}}\nsamples: 3\naxes:\n  {axes}\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert str(spec) in err and key in err and value in err, err
    assert not out.exists()  # nothing ran, nothing was written


@pytest.mark.parametrize(
    "text,needle",
    [
        (
            "base: {plant: mujocoo}\nsamples: 2\naxes: {plant.substeps: {values: [8]}}\n",
            "base.plant = 'mujocoo'",
        ),
        (
            "base: {scenario: nosuch}\nsamples: 2\naxes: {plant.substeps: {values: [8]}}\n",
            "base.scenario = 'nosuch'",
        ),
        (
            "base: {overrides: {/**.load_mass_kg: 0.0}}\nsamples: 2\n"
            "axes: {plant.substeps: {values: [8]}}\n",
            "/**.load_mass_kg = 0.0",
        ),
        (
            "base: {overrides: {/**.load_mass_kg: 1}}\nsamples: 2\n"
            "axes: {plant.substeps: {values: [8]}}\n",
            "integer",
        ),
        ("axes: {/**.load_mass_kg: {uniform: [1.0, 2.0]}}\n", "full grid needs 'values'"),
        ("samples: 0\naxes: {plant.substeps: {values: [8]}}\n", "samples = 0"),
        ("sample: 3\naxes: {plant.substeps: {values: [8]}}\n", "sample = 3: unknown key"),
        (
            "base: {params: [missing.yaml]}\nsamples: 2\naxes: {plant.substeps: {values: [8]}}\n",
            "base.params[0]",
        ),
        (
            "base: {grip: maybe}\nsamples: 2\naxes: {plant.substeps: {values: [8]}}\n",
            "base.grip = 'maybe'",
        ),
        (
            "base: {plant: paper, grip: on}\nsamples: 2\naxes: {plant.substeps: {values: [8]}}\n",
            "base.grip = 'on': the paper model prescribes its forces",
        ),
    ],
)
def test_bad_spec_exits_2(tmp_path, capsys, text, needle):
    spec = write(tmp_path, text)
    assert main([str(spec), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert needle in err, err


def test_a_bad_base_params_file_is_named(tmp_path, capsys):
    extra = tmp_path / "extra.yaml"
    extra.write_text("plant:\n  ros__parameters:\n    substeps: -3\n")
    spec = write(
        tmp_path,
        "base: {params: [extra.yaml]}\nsamples: 2\naxes: {plant.slip_policy: {values: [warn]}}\n",
    )
    assert main([str(spec), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "extra.yaml" in err and "substeps" in err and "-3" in err


def test_design_is_deterministic_and_within_the_axes(tmp_path):
    spec = load_spec(write(tmp_path, GOOD))
    rows = design(spec)
    assert rows == design(load_spec(write(tmp_path, GOOD)))
    assert len(rows) == 20
    for r in rows:
        assert 0.5 <= r["/**.load_mass_kg"] <= 3.0 and isinstance(r["/**.load_mass_kg"], float)
        assert 0.25 <= r["/**.friction_coefficient"] <= 0.6
        assert 0 <= r["disturbance.noise_seed"] < 100000 and isinstance(
            r["disturbance.noise_seed"], int
        )
        assert r["disturbance.elastic_stiffness_N_per_m"] in (0.0, 1000.0, 2000.0)
    other = design(load_spec(write(tmp_path, GOOD.replace("seed: 4", "seed: 5"))))
    assert other != rows


def test_grid_is_the_full_product(tmp_path):
    spec = load_spec(
        write(
            tmp_path,
            "axes:\n  plant.substeps: {values: [4, 8]}\n"
            "  /**.friction_coefficient: {values: [0.3, 0.4, 0.5]}\n",
        )
    )
    rows = design(spec)
    assert len(rows) == 6
    assert {(r["plant.substeps"], r["/**.friction_coefficient"]) for r in rows} == {
        (s, m) for s in (4, 8) for m in (0.3, 0.4, 0.5)
    }


def test_run_params_file_gives_each_node_the_values(tmp_path):
    """The generated params file is a valid ROS 2 params file and gives every node the run's
    values,
    base.overrides first and the axis values after them."""
    spec = load_spec(
        write(
            tmp_path,
            GOOD.replace(
                "base: {", "base: {overrides: {plant.substeps: 4, /**.load_mass_kg: 9.0}, "
            ),
        )
    )
    from dualarm_engine.schemas import graph_schemas

    values = design(spec)[3]
    f = tmp_path / "run.yaml"
    f.write_text(params_yaml(run_params_doc(spec, values), header="test"))
    assert (
        yaml.safe_load(f.read_text())["/**"]["ros__parameters"]["load_mass_kg"]
        == values["/**.load_mass_kg"]
    )
    files = spec.base_files() + [f]
    check_files(files, graph_schemas())
    sections = read_params_file(f)
    assert sections["plant"]["substeps"] == 4
    from dualarm_msgs_util.robot import ROBOT_SCHEMA

    robot = resolve_node_params(files, "plant", ROBOT_SCHEMA, partial=True).values
    assert robot["load_mass_kg"] == values["/**.load_mass_kg"]  # the axis wins over the override
    assert robot["friction_coefficient"] == values["/**.friction_coefficient"]
    assert not math.isnan(robot["load_mass_kg"])


def test_a_grip_run_is_exactly_dualarm_run_with_grip_on(tmp_path):
    """``base.grip: on``: a sweep run equals ``dualarm-run --grip on`` with its params file, every
    metric column bit for bit (a short grasp: 0.3 s approach, 0.4 s held)."""
    import json
    import subprocess
    import sys

    from dualarm_studies.sweep.cli import rerun_command
    from dualarm_studies.sweep.payload import make_payload, params_text
    from dualarm_studies.sweep.runner import METRIC_COLUMNS, flat_metrics, run_payload
    from dualarm_engine.timeseries import read_csv
    from dualarm_msgs_util.param_files import default_param_files, grasp_param_file
    from dualarm_msgs_util.robot import TaskParams

    spec_file = write(
        tmp_path,
        "base: {plant: closed_chain, grip: on, t_end_s: 0.7,\n"
        "       overrides: {/**.t_grasp_s: 0.3, disturbance.elastic_onset_s: 0.4}}\n"
        "samples: 1\nseed: 2\n"
        "axes:\n  /**.load_mass_kg: {uniform: [0.5, 3.0]}\n"
        "  plant.tip_wrench_noise_std_N: {uniform: [0.0, 1.0]}\n",
    )
    spec = load_spec(spec_file)
    assert spec.grip
    # both read the closed chain's grasp file, as every closed-chain run does
    assert grasp_param_file("closed_chain") in spec.base_files()
    (values,) = design(spec)
    row = run_payload(make_payload(spec, "r0000", values))
    assert row["status"] == "ok", row.get("traceback")
    assert row["shear_rms_N"] is not None and row["max_abs_grip_torque_N_m"] > 1.0
    own = tmp_path / "r0000.yaml"
    own.write_text(params_text(spec, make_payload(spec, "r0000", values)))
    cmd = rerun_command(spec, own).split()
    assert cmd[-2:] == ["--grip", "on"]
    exe = Path(sys.executable).parent / cmd[0]
    out = tmp_path / "run"
    cmd = [str(exe), *cmd[1:], "--out", str(out), "--no-report", "--no-progress"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    series = read_csv(out / "timeseries_pi_pd_grip.csv")
    events = json.loads((out / "events_pi_pd_grip.json").read_text())
    task = TaskParams.from_files(
        default_param_files("paper"), overrides={"t_end_s": 0.7, "t_grasp_s": 0.3}
    )
    assert {m: row[m] for m in METRIC_COLUMNS} == flat_metrics(series, events, task)
