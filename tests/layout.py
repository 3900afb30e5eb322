"""The project's packages, for the tests that read the whole tree (defined once here)."""

from pathlib import Path

#: The repository root.
ROOT = Path(__file__).resolve().parents[1]

#: Our packages, lowest layer first: each may import only packages before it (and never itself
#: through a cycle); tests/ and tools/ sit on top.
PACKAGES = (
    "dualarm_msgs_util",
    "dualarm_model",
    "dualarm_sim",
    "dualarm_trajectory",
    "dualarm_fuzzy_control",
    "dualarm_hardware",
    "dualarm_engine",
    "dualarm_recording",
    "dualarm_reporting",
    "dualarm_studies",
    "dualarm_bringup",
)
