"""The typed run configuration: every node's parameters of one run, resolved once. No rclpy.

:meth:`RunConfig.from_files` reads and parses each params file once
(:func:`dualarm_msgs_util.params.load_documents`), checks the documents and the per-node
overrides against the graph's schemas once (:func:`dualarm_engine.schemas.graph_schemas`; a
document checked before in this process, same name and text, is not checked again), and resolves
every node the in-process engine runs from those documents and overrides: the robot and the task
(shared ``/**`` values), the plant, the trajectory, the disturbance, the four joint controllers
and, with grip-force control, the grip controller. Errors are
:class:`dualarm_msgs_util.params.ParamError` and name the file (or ``override``), the key and the
value, as the per-node ``from_files`` constructors' do.

``dualarm_engine.inprocess.Components`` is built from a RunConfig; ``dualarm-run`` resolves one per
run before anything starts; a sweep worker builds one per run from the documents it parsed once
(:func:`dualarm_msgs_util.params.load_documents` with ``cache=True``) and the run's overrides as
data.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from dualarm_fuzzy_control.params import (
    CONTROLLER_SCHEMA,
    GRIP_NODE_SCHEMA,
    ControllerParams,
    GripParams,
)
from dualarm_msgs_util.names import (
    CONTROLLER_NODES,
    DISTURBANCE_NODE,
    GRIP_NODE,
    PLANT_NODE,
    TRAJECTORY_NODE,
)
from dualarm_msgs_util.params import (
    WILDCARD,
    ParamDocument,
    ResolvedParams,
    check_files,
    check_overrides,
    load_documents,
    merge_overrides,
    resolve_node_params,
)
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA, RobotParams, TaskParams
from dualarm_sim.disturbances import DISTURBANCE_SCHEMA, DisturbanceParams
from dualarm_sim.params import PLANT_SCHEMA, PlantParams
from dualarm_trajectory.params import TRAJECTORY_SCHEMA, TrajectoryParams

Overrides = Mapping[str, Mapping[str, Any]]


def node_overrides(
    plant_model: str | None = None,
    controller: str | None = None,
    t_end: float | None = None,
    grip: bool = False,
) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides of a run (``'/**'`` for all nodes): what ``dualarm-run``
    options change. The orchestrator passes the same values as ``-p name:=value`` to each
    process. ``grip``: grip-force control on: the trajectory's open-loop grip feed-forward is
    then off (the grip controller sets the squeeze), and the plant adds the grip torques (in the
    graph it waits for them, so the orchestrator starts the grip controller's node)."""
    out: dict[str, dict[str, Any]] = {}
    if grip:
        out["trajectory"] = {"grip_feedforward_enabled": False}
        out["plant"] = {"grip_torques_enabled": True}
    if t_end is not None:
        out[WILDCARD] = {"t_end_s": float(t_end)}
    if plant_model is not None:
        out.setdefault("plant", {})["model"] = plant_model
    if controller is not None:
        for n in CONTROLLER_NODES:
            out[n] = {"controller_type": controller}
    return out


def overrides_for(node: str, overrides: Overrides) -> dict[str, Any]:
    """The overrides that apply to ``node``: the wildcard ones, then its own."""
    return {**overrides.get(WILDCARD, {}), **overrides.get(node, {})}


def own_overrides(node: str, schema, overrides: Overrides) -> dict[str, Any]:
    """Only the overrides of ``node`` that ``schema`` knows (wildcard keys belong to other nodes
    too; node-only keys, e.g. ``plant.timing_mode``, to the node's process)."""
    names = {s.name for s in schema}
    return {k: v for k, v in overrides_for(node, overrides).items() if k in names}


@functools.lru_cache(maxsize=1)
def _graph_schemas() -> Mapping:
    from .schemas import graph_schemas

    return graph_schemas()


#: (name, digest) of the documents this process checked against the graph's schemas.
_CHECKED: set[tuple[str, str]] = set()


def check_documents(documents: Sequence[ParamDocument], schemas: Mapping | None = None) -> None:
    """:func:`dualarm_msgs_util.params.check_files` of each document, once per process for the
    graph's schemas (``schemas`` None): a document with the same name and text is not checked
    again."""
    if schemas is not None:
        check_files(documents, schemas)
        return
    for doc in documents:
        if not doc.digest or doc.key not in _CHECKED:
            check_files([doc], _graph_schemas())
            if doc.digest:
                _CHECKED.add(doc.key)


