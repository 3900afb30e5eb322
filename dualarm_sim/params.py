"""Parameters of the plant node (section ``plant:`` of ``params/plant.yaml``). No rclpy."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from dualarm_msgs_util.params import ParamSpec, resolve_node_params

PLANT_MODELS = ("paper", "closed_chain")
SLIP_POLICIES = ("warn", "release")

PLANT_SCHEMA = (
    ParamSpec("model", "string", "paper",
              "interaction model while grasped: paper (minimum-grip law from the load reference, arms "
              "integrated separately) or closed_chain (tips rigidly on the load faces, forces from the dynamics)",
              choices=PLANT_MODELS),
    ParamSpec("substeps", "int", 8,
              "fixed RK4 steps per control period dt (torques held over dt); see docs/plant.md for the "
              "step-halving study behind the default", min=1),
    ParamSpec("slip_policy", "string", "warn",
              "what a violated grasp condition (F_i < 0 or Eqs. 12-13) does: warn (event, load stays "
              "attached) or release (the load is let go, the arms continue free)",
              choices=SLIP_POLICIES),
    ParamSpec("slip_tolerance_N", "double", 1e-6,
              "a friction margin below -slip_tolerance_N counts as slip (N); the paper model sits exactly "
              "at the limit by construction, so this only absorbs rounding", min=0.0),
)


@dataclass(frozen=True)
class PlantParams:
    """Plant settings (field names as the parameters; ``slip_tolerance_N`` in N)."""

    model: str = "paper"
    substeps: int = 8
    slip_policy: str = "warn"
    slip_tolerance_N: float = 1e-6

    @property
    def slip_tolerance(self) -> float:
        """Alias of ``slip_tolerance_N`` (N)."""
        return self.slip_tolerance_N

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "PlantParams":
        """From a mapping of parameter names (as in PLANT_SCHEMA) to validated values."""
        return cls(model=str(v["model"]), substeps=int(v["substeps"]), slip_policy=str(v["slip_policy"]),
                   slip_tolerance_N=float(v["slip_tolerance_N"]))

    @classmethod
    def from_files(cls, files: Sequence[str | Path], node: str = "plant",
                   overrides: Mapping[str, Any] | None = None) -> "PlantParams":
        """From ROS 2 parameter files (later wins) and ``overrides``; errors name file, key and value."""
        return cls.from_values(resolve_node_params(files, node, PLANT_SCHEMA, overrides).values)

    @classmethod
    def default(cls) -> "PlantParams":
        return cls.from_values({s.name: s.default for s in PLANT_SCHEMA})
