"""The time series of one run: column names, row assembly, CSV round trip. No rclpy.

Both engines (in-process and the ROS collector) build rows with :class:`TimeSeriesBuilder`, so
their files have the same columns computed the same way. Row k holds everything known at
t_k = k dt (docs/architecture.md, "One control step"). CSV values are written with ``repr`` and
read back bit-exact.
"""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_model.kinematics import fk
from dualarm_model.load_reference import LoadReference

PER_JOINT = (
    "q_ref",
    "dq_ref",
    "q",
    "dq",
    "e",
    "de",
    "u",
    "u_pd",
    "u_pi",
    "u_ff",
    "tau_noise",
    "tau_elastic",
)
SCALARS = (
    "F1_N",
    "F2_N",
    "Fs1y_N",
    "Fs2y_N",
    "friction_margin_N",
    "mismatch_x_m",
    "mismatch_y_m",
    "grasped",
    "tip1_x_m",
    "tip1_y_m",
    "tip2_x_m",
    "tip2_y_m",
    "load_x_m",
    "load_y_m",
    "load_ref_x_m",
    "load_ref_y_m",
    "Fs1z_N",
    "Fs2z_N",
    "load_z_m",
)
COLUMNS = ("t_s",) + tuple(f"{p}_{j}" for p in PER_JOINT for j in JOINT_NAMES) + SCALARS
#: Columns of a run with grip-force control (``dualarm-run --grip on``), after :data:`COLUMNS`:
#: the grip torques per joint (added to u), the squeeze F_req the friction cones need, the
#: controller's target F_des, and the squeeze and shear it sensed (N; NaN before the grasp).
GRIP_COLUMNS = tuple(f"u_grip_{j}" for j in JOINT_NAMES) + (
    "squeeze_req_N",
    "squeeze_des_N",
    "squeeze_sensed_N",
    "shear_sensed_N",
)


def joint_columns(prefix: str) -> list[str]:
    """The four column names ``<prefix>_<joint>`` in joint order."""
    return [f"{prefix}_{j}" for j in JOINT_NAMES]


class CsvRowSink:
    """Rows streamed to a time-series CSV as they are assembled (header first, ``repr`` values):
    memory stays flat however long the run. Written to ``<path>.part`` and renamed to ``path`` by
    :meth:`close` (``complete=True``), so an interrupted run leaves no CSV that looks complete."""

    def __init__(self, path: str | Path, columns: Sequence[str] = COLUMNS):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.part = self.path.with_name(self.path.name + ".part")
        self._fh = self.part.open("w", newline="")
        self._w = csv.writer(self._fh)
        self._w.writerow(columns)
        self.rows = 0

    def write(self, row) -> None:
        self._w.writerow([repr(float(x)) for x in row])
        self.rows += 1

    def close(self, complete: bool = True) -> None:
        if self._fh is None:
            return
        self._fh.close()
        self._fh = None
        if complete:
            self.part.replace(self.path)


