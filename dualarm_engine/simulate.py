"""``simulate``: one in-process run in one call, resolved as ``dualarm-run --engine inprocess``
resolves it. No rclpy.

    from dualarm_engine import simulate

    sim = simulate("paper", "closed_chain", "pi_pd", grip=True, t_end_s=2.5)
    sim.t                      # (5001,) s
    sim["friction_margin_N"]   # (5001,) N, +inf before the grasp
    sim.joints("e")            # (5001, 4) rad, the tracking errors
    sim.metrics["grasp_held"]  # True

It is not a second engine: the params files are
:func:`dualarm_msgs_util.param_files.default_param_files` of the scenario and the plant model
(its grasp file included) followed by ``params``; the options become the per-node overrides of
:func:`dualarm_engine.inprocess.node_overrides`, then ``overrides`` apply;
:class:`dualarm_engine.config.RunConfig` resolves and checks them once;
:func:`dualarm_engine.inprocess.run_inprocess` runs them; the metrics are
:func:`dualarm_engine.metrics.run_metrics`' (what ``dualarm-run`` writes to ``metrics.json``).
So the same inputs give the numbers of ``dualarm-run --engine inprocess`` to the last bit
(``tests/engine/test_simulate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from dualarm_msgs_util.names import CONTROLLER_TYPES, PLANT_MODELS, run_name
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.progress import Bar

from .config import RunConfig
from .inprocess import Components, node_overrides, run_inprocess
from .metrics import build_metrics, run_metrics
from .timeseries import joint_columns

#: Parameters ``overrides`` may not set: the arguments of :func:`simulate` that set them.
RESERVED = {"model": "plant", "controller_type": "controller"}


@dataclass(frozen=True)
class Simulation:
    """The result of :func:`simulate`: one run's time series, events and metrics.

    Attributes
    ----------
    name : str
        The run's name in a run directory: the controller, ``<controller>_grip`` with grip-force
        control (``timeseries_<name>.csv``).
    scenario, plant, controller : str
        What ran (``scenario``: the scenario's name, a file's stem).
    grip : bool
        Grip-force control on.
    t : ndarray, shape (n,)
        Sample times t_k = k dt, s; n = round(t_end / dt) + 1 (the last row is t = t_end).
    series : dict of str to ndarray, shape (n,)
        Every column of the time series (docs/architecture.md, "Time series"; ``t_s`` is ``t``),
        in its unit (``_rad``, ``_N``, ``_m``, ...; ``q_<joint>`` rad, ``u_<joint>`` N m).
        ``sim["F1_N"]`` is ``sim.series["F1_N"]``.
    events : tuple of dict
        The plant's events, ``{"t_s", "kind", "detail"}`` (slip, slip_end, release, grasp, ...).
    metrics : dict
        The run's metrics, as ``metrics.json`` holds them under ``runs[name]`` (without its
        ``wall_s``): :func:`dualarm_engine.metrics.run_metrics` and the engine's info
        (``saturation``, ``engine_path``).
    config : RunConfig
        Every parameter of the run, resolved (``config.task.dt`` s, ``config.robot``, ...).
    wall_s : float
        Wall time of the closed loop, s.
    """

    name: str
    scenario: str
    plant: str
    controller: str
    grip: bool
    t: np.ndarray
    series: dict[str, np.ndarray]
    events: tuple[dict, ...]
    metrics: dict[str, Any]
    config: RunConfig
    wall_s: float

    def __getitem__(self, column: str) -> np.ndarray:
        """The column ``column`` of the time series, shape (n,); KeyError naming the columns."""
        try:
            return self.series[column]
        except KeyError:
            raise KeyError(
                f"no column {column!r} in run {self.name}; columns: {', '.join(self.series)}"
            ) from None

    @property
    def columns(self) -> list[str]:
        """The time series' column names, in CSV order."""
        return list(self.series)

    def joints(self, prefix: str) -> np.ndarray:
        """The four joints' columns ``<prefix>_<joint>`` as one array, shape (n, 4), joint order
        ``JOINT_NAMES`` (e.g. ``joints("e")``: tracking errors, rad; ``joints("u")``: N m)."""
        return np.column_stack([self[c] for c in joint_columns(prefix)])

    def metrics_document(self) -> dict[str, Any]:
        """The ``metrics.json`` document ``dualarm-run --engine inprocess`` writes for this one
        run (:func:`dualarm_engine.metrics.build_metrics`; no ``wall_s``)."""
        return build_metrics(
            {self.name: self.metrics},
            scenario=self.scenario,
            plant_model=self.plant,
            engine="inprocess",
            robot=self.config.robot,
            task=self.config.task,
        )


