"""The typed run configuration (``dualarm_engine.config.RunConfig``): each params file read and
parsed once, the overrides applied once, the same values and error texts as the per-node
``from_files`` constructors; a sweep run's parameters travel as data (no YAML, no temporary files)
and give the bits of the old path (its own params file on disk)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from dualarm_engine import config as C
from dualarm_engine.config import RunConfig
from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_msgs_util import params as P
from dualarm_msgs_util.params import ParamError, check_files
from dualarm_msgs_util.param_files import default_param_files

FILES = default_param_files("paper_1khz", "closed_chain")


@pytest.fixture
def parsed(monkeypatch):
    """The names of the files parsed from here on."""
    names: list[str] = []
    real = P.parse_params_text

    def counting(text, name):
        names.append(name)
        return real(text, name)

    monkeypatch.setattr(P, "parse_params_text", counting)
    return names


def fields(x) -> str:
    return repr({f.name: getattr(x, f.name) for f in dataclasses.fields(x) if f.name != "config"})


def test_each_file_is_read_and_parsed_once(parsed, monkeypatch):
    ov = node_overrides("closed_chain", "pi_pd", 2.5, grip=True)
    cfg = RunConfig.from_files(FILES, ov, grip=True)
    assert parsed == [str(f) for f in FILES]  # every node of the run resolved from one parse
    parsed.clear()
    # a further run on the same documents: nothing read, parsed or checked again
    monkeypatch.setattr(C, "check_files", lambda *a: pytest.fail("checked again"))
    more = cfg.with_overrides({"disturbance": {"noise_seed": 3}})
    assert parsed == [] and more.disturbance.seed == 3 and more.grip is not None
    assert more.controllers == cfg.controllers and more.task.t_end == 2.5


def test_overrides_are_merged_and_checked_once(monkeypatch):
    calls = {"merge": 0, "check": 0}
    real_merge, real_check = C.merge_overrides, C.check_overrides

    def merge(*layers):
        calls["merge"] += 1
        return real_merge(*layers)

    def check(ov, schemas):
        calls["check"] += 1
        return real_check(ov, schemas)

    monkeypatch.setattr(C, "merge_overrides", merge)
    monkeypatch.setattr(C, "check_overrides", check)
    cfg = RunConfig.from_files(FILES, node_overrides("closed_chain", "pd", 1.0))
    assert calls == {"merge": 1, "check": 1}
    assert {c.controller_type for c in cfg.controllers} == {"pd"} and cfg.task.t_end == 1.0


@pytest.mark.parametrize("plant", ["paper", "closed_chain", "mujoco"])
@pytest.mark.parametrize("grip", [False, True])
def test_components_from_files_go_through_the_run_config(plant, grip):
    ov = node_overrides(plant, "pi_pd", 2.0, grip=grip)
    ov.setdefault("arm2_joint1_controller", {})["pi_sf_e"] = 7.0
    files = default_param_files("paper", plant)
    comp = Components.from_files(files, ov, grip=grip)
    assert isinstance(comp.config, RunConfig)
    assert fields(comp) == fields(Components.from_config(RunConfig.from_files(files, ov, grip)))
    assert comp.controller_params[2].pi_sf_e == 7.0 and comp.controller_params[0].pi_sf_e == 10.0


def test_overrides_as_data_give_the_values_of_the_same_overrides_in_a_file(tmp_path):
    """A sweep run's overrides (base.overrides and axis values, every node's section and /**)
    as data, then dualarm-run's options, equal its params file on disk: every typed value."""
    from dualarm_msgs_util.params import merge_overrides
    from dualarm_studies.sweep.spec import params_yaml

    run = {
        "/**": {"load_mass_kg": 2.25, "friction_coefficient": 0.31, "t_end_s": 1.5},
        "disturbance": {"noise_seed": 77, "noise_std_N_m": 3.5},
        "arm1_joint1_controller": {"pd_sf_e": 8.5, "dt_s": 0.002},
    }
    opts = node_overrides("closed_chain", "pi_pd", 2.0)
    opts["/**"]["dt_s"] = 0.001  # a later /** value wins over the node's own of the layer before
    own = tmp_path / "r0000.yaml"
    own.write_text(params_yaml(run))
    as_file = RunConfig.from_files(FILES + [own], opts)
    as_data = RunConfig.from_files(FILES, merge_overrides(run, opts))
    for name in ("robot", "task", "plant", "trajectory", "disturbance", "controllers", "grip"):
        assert repr(getattr(as_file, name)) == repr(getattr(as_data, name)), name
    assert as_data.task.t_end == 2.0 and as_data.robot.load_mass == 2.25
    assert as_data.controllers[0].dt == 0.001 and as_data.controllers[0].pd_sf_e == 8.5


def test_error_texts_name_the_file_the_key_and_the_value(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters: {load_mass_kg: -2.0}\n")
    with pytest.raises(ParamError) as want:
        check_files(FILES + [bad], C._graph_schemas())
    with pytest.raises(ParamError) as got:
        RunConfig.from_files(FILES + [bad])
    assert str(got.value) == str(want.value)
    assert str(got.value).startswith(f"{bad}: /**.load_mass_kg = -2.0: must be > 0")
    with pytest.raises(ParamError, match=r"^override plant\.substeps = 0: must be >= 1"):
        RunConfig.from_files(FILES, {"plant": {"substeps": 0}})
    # unchecked (Components.from_files, as before): the node's own constructor's text
    bad.write_text("plant:\n  ros__parameters: {substepz: 4}\n")
    with pytest.raises(ParamError, match=r"bad.yaml: plant.substepz = 4: unknown parameter of"):
        Components.from_files(FILES + [bad])
    bad.write_text("arm1_joint1_controller:\n  ros__parameters: {joint: arm2_joint1}\n")
    with pytest.raises(ParamError) as exc:
        Components.from_files(FILES + [bad])
    assert str(exc.value) == (
        f"{bad}: arm1_joint1_controller.joint = 'arm2_joint1': node 'arm1_joint1_controller' "
        "drives 'arm1_joint1'"
    )
    # the trajectory's origins name the file that set a value (dualarm-run's reach error)
    far = tmp_path / "far.yaml"
    far.write_text("/**:\n  ros__parameters: {load_final_m: [-0.3, 2.5]}\n")
    res = RunConfig.from_files(FILES + [far]).node_params("trajectory")
    assert res.origin["load_final_m"] == str(far) and res.values["load_final_m"] == [-0.3, 2.5]


SPEC = """
base: {scenario: paper_1khz, plant: closed_chain, controller: pi_pd, t_end_s: 0.6,
       overrides: {/**.t_grasp_s: 0.3, disturbance.elastic_onset_s: 0.4}}
samples: 3
seed: 5
axes:
  /**.load_mass_kg: {uniform: [0.5, 3.0]}
  /**.friction_coefficient: {uniform: [0.25, 0.6]}
  disturbance.noise_seed: {integers: [0, 100000]}
  disturbance.noise_std_N_m: {uniform: [0.0, 5.0]}
"""


def _strings(x):
    if isinstance(x, str):
        yield x
    elif isinstance(x, dict):
        for k, v in x.items():
            yield from _strings(k)
            yield from _strings(v)
    elif isinstance(x, (list, tuple)):
        for v in x:
            yield from _strings(v)


def test_a_sweep_run_travels_as_data_and_gives_the_old_paths_bits(tmp_path, parsed, monkeypatch):
    """The payload holds no YAML text (the overrides are a dict); the worker writes no file and
    parses no file it parsed before; its run equals the old path (its params file on disk read
    back by Components.from_files, as dualarm-run --params reads it): series, events, metrics."""
    import tempfile

    from dualarm_studies.sweep.payload import params_text, payloads
    from dualarm_studies.sweep.runner import flat_metrics, run_config, run_payload
    from dualarm_studies.sweep.spec import load_spec

    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(SPEC)
    spec = load_spec(spec_file)
    pl = payloads(spec)
    for p in pl:
        assert "params_text" not in p
        assert not [s for s in _strings(p) if "\n" in s or "ros__parameters" in s], p
        json.dumps(p)  # plain data
        assert p["overrides"]["/**"]["load_mass_kg"] == p["values"]["/**.load_mass_kg"]
    run_payload(pl[0])  # this process has parsed the files now
    parsed.clear()

    def no_files(*a, **k):
        raise AssertionError("a temporary file per run")

    monkeypatch.setattr(tempfile, "TemporaryDirectory", no_files)
    monkeypatch.setattr(tempfile, "mkdtemp", no_files)
    for i, p in enumerate(pl):
        parsed.clear()
        row = run_payload(p)
        assert row["status"] == "ok", row.get("traceback")
        new = run_inprocess(Components.from_config(run_config(p)))
        assert parsed == []  # the worker parsed every file once, before
        own = tmp_path / f"{p['run_id']}.yaml"
        own.write_text(params_text(spec, p))
        old_comp = Components.from_files(
            spec.base_files() + [own], node_overrides(spec.plant, spec.controller, spec.t_end)
        )
        old = run_inprocess(old_comp)
        assert new.series.keys() == old.series.keys()
        for c in old.series:
            assert np.array_equal(new.series[c], old.series[c], equal_nan=True), c
        assert new.events == old.events
        metrics = flat_metrics(old.series, old.events, old_comp.task)
        assert {k: row[k] for k in metrics} == metrics
        if i == 0:
            assert any(ev["kind"] == "grasp_engaged" for ev in new.events)
