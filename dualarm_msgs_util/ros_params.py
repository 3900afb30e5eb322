"""Declare a node's parameters from its schema and validate them at start-up (rclpy).

Two checks, in this order, so that a bad value is reported the way a user can fix it:

1. the ``--params-file`` files and ``-p`` overrides of the node's own arguments are resolved with
   :func:`dualarm_msgs_util.params.resolve_node_params` (error names file, key and value) -- before
   rclpy sees them, which would refuse e.g. ``10`` for a double with a less helpful message;
2. every parameter is declared with a descriptor (description, range, read-only) and the values
   rclpy ends up with are checked against the schema again.

Both raise :class:`~dualarm_msgs_util.params.ParamError`; :func:`fail` turns it into one line on
stderr and exit code 2.
"""

from __future__ import annotations

import array
import sys
from typing import Any, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from .params import (
    ParamError,
    ParamSpec,
    check_value,
    overrides_from_args,
    params_files_from_args,
    resolve_node_params,
)

#: Exit code of a node stopped by a bad parameter.
EXIT_BAD_PARAMS = 2

_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "int": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "string": ParameterType.PARAMETER_STRING,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "int_array": ParameterType.PARAMETER_INTEGER_ARRAY,
    "bool_array": ParameterType.PARAMETER_BOOL_ARRAY,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
}
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of ``spec``: type, description (with the range in words), read-only,
    and a FloatingPointRange/IntegerRange for a bounded scalar."""
    desc = spec.description
    if spec.range_text:
        desc = f"{desc} [{spec.range_text}]"
    d = ParameterDescriptor(
        type=_TYPES[spec.kind],
        description=desc,
        read_only=True,
        additional_constraints=spec.range_text,
    )
    if spec.min is not None or spec.max is not None:
        if spec.kind == "double":
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(spec.min) if spec.min is not None else -float("inf"),
                    to_value=float(spec.max) if spec.max is not None else float("inf"),
                    step=0.0,
                )
            ]
        elif spec.kind == "int":
            d.integer_range = [
                IntegerRange(
                    from_value=int(spec.min) if spec.min is not None else _INT_MIN,
                    to_value=int(spec.max) if spec.max is not None else _INT_MAX,
                    step=0,
                )
            ]
    return d


def ros_args_of(argv: Sequence[str]) -> list[str]:
    """The ROS arguments of a command line: everything from the first ``--ros-args`` on."""
    argv = list(argv)
    return argv[argv.index("--ros-args") :] if "--ros-args" in argv else []


def _plain(value: Any) -> Any:
    if isinstance(value, (array.array, tuple)):
        return list(value)
    return value


def declare_from_schema(
    node: Node, schema: Sequence[ParamSpec], ros_args: Sequence[str]
) -> dict[str, Any]:
    """Check, declare and read back every parameter of ``schema`` on ``node``.

    ``ros_args`` are the node's own ROS arguments (``--ros-args ... --params-file F -p k:=v``), the
    source of the values rclpy applies. Returns ``{name: value}`` (arrays as lists). ParamError on
    a
    bad value, naming file, key and value where the value came from a file.
    """
    name = node.get_name()
    files = params_files_from_args(ros_args)
    overrides = overrides_from_args(ros_args)
    known = {s.name for s in schema}
    # -p applies to every node of a process; keep those this node has (rclpy ignores the others
    # too).
    own = {k: v for k, v in overrides.items() if k in known}
    resolve_node_params(files, name, schema, own)
    values: dict[str, Any] = {}
    for spec in schema:
        try:
            p = node.declare_parameter(spec.name, _plain(spec.default), descriptor(spec))
        except (ParameterException, TypeError, ValueError) as exc:
            raise ParamError(f"{name}.{spec.name}: {exc}") from None
        values[spec.name] = check_value(
            spec, _plain(p.value), where=f"parameter {name}.{spec.name}"
        )
    return values


def fail(node_name: str, exc: BaseException, code: int = EXIT_BAD_PARAMS) -> int:
    """Print ``<node>: error: <message>`` on stderr (one line) and return ``code``."""
    print(f"{node_name}: error: {' '.join(str(exc).split())}", file=sys.stderr, flush=True)
    return code