def simulate(
    scenario: str | Path = "paper",
    plant: str = "paper",
    controller: str = "pi_pd",
    *,
    grip: bool = False,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    params: Sequence[str | Path] = (),
    t_end_s: float | None = None,
    progress: bool = False,
) -> Simulation:
    """Run one closed loop in this process, as ``dualarm-run --engine inprocess`` runs it.

    Parameters
    ----------
    scenario : str or Path
        A scenario of ``params/scenarios/`` by name (``"paper"``, ``"paper_1khz"``) or a YAML file.
    plant : str
        Plant model: ``"paper"``, ``"closed_chain"`` or ``"mujoco"`` (docs/plant.md).
    controller : str
        ``"pi_pd"`` (PI+PD fuzzy) or ``"pd"`` (the paper's PD-only fuzzy controller).
    grip : bool
        Grip-force control (``dualarm-run --grip on``): the grip controller sets the squeeze and
        the trajectory's open-loop grip feed-forward is off; the run is named
        ``<controller>_grip``. The paper model prescribes its contact forces, so it has none
        (ValueError).
    overrides : dict, optional
        Per-node parameter values applied after every file and option:
        ``{node: {param: value}}``, node a section name of the params files (``"plant"``,
        ``"disturbance"``, ``"arm1_joint1_controller"``, ...) or ``"/**"`` for the shared values
        (robot, task), e.g. ``{"/**": {"load_mass_kg": 2.0}, "disturbance": {"noise_enabled":
        False}}``. Units are in the parameter names (docs/interfaces.md). ``model`` and
        ``controller_type`` are set by ``plant`` and ``controller`` only.
    params : sequence of path
        Extra ROS 2 params files after the defaults, the plant model's grasp file and the
        scenario (``dualarm-run --params``), later wins.
    t_end_s : float, optional
        End time, s (``dualarm-run --t-end``); None: the scenario's ``t_end_s``.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    Simulation
        The time series (numpy arrays, shape (n,), n = round(t_end / dt) + 1), events, metrics and
        the resolved configuration.

    Raises
    ------
    ParamError
        A bad argument, file, override key or value; the message names it (``override
        plant.dt_s = -1.0: must be > 0 ...``). Nothing ran.
    ValueError
        ``grip`` on the paper model.
    dualarm_trajectory.TrajectoryError
        The reference leaves the arms' workspace (before anything runs).
    """
    _check_choice("plant", plant, PLANT_MODELS)
    _check_choice("controller", controller, CONTROLLER_TYPES)
    if grip and plant == "paper":
        raise ValueError(
            "grip=True: the paper model prescribes its contact forces, there is no internal "
            "force to control; use plant='closed_chain' or 'mujoco'"
        )
    user = _checked_overrides(overrides)
    files = default_param_files(scenario, plant) + [Path(p) for p in params]
    # dualarm-run's options as overrides (the same call), then the caller's
    config = RunConfig.from_files(
        files, node_overrides(plant, controller, t_end_s, grip=grip), grip=grip, cache=True
    )
    if user:
        config = config.with_overrides(user)
    name = run_name(controller, grip)
    bar = Bar(config.task.t_end, f"{plant}/{name}", enabled=progress)
    try:
        res = run_inprocess(
            Components.from_config(config), progress=bar.update_to if progress else None
        )
    finally:
        bar.close()
    metrics = run_metrics(res.series, res.events, config.task)
    metrics.update(res.info)  # as dualarm-run adds them (its wall_s is Simulation.wall_s)
    return Simulation(
        name=name,
        scenario=Path(scenario).stem,
        plant=plant,
        controller=controller,
        grip=grip,
        t=res.series["t_s"],
        series=res.series,
        events=tuple(res.events),
        metrics=metrics,
        config=config,
        wall_s=res.wall_s,
    )


def _check_choice(arg: str, value: Any, choices: Sequence[str]) -> None:
    if value not in choices:
        raise ParamError(f"{arg} = {value!r}: must be one of {', '.join(choices)}")


def _checked_overrides(overrides) -> dict[str, dict[str, Any]]:
    """``overrides`` as ``{node: {param: value}}``; ParamError naming the entry of another shape
    or a reserved parameter (the keys and values are RunConfig's to check)."""
    if overrides is None:
        return {}
    if not isinstance(overrides, Mapping):
        raise ParamError(
            f"overrides = {overrides!r}: expected {{node or '/**': {{param: value}}}}"
        )
    out = {}
    for node, values in overrides.items():
        if not isinstance(values, Mapping):
            raise ParamError(
                f"overrides[{node!r}] = {values!r}: expected {{param: value}} for node {node!r} "
                f"(one shape: {{node or '/**': {{param: value}}}}, e.g. "
                f"{{'/**': {{{node!r}: {values!r}}}}})"
            )
        for key, value in values.items():
            if key in RESERVED:
                raise ParamError(
                    f"override {node}.{key} = {value!r}: set by simulate({RESERVED[key]}=...)"
                )
        out[str(node)] = dict(values)
    return out
