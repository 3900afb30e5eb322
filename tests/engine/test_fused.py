"""The in-process engine's fused loop (every step compiled) against the step-wise path (the
classes the nodes wrap, one call per component and step) and against the pure-Python engine it
replaced: bit for bit against the first, to 1e-9 in every column against the second."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dualarm_engine.inprocess import (
    Components,
    fused_supported,
    node_overrides,
    run_fused,
    run_inprocess,
    run_stepwise,
)
from dualarm_msgs_util.param_files import default_param_files

FILES = default_param_files("paper")
BASELINE = Path(__file__).parent / "data" / "engine_baseline.npz"


def comp_for(plant, controller, t_end=None, /, **extra):
    ov = node_overrides(plant, controller, t_end)
    for node, values in extra.items():
        ov.setdefault("/**" if node == "shared" else node, {}).update(values)
    return Components.from_files(FILES, ov)


def plain(events):
    return json.loads(json.dumps(events, default=lambda o: o.tolist()))


@pytest.mark.parametrize(
    "plant,controller,extra",
    [
        ("closed_chain", "pi_pd", {}),
        ("paper", "pd", {}),
        ("closed_chain", "pi_pd", {"plant": {"slip_policy": "release"}}),
        ("paper", "pi_pd", {"plant": {"slip_policy": "release"}, "shared": {"load_mass_kg": 4.0}}),
        (
            "closed_chain",
            "pi_pd",
            {
                "trajectory": {"approach_profile": "septic", "grip_feedforward_enabled": False},
                "disturbance": {"noise_seed": 4294967295, "noise_std_N_m": 4.0},
            },
        ),  # fmt: skip
        ("paper", "pi_pd", {"arm1_joint2_controller": {"pi_sf_e": 7.0}}),  # PI's own inputs
    ],
)
def test_fused_loop_equals_the_stepwise_path_bit_for_bit(plant, controller, extra):
    comp = comp_for(plant, controller, 2.6, **extra)
    assert fused_supported(comp)
    a, b = run_fused(comp), run_stepwise(comp)
    assert a.info["engine_path"] == "fused"
    for c in b.series:
        assert np.array_equal(a.series[c], b.series[c], equal_nan=True), c
    assert plain(a.events) == plain(b.events)
    assert any(e["kind"] == "grasp_engaged" for e in a.events)


def test_a_release_and_slip_events_come_out_of_the_fused_loop():
    """The closed chain with slip_policy release drops the load at the grasp (the friction
    condition fails at once, docs/results.md): slip and release events, then free arms."""
    r = run_fused(comp_for("closed_chain", "pi_pd", 2.3, plant={"slip_policy": "release"}))
    kinds = [e["kind"] for e in r.events]
    assert kinds[:3] == ["grasp_engaged", "slip", "release"]
    k_grasp = int(np.argmin(np.abs(r.series["t_s"] - 2.0)))  # the row at t = 2 s, any dt
    assert r.series["grasped"][-1] == 0.0 and r.series["grasped"][k_grasp] == 1.0


def test_configurations_the_fused_loop_does_not_cover_run_stepwise():
    comp = comp_for("paper", "pi_pd", 0.3, disturbance={"noise_seed": 2**40})
    assert not fused_supported(comp)
    r = run_inprocess(comp)
    assert "engine_path" not in r.info
    # the large seed still draws numpy's numbers
    ref = 2.0 * np.random.default_rng([2**40, 7]).standard_normal(4)
    got = [r.series[f"tau_noise_{j}"][7] for j in ("arm1_joint1", "arm1_joint2", "arm2_joint1",
                                                   "arm2_joint2")]  # fmt: skip
    assert np.array_equal(got, ref)


@pytest.mark.parametrize("case", ["closed_chain/pi_pd", "closed_chain/pd", "paper/pi_pd"])
def test_today_engine_equals_the_pure_python_engine_to_1e9(case):
    """Against the rows the pure-Python engine (commit 4a638a1) wrote for the 4 s paper scenario
    at dt = 1 ms (tests/engine/data): every column within 1e-9, infinities and NaN in the same
    places."""
    ref = np.load(BASELINE)
    plant, controller = case.split("/")
    r = run_inprocess(comp_for(plant, controller, shared={"dt_s": 0.001}))  # the baseline's dt
    cols = [k.split("|")[1] for k in ref.files if k.startswith(case + "|")]
    assert len(cols) == 65 and set(cols) <= set(r.series)  # the columns the baseline had
    worst = 0.0
    for c in cols:
        x, y = r.series[c][::40], ref[f"{case}|{c}"]
        assert x.shape == y.shape
        assert np.array_equal(np.isfinite(x), np.isfinite(y)), c
        m = np.isfinite(x)
        worst = max(worst, float(np.max(np.abs(x[m] - y[m]), initial=0.0)))
    assert worst <= 1e-9
    assert worst > 0.0 or case == "never"  # a second implementation: not the same bits
