"""The sweep spec (``dualarm-sweep SPEC.yaml``): parsing, validation against the node schemas, and
the design (the table of runs). No rclpy, no Dask.

A spec::

    base:                      # what one run is, as dualarm-run options
      scenario: paper          # name in params/scenarios/ or a YAML file (relative to the spec)
      plant: closed_chain
      controller: pi_pd
      params: []               # extra params files after the defaults (relative to the spec)
      overrides: {}            # {"node.param": value} applied to every run
      t_end_s: 4.0             # optional, as dualarm-run --t-end
      grip: off                # optional, as dualarm-run --grip on|off (grip-force control)
    samples: 200               # random sampling; none: a full grid (every axis 'values')
    seed: 1
    axes:                      # "node.param" ("/**" for shared values); one distribution each
      /**.load_mass_kg: {uniform: [0.5, 3.0]}
      disturbance.noise_seed: {integers: [0, 100000]}      # low inclusive, high exclusive
      disturbance.elastic_stiffness_N_per_m: {values: [0.0, 1000.0]}
      /**.friction_coefficient: {loguniform: [0.2, 0.8]}

A run's parameters are the files dualarm-run would read (``default_param_files(scenario,
plant)``, then ``base.params``) plus one generated params file holding ``base.overrides`` and the
run's axis values (:func:`run_params_doc`), with ``--plant`` / ``--controller`` as node
overrides: exactly what ``dualarm-run --engine inprocess --scenario S --plant P --controller C
--params ... --params RUN.yaml`` gives it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from dualarm_msgs_util.names import CONTROLLER_TYPES, PLANT_MODELS
from dualarm_msgs_util.params import WILDCARD, ParamError, check_value, yaml_text

DISTRIBUTIONS = ("uniform", "loguniform", "integers", "values")
BASE_KEYS = ("scenario", "plant", "controller", "params", "overrides", "t_end_s", "grip")
TOP_KEYS = ("base", "samples", "seed", "axes")
#: Parameters a sweep may not vary: the base's plant and controller options set them for every run.
RESERVED = {"model": "base.plant", "controller_type": "base.controller"}


class SpecError(ValueError):
    """A bad sweep spec; the message names the file, the key and the value."""


@dataclass(frozen=True)
class Axis:
    """One swept parameter: ``key`` "node.param" (node "/**" for all), a distribution, its args."""

    key: str
    node: str
    param: str
    dist: str
    args: tuple
    kind: str  # the parameter's schema kind: "double", "int", "bool", "string"

    @property
    def numeric(self) -> bool:
        return self.kind in ("double", "int")


@dataclass
class Spec:
    path: Path
    scenario: str
    plant: str
    controller: str
    params: list[Path]
    overrides: dict[str, Any]
    t_end: float | None
    samples: int | None
    seed: int
    axes: list[Axis]
    raw: dict = field(default_factory=dict)
    #: grip-force control on (``base.grip``)
    grip: bool = False

    @property
    def grid(self) -> bool:
        return self.samples is None

    def base_files(self) -> list[Path]:
        """The params files of every run before the run's own file (dualarm-run's order)."""
        from dualarm_msgs_util.param_files import default_param_files

        return default_param_files(self.scenario, self.plant) + list(self.params)


def _split_key(key: str) -> tuple[str, str]:
    if key.startswith(WILDCARD + "."):
        return WILDCARD, key[len(WILDCARD) + 1 :]
    node, sep, param = key.partition(".")
    if not sep or not node or not param:
        raise ValueError("expected 'node.param' or '/**.param'")
    return node.lstrip("/"), param


def _specs_for(node: str, param: str, schemas) -> list:
    """The ParamSpecs ``node.param`` names (several for '/**': one per node that has it)."""
    if node == WILDCARD:
        return [s for sch in schemas.values() for s in sch if s.name == param]
    if node not in schemas:
        raise ValueError(f"names no node of the graph (nodes: {', '.join(sorted(schemas))})")
    found = [s for s in schemas[node] if s.name == param]
    if not found:
        raise ValueError(f"node '{node}' has no parameter '{param}'")
    return found


def _check(specs, value, where: str) -> Any:
    for s in specs:
        value = check_value(s, value, where=where)
    return value


def load_spec(path: str | Path, schemas: Mapping | None = None, optimize: bool = False) -> Spec:
    """Read and validate a spec (``optimize``: for --optimize, where a grid needs no 'values').
    Raises SpecError naming the file, key and value."""
    path = Path(path)
    if schemas is None:
        from dualarm_engine.schemas import graph_schemas

        schemas = graph_schemas()
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the spec: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping):
        raise SpecError(f"{path}: expected a mapping with keys {', '.join(TOP_KEYS)}")

    def fail(key: str, value: Any, why: str):
        raise SpecError(f"{path}: {key} = {value!r}: {why}")

    for k in doc:
        if k not in TOP_KEYS:
            fail(str(k), doc[k], f"unknown key (known: {', '.join(TOP_KEYS)})")
    base = doc.get("base") or {}
    if not isinstance(base, Mapping):
        fail("base", base, "expected a mapping")
    for k in base:
        if k not in BASE_KEYS:
            fail(f"base.{k}", base[k], f"unknown key (known: {', '.join(BASE_KEYS)})")
    here = path.parent

    scenario = base.get("scenario", "paper")
    if not isinstance(scenario, str):
        fail("base.scenario", scenario, "expected a scenario name or a YAML file")
    if Path(scenario).suffix in (".yaml", ".yml"):
        sc = Path(scenario) if Path(scenario).is_absolute() else here / scenario
        if not sc.is_file():
            fail("base.scenario", scenario, f"no such file ({sc})")
        scenario = str(sc.resolve())
    else:
        from dualarm_msgs_util.param_files import params_dir

        if not (params_dir() / "scenarios" / f"{scenario}.yaml").is_file():
            known = sorted(p.stem for p in (params_dir() / "scenarios").glob("*.yaml"))
            fail("base.scenario", scenario, f"no such scenario (known: {', '.join(known)})")
    plant = base.get("plant", "closed_chain")
    if plant not in PLANT_MODELS:
        fail("base.plant", plant, f"must be one of {', '.join(PLANT_MODELS)}")
    controller = base.get("controller", "pi_pd")
    if controller not in CONTROLLER_TYPES:
        fail("base.controller", controller, f"must be one of {', '.join(CONTROLLER_TYPES)}")
    params = base.get("params") or []
    if not isinstance(params, list):
        fail("base.params", params, "expected a list of params files")
    files = []
    for i, f in enumerate(params):
        p = Path(str(f))
        p = p if p.is_absolute() else here / p
        if not p.is_file():
            fail(f"base.params[{i}]", f, f"no such file ({p})")
        files.append(p.resolve())
    t_end = base.get("t_end_s")
    if t_end is not None and (
        isinstance(t_end, bool) or not isinstance(t_end, (int, float)) or t_end <= 0
    ):
        fail("base.t_end_s", t_end, "expected a number of seconds > 0")
    grip = base.get("grip", False)
    if isinstance(grip, str) and grip in ("on", "off"):
        grip = grip == "on"
    if not isinstance(grip, bool):
        fail("base.grip", grip, "expected on or off")
    if grip and plant == "paper":
        fail("base.grip", "on", "the paper model prescribes its forces: no grip-force control")
    overrides = base.get("overrides") or {}
    if not isinstance(overrides, Mapping):
        fail("base.overrides", overrides, 'expected a mapping {"node.param": value}')
    ov = {}
    for key, value in overrides.items():
        try:
            node, param = _split_key(str(key))
            specs = _specs_for(node, param, schemas)
            if not specs:
                raise ValueError(f"no node has a parameter '{param}'")
            if param in RESERVED:
                raise ValueError(f"set by {RESERVED[param]}")
            ov[str(key)] = _check(specs, value, where=f"{path}: base.overrides.{key}")
        except ParamError as exc:
            raise SpecError(str(exc)) from None
        except ValueError as exc:
            fail(f"base.overrides.{key}", value, str(exc))

    samples = doc.get("samples")
    if samples is not None and (
        isinstance(samples, bool) or not isinstance(samples, int) or samples < 1
    ):
        fail("samples", samples, "expected an integer >= 1 (or leave it out for a full grid)")
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        fail("seed", seed, "expected an integer >= 0")
    axes_doc = doc.get("axes")
    if not isinstance(axes_doc, Mapping) or not axes_doc:
        fail(
            "axes",
            axes_doc,
            'expected a mapping of at least one "node.param": {distribution: args}',
        )
    axes = []
    for key, d in axes_doc.items():
        key = str(key)
        where = f"axes.{key}"
        try:
            node, param = _split_key(key)
            specs = _specs_for(node, param, schemas)
            if not specs:
                raise ValueError(f"no node has a parameter '{param}'")
            if param in RESERVED:
                raise ValueError(f"set by {RESERVED[param]}, not an axis")
        except ValueError as exc:
            fail(where, d, str(exc))
        kind = specs[0].kind
        if kind.endswith("_array"):
            fail(where, d, f"'{param}' is an array parameter ({kind}); sweep a scalar parameter")
        if not isinstance(d, Mapping) or len(d) != 1 or next(iter(d)) not in DISTRIBUTIONS:
            fail(where, d, f"expected one distribution: {{{' | '.join(DISTRIBUTIONS)}: ...}}")
        dist, args = next(iter(d.items()))
        where = f"{where}.{dist}"
        if dist == "values":
            if not isinstance(args, list) or not args:
                fail(where, args, "expected a non-empty list of values")
            vals = []
            for v in args:
                if kind == "double" and isinstance(v, int) and not isinstance(v, bool):
                    v = float(v)
                try:
                    vals.append(_check(specs, v, where=f"{path}: {where}"))
                except ParamError as exc:
                    raise SpecError(str(exc)) from None
            args = tuple(vals)
        else:
            if (
                not isinstance(args, list)
                or len(args) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in args)
            ):
                fail(where, args, "expected [low, high]")
            lo, hi = args
            if dist in ("uniform", "loguniform"):
                if kind != "double":
                    fail(
                        where,
                        args,
                        f"'{param}' is {kind}; {dist} draws doubles (use integers or values)",
                    )
                lo, hi = float(lo), float(hi)
                if not lo <= hi:
                    fail(where, args, "low must be <= high")
                if dist == "loguniform" and lo <= 0.0:
                    fail(where, args, "loguniform needs low > 0")
            else:
                if kind != "int":
                    fail(
                        where,
                        args,
                        f"'{param}' is {kind}; integers draws ints (use uniform or values)",
                    )
                if not (isinstance(lo, int) and isinstance(hi, int)) or not lo < hi:
                    fail(where, args, "expected integers low < high (high exclusive)")
                hi_incl = hi - 1
            for v in (lo, hi if dist != "integers" else hi_incl):
                try:
                    _check(specs, v, where=f"{path}: {where}")
                except ParamError as exc:
                    raise SpecError(str(exc)) from None
            args = (lo, hi)
        axes.append(Axis(key=key, node=node, param=param, dist=dist, args=args, kind=kind))
    if samples is None and not optimize:
        bad = [a.key for a in axes if a.dist != "values"]
        if bad:
            fail(
                "samples",
                None,
                f"a full grid needs 'values' on every axis ({', '.join(bad)} has none); "
                "give 'samples' for random sampling",
            )
    spec = Spec(
        path=path,
        scenario=scenario,
        plant=plant,
        controller=controller,
        params=files,
        overrides=ov,
        t_end=None if t_end is None else float(t_end),
        samples=samples,
        seed=seed,
        axes=axes,
        raw=dict(doc),
        grip=grip,
    )
    _check_base_files(spec, schemas)
    return spec


def _check_base_files(spec: Spec, schemas) -> None:
    from dualarm_msgs_util.params import check_files

    try:
        check_files(spec.base_files(), schemas)
    except ParamError as exc:
        raise SpecError(f"{spec.path}: base: {exc}") from None


def design(spec: Spec) -> list[dict[str, Any]]:
    """The runs: a list of {axis key: value}, in run-id order (deterministic for a spec)."""
    if spec.grid:
        return [
            dict(zip([a.key for a in spec.axes], combo))
            for combo in itertools.product(*[a.args for a in spec.axes])
        ]
    rng = np.random.default_rng(spec.seed)
    n = spec.samples
    cols = {}
    for a in spec.axes:
        if a.dist == "uniform":
            v = [float(x) for x in rng.uniform(a.args[0], a.args[1], n)]
        elif a.dist == "loguniform":
            v = [
                float(math.exp(x))
                for x in rng.uniform(math.log(a.args[0]), math.log(a.args[1]), n)
            ]
            v = [min(max(x, a.args[0]), a.args[1]) for x in v]
        elif a.dist == "integers":
            v = [int(x) for x in rng.integers(a.args[0], a.args[1], n)]
        else:
            idx = rng.integers(0, len(a.args), n)
            v = [a.args[int(i)] for i in idx]
        cols[a.key] = v
    return [{k: cols[k][i] for k in cols} for i in range(n)]


def run_id(i: int, n: int) -> str:
    return f"r{i:0{max(4, len(str(n - 1)))}d}"


def run_params_doc(spec: Spec, values: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """{section: {param: value}} of a run's own params file: base.overrides, then axis values."""
    out: dict[str, dict[str, Any]] = {}
    for key, value in list(spec.overrides.items()) + list(values.items()):
        node, param = _split_key(key)
        out.setdefault(node, {})[param] = value
    return out


def params_yaml(sections: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    """A ROS 2 params file with these sections (values written so that they read back typed)."""
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    for node in sorted(sections, key=lambda s: (s != WILDCARD, s)):
        lines.append(f"{json_key(node)}:")
        lines.append("  ros__parameters:")
        for k, v in sections[node].items():
            lines.append(f"    {k}: {yaml_text(v)}")
    return "\n".join(lines) + "\n"


def json_key(node: str) -> str:
    return '"/**"' if node == WILDCARD else node
