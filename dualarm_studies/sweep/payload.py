"""The payloads of a spec's runs: plain data (strings, numbers, dicts of them) that travel to a
Dask worker and that :func:`.runner.run_payload` turns into one results row. No rclpy, no Dask.

A payload carries the run's parameters as data: ``overrides``, ``{node or '/**': {param:
value}}`` (``base.overrides``, then the run's axis values), which the worker applies after the
run's params files as one override layer (``dualarm_engine.config.RunConfig``) -- no YAML is
written or parsed per run. The run's own params file (``DIR/params/rNNNN.yaml``, for rerunning one
run with ``dualarm-run``) is rendered from the same dict on the client only
(:func:`params_text`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from .spec import Spec, design, params_yaml, run_id, run_params_doc


def _shipped_inputs(spec: Spec):
    scenario: Any = spec.scenario
    if Path(scenario).suffix in (".yaml", ".yml"):
        scenario = (Path(scenario).name, Path(scenario).read_text())
    return scenario, [(p.name, p.read_text()) for p in spec.params]


def make_payload(spec: Spec, rid: str, values: dict[str, Any], shipped=None) -> dict[str, Any]:
    """run_payload's input for run ``rid`` with axis ``values``: the run's overrides as a dict
    (base.overrides, then the axis values), the spec's own files as (name, text) (the project's
    default params files are the worker's install), the base options."""
    scenario, extra = shipped or _shipped_inputs(spec)
    return {
        "run_id": rid,
        "values": values,
        "overrides": run_params_doc(spec, values),
        "scenario": scenario,
        "extra_files": extra,
        "plant": spec.plant,
        "controller": spec.controller,
        "t_end": spec.t_end,
        "grip": spec.grip,
    }


def params_text(spec: Spec, payload: Mapping[str, Any]) -> str:
    """The run's own params file (``DIR/params/rNNNN.yaml``): its overrides as a ROS 2 params
    file, which ``dualarm-run --params`` reads back to the same values (for the record and to
    rerun one run; not shipped to the worker)."""
    return params_yaml(
        payload["overrides"],
        header=(
            f"dualarm-sweep {spec.path.name}, run {payload['run_id']}: base.overrides and the "
            "axis values"
        ),
    )


def payloads(spec: Spec) -> list[dict[str, Any]]:
    """One payload per run of the design, in run-id order."""
    rows = design(spec)
    shipped = _shipped_inputs(spec)
    return [
        make_payload(spec, run_id(i, len(rows)), values, shipped) for i, values in enumerate(rows)
    ]
