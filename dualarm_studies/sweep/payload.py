"""The payloads of a spec's runs: plain data (strings, numbers) that travel to a Dask worker and
that :func:`.runner.run_payload` turns into one results row. No rclpy, no Dask."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .spec import Spec, design, params_yaml, run_id, run_params_doc


def _shipped_inputs(spec: Spec):
    scenario: Any = spec.scenario
    if Path(scenario).suffix in (".yaml", ".yml"):
        scenario = (Path(scenario).name, Path(scenario).read_text())
    return scenario, [(p.name, p.read_text()) for p in spec.params]


def make_payload(spec: Spec, rid: str, values: dict[str, Any], shipped=None) -> dict[str, Any]:
    """run_payload's input for run ``rid`` with axis ``values``."""
    scenario, extra = shipped or _shipped_inputs(spec)
    text = params_yaml(
        run_params_doc(spec, values),
        header=f"dualarm-sweep {spec.path.name}, run {rid}: base.overrides and the axis values",
    )
    return {
        "run_id": rid,
        "values": values,
        "params_text": text,
        "scenario": scenario,
        "extra_files": extra,
        "plant": spec.plant,
        "controller": spec.controller,
        "t_end": spec.t_end,
        "grip": spec.grip,
    }


def payloads(spec: Spec) -> list[dict[str, Any]]:
    """One payload per run of the design, in run-id order."""
    rows = design(spec)
    shipped = _shipped_inputs(spec)
    return [
        make_payload(spec, run_id(i, len(rows)), values, shipped) for i, values in enumerate(rows)
    ]
