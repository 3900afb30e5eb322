"""ROS 2 parameter files: schemas, loading and validation, without rclpy.

A parameter file has the layout ``ros2 run --ros-args --params-file`` reads::

    /**:                       # every node
      ros__parameters: {use_sim_time: true, dt_s: 0.001}
    plant:                     # one node, by name
      ros__parameters: {model: paper}

Nested mappings under ``ros__parameters`` become dotted names (``a: {b: 1}`` is ``a.b``), as in
rclpy. Values are typed as strictly as rclpy types them: ``10`` is an integer and is refused for a
double parameter (write ``10.0``), because a node started with that file would refuse it too.

Every node describes its parameters once, as a list of :class:`ParamSpec` (its *schema*). The same
schema gives the node's ``declare_parameter`` descriptors (see ``dualarm_msgs_util.ros_params``)
and validates files for the in-process engine, so a value is checked the same way on both paths.
Errors are :class:`ParamError` and name the file, the key and the value.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

WILDCARD = "/**"

#: libyaml's safe loader when PyYAML has it (the same YAML, about 10 times faster than the
#: pure-Python one), else the pure-Python one.
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

KINDS = (
    "double",
    "int",
    "bool",
    "string",
    "double_array",
    "int_array",
    "bool_array",
    "string_array",
)


class ParamError(ValueError):
    """A parameter file or value is wrong. The message names file, key and value."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of one node.

    kind: one of :data:`KINDS`. min/max: inclusive bounds for numbers and every element of numeric
    arrays (``exclusive_min`` makes the lower bound strict). length: required array length.
    choices: allowed values of a string parameter.
    """

    name: str
    kind: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    exclusive_min: bool = False
    length: int | None = None
    min_length: int | None = None
    choices: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"ParamSpec {self.name}: unknown kind {self.kind!r}")
        check_value(self, self.default, where=f"default of {self.name}")

    @property
    def range_text(self) -> str:
        parts = []
        if self.min is not None:
            parts.append(f"{'>' if self.exclusive_min else '>='} {self.min:g}")
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        if self.length is not None:
            parts.append(f"length {self.length}")
        if self.min_length is not None:
            parts.append(f"length >= {self.min_length}")
        if self.choices:
            parts.append("one of " + "|".join(self.choices))
        return ", ".join(parts)


def _scalar_ok(kind: str, v: Any) -> bool:
    if kind == "double":
        return isinstance(v, float)
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool)
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "string":
        return isinstance(v, str)
    raise AssertionError(kind)


def check_value(spec: ParamSpec, value: Any, where: str) -> Any:
    """Validate ``value`` against ``spec``; return it normalized (arrays as lists).

    ``where`` is how the error message names the value's origin, e.g. ``"params/plant.yaml:
    plant.dt_s"``.
    """

    def fail(why: str):
        raise ParamError(f"{where} = {value!r}: {why} ({spec.description})")

    scalar_kind = spec.kind.removesuffix("_array")
    if spec.kind.endswith("_array"):
        if isinstance(value, tuple):
            value = list(value)
        if not isinstance(value, list):
            fail(f"expected a list of {scalar_kind}s")
        items = value
        if spec.length is not None and len(items) != spec.length:
            fail(f"expected {spec.length} elements, got {len(items)}")
        if spec.min_length is not None and len(items) < spec.min_length:
            fail(f"expected at least {spec.min_length} elements, got {len(items)}")
    else:
        items = [value]
    for v in items:
        if not _scalar_ok(scalar_kind, v):
            if scalar_kind == "double" and isinstance(v, int) and not isinstance(v, bool):
                fail(f"{v} is an integer; write {float(v)!r} (ROS 2 types parameters strictly)")
            fail(f"expected {spec.kind}, got {type(v).__name__}")
        if scalar_kind in ("double", "int"):
            if not math.isfinite(v):
                fail("must be finite")
            if spec.min is not None and (v < spec.min or (spec.exclusive_min and v == spec.min)):
                fail(f"must be {'>' if spec.exclusive_min else '>='} {spec.min:g}")
            if spec.max is not None and v > spec.max:
                fail(f"must be <= {spec.max:g}")
        if spec.choices is not None and v not in spec.choices:
            fail(f"must be one of {', '.join(spec.choices)}")
    return list(value) if spec.kind.endswith("_array") else value


def _flatten(d: Mapping, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def _section_node(key: str) -> str:
    """Normalize a section key: '/**' stays, '/plant' and 'plant' become 'plant'."""
    if key == WILDCARD:
        return WILDCARD
    return key.lstrip("/")


def read_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Parse one ROS 2 parameter file into ``{section: {dotted_name: value}}``.

    Sections are ``'/**'`` or a node name (leading '/' removed).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParamError(f"{path}: cannot read parameter file: {exc.strerror}") from None
    return parse_params_text(text, str(path))


def parse_params_text(text: str, name: str) -> dict[str, dict[str, Any]]:
    """Parse the text of a ROS 2 parameter file (``name``: how errors name it) into ``{section:
    {dotted_name: value}}``, as :func:`read_params_file`."""
    path = name
    try:
        doc = yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise ParamError(f"{path}: not valid YAML: {exc}") from None
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ParamError(
            f"{path}: expected a mapping of node names to 'ros__parameters', got "
            f"{type(doc).__name__}"
        )
    sections: dict[str, dict[str, Any]] = {}
    for key, body in doc.items():
        if not isinstance(key, str):
            raise ParamError(f"{path}: section key {key!r} is not a node name")
        if not isinstance(body, Mapping) or set(body) != {"ros__parameters"}:
            raise ParamError(f"{path}: section {key!r} must contain exactly 'ros__parameters'")
        params = body["ros__parameters"]
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise ParamError(f"{path}: {key}.ros__parameters must be a mapping")
        sections.setdefault(_section_node(key), {}).update(_flatten(params))
    return sections


@dataclass(frozen=True, eq=False)
class ParamDocument:
    """One parameter file, read and parsed once: ``name`` (the file as errors and origins name
    it: the path as given), ``sections`` (``{section: {dotted_name: value}}``, as
    :func:`read_params_file` gives; read-only by convention) and ``digest`` (SHA-256 of the text).

    :func:`resolve_node_params` and :func:`check_files` take these in place of paths: a run's
    files are parsed once (:func:`load_documents`) and every node resolved from the same
    documents."""

    name: str
    sections: Mapping[str, Mapping[str, Any]]
    digest: str = ""

    def __str__(self) -> str:
        return self.name

    @property
    def key(self) -> tuple[str, str]:
        """(name, digest): what identifies the document's content under its name."""
        return self.name, self.digest


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


