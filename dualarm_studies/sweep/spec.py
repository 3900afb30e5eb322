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
    r = _SpecReader(path, schemas)
    doc = r.document()
    base = r.base(doc)
    scenario = r.scenario(base)
    plant, controller = r.plant_and_controller(base)
    files = r.params_files(base)
    t_end = r.t_end(base)
    grip = r.grip(base, plant)
    overrides = r.overrides(base)
    samples, seed = r.samples_and_seed(doc)
    axes = r.axes(doc.get("axes"))
    if samples is None and not optimize:
        r.check_grid(axes)
    spec = Spec(
        path=path,
        scenario=scenario,
        plant=plant,
        controller=controller,
        params=files,
        overrides=overrides,
        t_end=None if t_end is None else float(t_end),
        samples=samples,
        seed=seed,
        axes=axes,
        raw=dict(doc),
        grip=grip,
    )
    _check_base_files(spec, schemas)
    return spec


class _SpecReader:
    """The steps of :func:`load_spec`, each reading and checking one part of the spec file
    ``path`` against the node ``schemas``; every error a SpecError naming file, key and value."""

    def __init__(self, path: Path, schemas: Mapping):
        self.path, self.schemas, self.here = path, schemas, path.parent

    def fail(self, key: str, value: Any, why: str):
        raise SpecError(f"{self.path}: {key} = {value!r}: {why}")

    def document(self) -> Mapping:
        """The YAML document: a mapping of the known top-level keys."""
        path = self.path
        try:
            doc = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise SpecError(f"{path}: cannot read the spec: {exc.strerror}") from None
        except yaml.YAMLError as exc:
            raise SpecError(f"{path}: not valid YAML: {exc}") from None
        if not isinstance(doc, Mapping):
            raise SpecError(f"{path}: expected a mapping with keys {', '.join(TOP_KEYS)}")
        for k in doc:
            if k not in TOP_KEYS:
                self.fail(str(k), doc[k], f"unknown key (known: {', '.join(TOP_KEYS)})")
        return doc

    def base(self, doc: Mapping) -> Mapping:
        """``base``: a mapping of the known base keys."""
        base = doc.get("base") or {}
        if not isinstance(base, Mapping):
            self.fail("base", base, "expected a mapping")
        for k in base:
            if k not in BASE_KEYS:
                self.fail(f"base.{k}", base[k], f"unknown key (known: {', '.join(BASE_KEYS)})")
        return base

    def scenario(self, base: Mapping) -> str:
        """``base.scenario``: a scenario of params/scenarios/ by name, or a YAML file (absolute
        path; relative to the spec)."""
        scenario = base.get("scenario", "paper")
        if not isinstance(scenario, str):
            self.fail("base.scenario", scenario, "expected a scenario name or a YAML file")
        if Path(scenario).suffix in (".yaml", ".yml"):
            sc = Path(scenario) if Path(scenario).is_absolute() else self.here / scenario
            if not sc.is_file():
                self.fail("base.scenario", scenario, f"no such file ({sc})")
            return str(sc.resolve())
        from dualarm_msgs_util.param_files import params_dir

        if not (params_dir() / "scenarios" / f"{scenario}.yaml").is_file():
            known = sorted(p.stem for p in (params_dir() / "scenarios").glob("*.yaml"))
            self.fail("base.scenario", scenario, f"no such scenario (known: {', '.join(known)})")
        return scenario

    def plant_and_controller(self, base: Mapping) -> tuple[str, str]:
        plant = base.get("plant", "closed_chain")
        if plant not in PLANT_MODELS:
            self.fail("base.plant", plant, f"must be one of {', '.join(PLANT_MODELS)}")
        controller = base.get("controller", "pi_pd")
        if controller not in CONTROLLER_TYPES:
            self.fail(
                "base.controller", controller, f"must be one of {', '.join(CONTROLLER_TYPES)}"
            )
        return plant, controller

    def params_files(self, base: Mapping) -> list[Path]:
        """``base.params``: existing files (relative to the spec), resolved."""
        params = base.get("params") or []
        if not isinstance(params, list):
            self.fail("base.params", params, "expected a list of params files")
        files = []
        for i, f in enumerate(params):
            p = Path(str(f))
            p = p if p.is_absolute() else self.here / p
            if not p.is_file():
                self.fail(f"base.params[{i}]", f, f"no such file ({p})")
            files.append(p.resolve())
        return files

    def t_end(self, base: Mapping):
        t_end = base.get("t_end_s")
        if t_end is not None and (
            isinstance(t_end, bool) or not isinstance(t_end, (int, float)) or t_end <= 0
        ):
            self.fail("base.t_end_s", t_end, "expected a number of seconds > 0")
        return t_end

    def grip(self, base: Mapping, plant: str) -> bool:
        """``base.grip``: on or off (or a boolean); never on with the paper model."""
        grip = base.get("grip", False)
        if isinstance(grip, str) and grip in ("on", "off"):
            grip = grip == "on"
        if not isinstance(grip, bool):
            self.fail("base.grip", grip, "expected on or off")
        if grip and plant == "paper":
            self.fail(
                "base.grip", "on", "the paper model prescribes its forces: no grip-force control"
            )
        return grip

    def _param_specs(self, key: str, reserved: str) -> tuple[str, str, list]:
        """Node, parameter and the ParamSpecs "node.param" ``key`` names; ValueError for a
        parameter no node has or one of :data:`RESERVED` (``reserved``: what that message adds)."""
        node, param = _split_key(key)
        specs = _specs_for(node, param, self.schemas)
        if not specs:
            raise ValueError(f"no node has a parameter '{param}'")
        if param in RESERVED:
            raise ValueError(f"set by {RESERVED[param]}{reserved}")
        return node, param, specs

    def overrides(self, base: Mapping) -> dict[str, Any]:
        """``base.overrides``: each "node.param" value checked against its schemas."""
        overrides = base.get("overrides") or {}
        if not isinstance(overrides, Mapping):
            self.fail("base.overrides", overrides, 'expected a mapping {"node.param": value}')
        ov = {}
        for key, value in overrides.items():
            try:
                _node, _param, specs = self._param_specs(str(key), "")
                ov[str(key)] = _check(specs, value, where=f"{self.path}: base.overrides.{key}")
            except ParamError as exc:
                raise SpecError(str(exc)) from None
            except ValueError as exc:
                self.fail(f"base.overrides.{key}", value, str(exc))
        return ov

    def samples_and_seed(self, doc: Mapping) -> tuple[int | None, int]:
        samples = doc.get("samples")
        if samples is not None and (
            isinstance(samples, bool) or not isinstance(samples, int) or samples < 1
        ):
            self.fail(
                "samples", samples, "expected an integer >= 1 (or leave it out for a full grid)"
            )
        seed = doc.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            self.fail("seed", seed, "expected an integer >= 0")
        return samples, seed

    def axes(self, axes_doc) -> list[Axis]:
        """``axes``: at least one "node.param": {distribution: args}."""
        if not isinstance(axes_doc, Mapping) or not axes_doc:
            self.fail(
                "axes",
                axes_doc,
                'expected a mapping of at least one "node.param": {distribution: args}',
            )
        return [self.axis(str(key), d) for key, d in axes_doc.items()]

    def axis(self, key: str, d) -> Axis:
        """One axis: a scalar parameter and one distribution whose arguments its schemas
        accept."""
        where = f"axes.{key}"
        try:
            node, param, specs = self._param_specs(key, ", not an axis")
        except ValueError as exc:
            self.fail(where, d, str(exc))
        kind = specs[0].kind
        if kind.endswith("_array"):
            self.fail(
                where, d, f"'{param}' is an array parameter ({kind}); sweep a scalar parameter"
            )
        if not isinstance(d, Mapping) or len(d) != 1 or next(iter(d)) not in DISTRIBUTIONS:
            self.fail(where, d, f"expected one distribution: {{{' | '.join(DISTRIBUTIONS)}: ...}}")
        dist, args = next(iter(d.items()))
        where = f"{where}.{dist}"
        if dist == "values":
            args = self.values(where, args, kind, specs)
        else:
            args = self.bounds(where, args, dist, kind, param, specs)
        return Axis(key=key, node=node, param=param, dist=dist, args=args, kind=kind)

    def values(self, where: str, args, kind: str, specs) -> tuple:
        """A 'values' axis: a non-empty list, each value valid (ints of a double as floats)."""
        if not isinstance(args, list) or not args:
            self.fail(where, args, "expected a non-empty list of values")
        vals = []
        for v in args:
            if kind == "double" and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            try:
                vals.append(_check(specs, v, where=f"{self.path}: {where}"))
            except ParamError as exc:
                raise SpecError(str(exc)) from None
        return tuple(vals)

    def bounds(self, where: str, args, dist: str, kind: str, param: str, specs) -> tuple:
        """The [low, high] of a uniform or loguniform (doubles) or integers (ints, high
        exclusive) axis; both ends valid values."""
        if (
            not isinstance(args, list)
            or len(args) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in args)
        ):
            self.fail(where, args, "expected [low, high]")
        lo, hi = args
        if dist in ("uniform", "loguniform"):
            if kind != "double":
                self.fail(
                    where,
                    args,
                    f"'{param}' is {kind}; {dist} draws doubles (use integers or values)",
                )
            lo, hi = float(lo), float(hi)
            if not lo <= hi:
                self.fail(where, args, "low must be <= high")
            if dist == "loguniform" and lo <= 0.0:
                self.fail(where, args, "loguniform needs low > 0")
            highest = hi
        else:
            if kind != "int":
                self.fail(
                    where,
                    args,
                    f"'{param}' is {kind}; integers draws ints (use uniform or values)",
                )
            if not (isinstance(lo, int) and isinstance(hi, int)) or not lo < hi:
                self.fail(where, args, "expected integers low < high (high exclusive)")
            highest = hi - 1
        for v in (lo, highest):
            try:
                _check(specs, v, where=f"{self.path}: {where}")
            except ParamError as exc:
                raise SpecError(str(exc)) from None
        return (lo, hi)

    def check_grid(self, axes: list[Axis]) -> None:
        """A full grid (no 'samples'): every axis has 'values'."""
        bad = [a.key for a in axes if a.dist != "values"]
        if bad:
            self.fail(
                "samples",
                None,
                f"a full grid needs 'values' on every axis ({', '.join(bad)} has none); "
                "give 'samples' for random sampling",
            )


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
