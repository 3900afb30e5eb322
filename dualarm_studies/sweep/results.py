"""``DIR/results.csv`` of a sweep: one row per finished run, appended as runs finish, read back
exactly (floats are written with ``repr``), resumable. No Dask."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .runner import METRIC_COLUMNS

#: Metric columns holding booleans / integers (the rest are floats; empty = none).
BOOL_COLUMNS = ("grasp_held", "load_dropped", "limit_cycle")
INT_COLUMNS = ("slip_events",)
#: Statuses of a finished run (skipped on resume). "lost": its worker died more often than the
#: scheduler retries; it is run again on resume.
FINISHED = ("ok", "error")


def columns(axis_keys: Sequence[str]) -> list[str]:
    return ["run_id", *axis_keys, "status", "error", *METRIC_COLUMNS, "wall_s", "cpu_s"]


def _text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _value(col: str, text: str, kinds: Mapping[str, str]) -> Any:
    if text == "":
        return None if col not in ("run_id", "status", "error") else ""
    if col in BOOL_COLUMNS or kinds.get(col) == "bool":
        return text == "True"
    if col in INT_COLUMNS or kinds.get(col) == "int":
        return int(text)
    if col in ("run_id", "status", "error") or kinds.get(col) == "string":
        return text
    return float(text)


class ResultsStore:
    """Append-only CSV of finished runs. A torn last line (the process was killed while writing)
    is cut off when the store is opened."""

    def __init__(
        self, path: str | Path, cols: Sequence[str], kinds: Mapping[str, str] | None = None
    ):
        self.path = Path(path)
        self.cols = list(cols)
        self.kinds = dict(kinds or {})
        self._repair()

    def _repair(self) -> None:
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._write_all([])
            return
        data = self.path.read_bytes()
        if not data.endswith(b"\n"):
            data = data[: data.rfind(b"\n") + 1]
            with self.path.open("r+b") as fh:
                fh.truncate(len(data))
        header = next(csv.reader(io.StringIO(data.decode().split("\n", 1)[0])), [])
        if header != self.cols:
            raise ValueError(
                f"{self.path}: columns {header} are not this sweep's ({self.cols}); "
                "use another --out"
            )

    def _write_all(self, rows: Iterable[Mapping[str, Any]]) -> None:
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.cols)
            for r in rows:
                w.writerow([_text(r.get(c)) for c in self.cols])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)

    def append(self, row: Mapping[str, Any]) -> None:
        buf = io.StringIO()
        csv.writer(buf).writerow([_text(row.get(c)) for c in self.cols])
        with self.path.open("a", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())

    def rows(self) -> list[dict[str, Any]]:
        """Every row; for a run with several rows (a 'lost' row, then its rerun), the last one."""
        with self.path.open(newline="") as fh:
            r = csv.reader(fh)
            header = next(r)
            by_id: dict[str, dict] = {}
            for rec in r:
                if len(rec) != len(header):
                    continue
                row = {c: _value(c, t, self.kinds) for c, t in zip(header, rec)}
                by_id[row["run_id"]] = row
        return list(by_id.values())

    def finished(self) -> set[str]:
        return {r["run_id"] for r in self.rows() if r["status"] in FINISHED}

    def finalize(self) -> list[dict[str, Any]]:
        """Rewrite the file sorted by run id, one row per run (atomic). Returns the rows."""
        rows = sorted(self.rows(), key=lambda r: r["run_id"])
        self._write_all(rows)
        return rows