#: Parsed documents of this process by (name, digest of the text): a file whose text did not
#: change is parsed once per process (:func:`load_documents` with ``cache=True``).
_PARSED: dict[tuple[str, str], ParamDocument] = {}
_PARSED_MAX = 256


def document_from_text(text: str, name: str, cache: bool = True) -> ParamDocument:
    """The :class:`ParamDocument` of ``text`` (named ``name``); with ``cache``, parsed once per
    process for each (name, text)."""
    return _document(text, name, name, cache)


def _document(text: str, name: str, parse_name: str, cache: bool) -> ParamDocument:
    digest = _digest(text)
    if not cache:
        return ParamDocument(name, parse_params_text(text, parse_name), digest)
    doc = _PARSED.get((name, digest))
    if doc is None:
        doc = ParamDocument(name, parse_params_text(text, parse_name), digest)
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.clear()
        _PARSED[name, digest] = doc
    return doc


def load_documents(
    files: Iterable[str | Path | ParamDocument], cache: bool = True
) -> tuple[ParamDocument, ...]:
    """Read and parse each of ``files`` once, in order; a :class:`ParamDocument` is taken as it
    is. Errors (:class:`ParamError`) name the file, as :func:`read_params_file`'s do. ``cache``
    (the default): a file whose text this process parsed before is not parsed again (it is still
    read, so a changed file is parsed anew; ``dualarm-run`` resolved a run's files ~140 times,
    1.7 s of YAML parsing per run, before every path went through the cache)."""
    return tuple(_documents(files, cache))


def _documents(files, cache: bool = True):
    """The documents of ``files`` one at a time (a path is read and parsed when its turn comes,
    so errors come in file order)."""
    for f in files:
        if isinstance(f, ParamDocument):
            yield f
            continue
        path = Path(f)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ParamError(f"{path}: cannot read parameter file: {exc.strerror}") from None
        # value errors name the file as given, read and parse errors as a Path (as before)
        yield _document(text, str(f), str(path), cache)