class TimeSeriesBuilder:
    """Collects rows k = 0..N; :meth:`add_row` derives tips and the load reference from the
    inputs. With a ``sink`` (:class:`CsvRowSink`) each row goes to it at once and nothing is kept
    (:meth:`finish` then returns None). ``grip``: rows also carry :data:`GRIP_COLUMNS`
    (:meth:`add_row`'s ``grip``)."""

    def __init__(
        self,
        robot: RobotParams,
        task: TaskParams,
        sink: CsvRowSink | None = None,
        grip: bool = False,
    ):
        self.robot, self.task = robot, task
        self.grip = grip
        self.columns = COLUMNS + (GRIP_COLUMNS if grip else ())
        self._load_ref = LoadReference(task)
        self._rows: list[list[float]] = []
        self.sink = sink
        self._n = 0

    def add_row(
        self,
        k: int,
        *,
        q,
        dq,
        q_ref,
        dq_ref,
        u,
        u_pd,
        u_pi,
        u_ff,
        noise,
        elastic,
        F1,
        F2,
        Fs1y,
        Fs2y,
        friction_margin,
        mismatch,
        grasped,
        load_pos,
        Fs1z=0.0,
        Fs2z=0.0,
        load_z=0.0,
        grip=None,
    ) -> None:
        """Append row k. Arrays are (4,) in joint order (rad, rad/s, N m); forces N; lengths m
        (``Fs1z``, ``Fs2z``: out-of-plane friction on the load, ``load_z``: its height).
        ``grip``: the :data:`GRIP_COLUMNS` values of the row (8,), required exactly when the
        builder was made with ``grip=True``."""
        if k != self._n:
            raise ValueError(f"row {k} added out of order (expected row {self._n})")
        if (grip is not None) != self.grip:
            raise ValueError(f"row {k}: grip values {'given' if grip is not None else 'missing'}")
        t = k * self.task.dt
        q = np.asarray(q, dtype=float)
        q_ref = np.asarray(q_ref, dtype=float)
        dq = np.asarray(dq, dtype=float)
        dq_ref = np.asarray(dq_ref, dtype=float)
        e = q_ref - q
        de = dq_ref - dq
        tip1 = fk(self.robot, 0, q[0:2])
        tip2 = fk(self.robot, 1, q[2:4])
        lr = self._load_ref.position(t)
        row = [t]
        for arr in (q_ref, dq_ref, q, dq, e, de, u, u_pd, u_pi, u_ff, noise, elastic):
            row.extend(float(x) for x in arr)
        row.extend(
            [
                float(F1),
                float(F2),
                float(Fs1y),
                float(Fs2y),
                float(friction_margin),
                float(mismatch[0]),
                float(mismatch[1]),
                1.0 if grasped else 0.0,
                tip1[0],
                tip1[1],
                tip2[0],
                tip2[1],
                float(load_pos[0]),
                float(load_pos[1]),
                lr[0],
                lr[1],
                float(Fs1z),
                float(Fs2z),
                float(load_z),
            ]
        )
        if grip is not None:
            if len(grip) != len(GRIP_COLUMNS):
                raise ValueError(f"row {k}: {len(grip)} grip values for {len(GRIP_COLUMNS)}")
            row.extend(float(x) for x in grip)
        self._n += 1
        if self.sink is not None:
            self.sink.write(row)
        else:
            self._rows.append(row)

    def __len__(self) -> int:
        return self._n

    def finish(self) -> dict[str, np.ndarray] | None:
        """The series as {column: (n_rows,) array} (None when the rows went to a sink)."""
        if self.sink is not None:
            return None
        cols = self.columns
        data = np.array(self._rows, dtype=float).reshape(len(self._rows), len(cols))
        return {c: data[:, i].copy() for i, c in enumerate(cols)}


def write_csv(series: Mapping[str, np.ndarray], path: str | Path) -> Path:
    """Write ``series`` (the columns of :data:`COLUMNS`, then of :data:`GRIP_COLUMNS`, that it
    has) to ``path``; values round-trip exactly."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = [c for c in COLUMNS + GRIP_COLUMNS if c in series]
    n = len(series[cols[0]])
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i in range(n):
            w.writerow([repr(float(series[c][i])) for c in cols])
    return path


def iter_csv_blocks(path: str | Path, rows: int = 500):
    """(header, iterator of (n, n_columns) float arrays of at most ``rows`` rows) of a time-series
    CSV: the file read a block at a time (flat memory), values exact as written."""
    fh = Path(path).open(newline="")
    header = next(csv.reader([fh.readline()]))

    def blocks():
        with fh:
            while True:
                lines = list(itertools.islice(fh, rows))
                if not lines:
                    return
                yield np.array(
                    [[float(x) for x in row] for row in csv.reader(lines)], dtype=float
                ).reshape(len(lines), len(header))

    return header, blocks()


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a time-series CSV back into {column: array}."""
    with Path(path).open(newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        rows = [[float(x) for x in row] for row in r]
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {c: data[:, i].copy() for i, c in enumerate(header)}


def write_events(events: Iterable[Mapping], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(list(events), indent=1, default=_json_default) + "\n")
    return path


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
