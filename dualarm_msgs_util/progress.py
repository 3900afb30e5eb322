"""Progress: the line protocol a graph's protocol node speaks to its launcher, and the one
progress bar every long command draws. No rclpy.

A protocol node (the collector, the hardware monitor, a composed process) writes lines to its
stdout; the launcher reads them (other lines go to the node's log)::

    @@started [<wall s from launch>]   the run is under way (step 0 was taken)
    @@progress <t s>                    sim time (or step time) reached
    @@done <path>                       the result is written at <path>; the run is over
    @@failed <node>: <message>          <node> failed; the launcher stops the graph
"""

from __future__ import annotations

import sys
from typing import NamedTuple

#: Every protocol line starts with this; nothing else a node prints does.
PREFIX = "@@"
STARTED, PROGRESS, DONE, FAILED, EOF = "started", "progress", "done", "failed", "eof"


class Line(NamedTuple):
    """A parsed protocol line: ``kind`` (one of the constants above) and its argument (``t_s``
    for progress, ``path`` for done, ``who`` and ``message`` for failed)."""

    kind: str
    t_s: float | None = None
    path: str | None = None
    who: str | None = None
    message: str | None = None


def started_line(t_s: float | None = None) -> str:
    return f"{PREFIX}{STARTED}" + ("" if t_s is None else f" {t_s:.3f}")


def progress_line(t_s: float) -> str:
    return f"{PREFIX}{PROGRESS} {t_s:.6f}"


def done_line(path) -> str:
    return f"{PREFIX}{DONE} {path}"


def failed_line(who: str, message: str) -> str:
    return f"{PREFIX}{FAILED} {who}: {message}"


def eof_line() -> str:
    """What a reader queues when the protocol node's stdout closes."""
    return f"{PREFIX}{EOF}"


def is_protocol(line: str) -> bool:
    return line.startswith(PREFIX)


def parse(line: str) -> Line | None:
    """The protocol line ``line`` (trailing newline allowed), or None when it is not one."""
    if not line.startswith(PREFIX):
        return None
    kind, _, rest = line[len(PREFIX) :].rstrip("\n").partition(" ")
    if kind == PROGRESS:
        return Line(kind, t_s=float(rest))
    if kind == STARTED:
        return Line(kind, t_s=float(rest) if rest else None)
    if kind == DONE:
        return Line(kind, path=rest)
    if kind == FAILED:
        who, _, msg = rest.partition(": ")
        return Line(kind, who=who, message=msg)
    return Line(kind)


def emit(line: str) -> None:
    """Write the protocol line ``line`` to stdout, flushed at once (the launcher waits on it)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


class Bar:
    """The progress bar of a run (sim seconds) or of a study (runs): a tqdm bar, or nothing when
    disabled. ``update_to`` honours tqdm's ``mininterval`` (``refresh`` would not)."""

    def __init__(
        self,
        total: float,
        desc: str,
        *,
        runs: bool = False,
        enabled: bool = True,
        initial: float = 0,
        time_label: str = "s sim",
        leave: bool = False,
    ):
        self.total = round(total, 6)
        self.failures = 0
        self._bar = None
        if not enabled:
            return
        from tqdm import tqdm

        if runs:
            fmt = (
                "{desc}: {percentage:3.0f}%|{bar}| {n}/{total} runs "
                "[{elapsed}<{remaining}, {rate_fmt}]{postfix}"
            )
            self._bar = tqdm(
                total=total,
                initial=initial,
                desc=desc,
                unit="run",
                mininterval=0.5,
                smoothing=0.05,
                bar_format=fmt,
                leave=True,
            )
            self._bar.set_postfix_str("failures 0")
        else:
            fmt = (
                "{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} "
                + time_label
                + " [{elapsed}<{remaining}]"
            )
            self._bar = tqdm(
                total=self.total, desc=desc, unit="s", leave=leave, mininterval=0.5, bar_format=fmt
            )

    def update_to(self, t_s: float) -> None:
        """Move a run's bar to ``t_s`` (clipped to the total)."""
        if self._bar is not None:
            self._bar.update(round(min(t_s, self.total), 6) - self._bar.n)

    def advance(self, failed: bool = False) -> None:
        """One more run of a study done (``failed``: counted in the bar's postfix)."""
        self.failures += bool(failed)
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix_str(f"failures {self.failures}", refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