@dataclass
class ResolvedParams:
    """Parameter values of one node, with the origin of each (file or 'default' or 'override')."""

    node: str
    values: dict[str, Any]
    origin: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Any:
        return self.values[key]


# Parameters every rclpy node has; files may set them for any node.
ROS_BUILTIN = ("use_sim_time",)


def resolve_node_params(
    files: Sequence[str | Path | ParamDocument],
    node: str,
    schema: Sequence[ParamSpec],
    overrides: Mapping[str, Any] | None = None,
    partial: bool = False,
) -> ResolvedParams:
    """Values of ``node``'s parameters from ``files`` (in order, later wins; within a file the
    ``/**`` section first, then the node's own), then ``overrides``; defaults for the rest.

    ``files``: paths, or :class:`ParamDocument` (parsed once by :func:`load_documents`; each path
    given is read and parsed here). A key in the node's own section that the schema does not know
    is an error, unless ``partial``
    (the schema is only a part of the node's, e.g. the shared robot parameters). Keys in ``/**``
    that this node does not have are ignored here (other nodes have them; :func:`check_files`
    checks that some node does).
    """
    specs = {s.name: s for s in schema}
    values = {
        s.name: (list(s.default) if isinstance(s.default, (list, tuple)) else s.default)
        for s in schema
    }
    origin = {s.name: "default" for s in schema}
    for f in _documents(files):
        sections = f.sections
        for section in (WILDCARD, node):
            for key, value in sections.get(section, {}).items():
                if key in ROS_BUILTIN:
                    continue
                if key not in specs:
                    if section == WILDCARD or partial:
                        continue
                    known = ", ".join(sorted(specs))
                    raise ParamError(
                        f"{f}: {node}.{key} = {value!r}: unknown parameter of node '{node}' "
                        f"(known: {known})"
                    )
                values[key] = check_value(specs[key], value, where=f"{f}: {section}.{key}")
                origin[key] = f.name
    for key, value in (overrides or {}).items():
        if key not in specs:
            raise ParamError(
                f"override {node}.{key} = {value!r}: unknown parameter of node '{node}'"
            )
        values[key] = check_value(specs[key], value, where=f"override {node}.{key}")
        origin[key] = "override"
    return ResolvedParams(node=node, values=values, origin=origin)


def merge_schemas(*schemas: Sequence[ParamSpec]) -> tuple[ParamSpec, ...]:
    """The parameters of ``schemas`` in order, each name once (the first spec of a name wins)."""
    seen: set[str] = set()
    out: list[ParamSpec] = []
    for schema in schemas:
        for s in schema:
            if s.name not in seen:
                seen.add(s.name)
                out.append(s)
    return tuple(out)


def check_files(
    files: Sequence[str | Path | ParamDocument], schemas: Mapping[str, Sequence[ParamSpec]]
) -> None:
    """Check whole files against every node's schema before anything starts.

    ``schemas`` maps node name to schema. Every section must name a known node (or be ``/**``),
    every key of a node section must be in that node's schema, and every ``/**`` key must belong
    to at least one node (or be a ROS built-in such as ``use_sim_time``); all values are validated.
    ``files``: paths or :class:`ParamDocument` (see :func:`resolve_node_params`).
    """
    all_specs: dict[str, list[ParamSpec]] = {}
    for schema in schemas.values():
        for s in schema:
            all_specs.setdefault(s.name, []).append(s)
    for f in _documents(files):
        for section, params in f.sections.items():
            if section != WILDCARD and section not in schemas:
                raise ParamError(
                    f"{f}: section '{section}' names no node of this graph "
                    f"(nodes: {', '.join(sorted(schemas))})"
                )
            for key, value in params.items():
                if key in ROS_BUILTIN:
                    if key == "use_sim_time" and not isinstance(value, bool):
                        raise ParamError(f"{f}: {section}.{key} = {value!r}: expected bool")
                    continue
                if section == WILDCARD:
                    if key not in all_specs:
                        raise ParamError(
                            f"{f}: /**.{key} = {value!r}: no node has a parameter '{key}'"
                        )
                    for spec in all_specs[key]:
                        check_value(spec, value, where=f"{f}: /**.{key}")
                else:
                    specs = {s.name: s for s in schemas[section]}
                    if key not in specs:
                        raise ParamError(
                            f"{f}: {section}.{key} = {value!r}: unknown parameter of node "
                            f"'{section}'"
                        )
                    check_value(specs[key], value, where=f"{f}: {section}.{key}")


