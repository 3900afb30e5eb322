"""Joint, node and topic names: the one place they are spelled out."""

#: Joint order everywhere (the paper's alpha_1..alpha_4).
JOINT_NAMES = ("arm1_joint1", "arm1_joint2", "arm2_joint1", "arm2_joint2")
N_JOINTS = len(JOINT_NAMES)

#: Controller types of the fuzzy controller.
CONTROLLER_TYPES = ("pi_pd", "pd")
#: Plant models of the simulator.
PLANT_MODELS = ("paper", "closed_chain")


def joint_index(joint: str) -> int:
    """Index of ``joint`` in :data:`JOINT_NAMES`; ValueError naming the valid names otherwise."""
    try:
        return JOINT_NAMES.index(joint)
    except ValueError:
        raise ValueError(f"unknown joint {joint!r}; expected one of {', '.join(JOINT_NAMES)}") from None