@dataclass(frozen=True)
class RunConfig:
    """Every parameter of one in-process run, typed, resolved once from parsed documents and
    per-node overrides (``{node or '/**': {param: value}}``)."""

    #: the params files, in order (later wins)
    files: tuple[Path, ...]
    #: each file parsed once (the same order)
    documents: tuple[ParamDocument, ...]
    #: the per-node overrides, one layer (:func:`merge_overrides`), applied after the files
    overrides: Mapping[str, Mapping[str, Any]]
    robot: RobotParams
    task: TaskParams
    plant: PlantParams
    trajectory: TrajectoryParams
    disturbance: DisturbanceParams
    #: the four joint controllers, in JOINT_NAMES order
    controllers: tuple[ControllerParams, ...]
    #: the grip-force controller's values; None: grip-force control off
    grip: GripParams | None = None

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path | ParamDocument],
        overrides: Overrides | None = None,
        grip: bool = False,
        *,
        check: bool = True,
        cache: bool = False,
    ) -> "RunConfig":
        """The run of params ``files`` (later wins) and per-node ``overrides``; with ``grip``,
        grip-force control (the grip controller's values from its section, ``grip_controller``).

        check: the files and the overrides against the graph's schemas first (every section a
        node, every key a parameter, every value valid; :func:`check_files`). cache: a file whose
        text this process parsed before is not parsed again (a sweep worker's)."""
        docs = load_documents(
            [f if isinstance(f, ParamDocument) else Path(f) for f in files], cache=cache
        )
        return cls.from_documents(docs, overrides, grip, check=check)

    @classmethod
    def from_documents(
        cls,
        documents: Sequence[ParamDocument],
        overrides: Overrides | None = None,
        grip: bool = False,
        *,
        check: bool = True,
    ) -> "RunConfig":
        """As :meth:`from_files`, from documents parsed before (:func:`load_documents`)."""
        docs = tuple(documents)
        ov = merge_overrides(overrides)
        if check:
            check_documents(docs)
            check_overrides(ov, _graph_schemas())
        return cls._resolve(docs, ov, grip)

    @classmethod
    def _resolve(cls, docs: tuple[ParamDocument, ...], ov: Overrides, grip: bool) -> "RunConfig":
        def values(node, schema, partial=False):
            return resolve_node_params(
                docs, node, schema, own_overrides(node, schema, ov), partial=partial
            ).values

        return cls(
            files=tuple(Path(d.name) for d in docs),
            documents=docs,
            overrides=ov,
            robot=RobotParams.from_values(values(PLANT_NODE, ROBOT_SCHEMA, partial=True)),
            task=TaskParams.from_values(values(PLANT_NODE, TASK_SCHEMA, partial=True)),
            plant=PlantParams.from_values(values(PLANT_NODE, PLANT_SCHEMA)),
            trajectory=TrajectoryParams.from_values(values(TRAJECTORY_NODE, TRAJECTORY_SCHEMA)),
            disturbance=DisturbanceParams.from_values(
                values(DISTURBANCE_NODE, DISTURBANCE_SCHEMA)
            ),
            controllers=tuple(
                # from_files takes parsed documents as well as paths (the same checks and texts)
                ControllerParams.from_files(docs, n, own_overrides(n, CONTROLLER_SCHEMA, ov))
                for n in CONTROLLER_NODES
            ),
            grip=GripParams.from_files(
                docs, GRIP_NODE, own_overrides(GRIP_NODE, GRIP_NODE_SCHEMA, ov)
            )
            if grip
            else None,
        )

    def with_overrides(self, overrides: Overrides | None, grip: bool | None = None) -> "RunConfig":
        """The same documents with ``overrides`` applied after this config's own (checked against
        the graph's schemas; the documents are not read, parsed or checked again). ``grip``:
        grip-force control on or off (None: as here)."""
        ov = merge_overrides(overrides)
        check_overrides(ov, _graph_schemas())
        grip = self.grip is not None if grip is None else grip
        return self._resolve(self.documents, merge_overrides(self.overrides, ov), grip)

    def node_params(self, node: str, schema=None) -> ResolvedParams:
        """``node``'s values (and the origin of each: a file, ``default`` or ``override``) with its
        full schema (``schema`` None: the graph's) from the same documents and overrides, as the
        node's process resolves them from its ``--params-file`` and ``-p`` arguments."""
        if schema is None:
            schema = _graph_schemas()[node]
        names = {s.name for s in schema}
        own = {k: v for k, v in self.overrides.get(WILDCARD, {}).items() if k in names}
        own.update(self.overrides.get(node, {}))
        return resolve_node_params(self.documents, node, schema, own)