def merge_overrides(
    *layers: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, dict[str, Any]]:
    """Per-node overrides ``{node or '/**': {param: value}}`` applied one layer after the other,
    as one mapping that gives every node what the layers in turn would (a node takes the
    wildcard values, then its own): a later layer's wildcard value also replaces an earlier
    layer's value of that key in a node section, as a later params file's ``/**`` section does."""
    out: dict[str, dict[str, Any]] = {}
    for layer in layers:
        for section, params in (layer or {}).items():
            if section == WILDCARD:
                for node, own in out.items():
                    if node != WILDCARD:
                        for key in params:
                            own.pop(key, None)
            out.setdefault(section, {}).update(params)
    return out


def check_overrides(
    overrides: Mapping[str, Mapping[str, Any]], schemas: Mapping[str, Sequence[ParamSpec]]
) -> None:
    """Check per-node overrides against every node's schema, as :func:`check_files` checks a
    file: the node must be one of ``schemas`` (or ``/**``), the key one of its parameters (for
    ``/**``: of some node's), the value valid. Errors name the override, the key and the value
    (``override plant.dt_s = ...``)."""
    all_specs: dict[str, list[ParamSpec]] = {}
    for schema in schemas.values():
        for s in schema:
            all_specs.setdefault(s.name, []).append(s)
    for section, params in overrides.items():
        if section != WILDCARD and section not in schemas:
            raise ParamError(
                f"override {section}: names no node of this graph "
                f"(nodes: {', '.join(sorted(schemas))})"
            )
        for key, value in params.items():
            where = f"override {section}.{key}"
            if key in ROS_BUILTIN:
                if key == "use_sim_time" and not isinstance(value, bool):
                    raise ParamError(f"{where} = {value!r}: expected bool")
                continue
            if section == WILDCARD:
                if key not in all_specs:
                    raise ParamError(f"{where} = {value!r}: no node has a parameter '{key}'")
                for spec in all_specs[key]:
                    check_value(spec, value, where=where)
            else:
                specs = {s.name: s for s in schemas[section]}
                if key not in specs:
                    raise ParamError(f"{where} = {value!r}: unknown parameter of node '{section}'")
                check_value(specs[key], value, where=where)


def params_files_from_args(args: Iterable[str]) -> list[str]:
    """The ``--params-file FILE`` values of a ROS argument list, in order."""
    args = list(args)
    out = []
    for i, a in enumerate(args):
        if a == "--params-file" and i + 1 < len(args):
            out.append(args[i + 1])
    return out


def overrides_from_args(args: Iterable[str]) -> dict[str, Any]:
    """The ``-p name:=value`` overrides of a ROS argument list, values parsed as YAML (as rcl
    does)."""
    args = list(args)
    out: dict[str, Any] = {}
    for i, a in enumerate(args):
        if a in ("-p", "--param") and i + 1 < len(args) and ":=" in args[i + 1]:
            name, text = args[i + 1].split(":=", 1)
            out[name] = yaml.safe_load(text)
    return out


_YAML_WORDS = {"y", "n", "yes", "no", "true", "false", "on", "off", "null"}


def yaml_text(value) -> str:
    """``value`` as it is written in a params file (YAML flow style that PyYAML reads back as the
    same typed value: ``1.0e-06`` for a float, ``true`` for a bool, ``[a, b]`` for a list)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        s = repr(value)
        mant, _, exp = s.partition("e")
        if exp and "." not in mant:
            s = f"{mant}.0e{exp}"  # PyYAML reads 1e-06 as a string, 1.0e-06 as a float
        return s
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_text(v) for v in value) + "]"
    s = str(value)
    # plain only when YAML surely reads it back as this string; otherwise double-quoted (JSON is
    # YAML)
    plain = re.fullmatch(r"[A-Za-z_][A-Za-z0-9_./-]*", s) and s.lower() not in _YAML_WORDS
    return s if plain else json.dumps(s)
