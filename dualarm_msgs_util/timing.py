"""Sim time on the control grid. Every component computes t_k = k * dt the same way, so that a
lockstep ROS run and the in-process engine evaluate identical floating-point times."""

from __future__ import annotations


def step_time(k: int, dt: float) -> float:
    """Sim time of control step k (s): exactly ``k * dt``."""
    return k * dt


def stamp_ns(k: int, dt: float) -> int:
    """Message stamp of control step k (ns)."""
    return int(round(k * dt * 1e9))


def step_index(ns: int, dt: float) -> int:
    """Control step k of a stamp in ns (inverse of :func:`stamp_ns`)."""
    return int(round(ns * 1e-9 / dt))
