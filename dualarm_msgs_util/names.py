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


# --- Node and topic names of the ROS graph (docs/interfaces.md) -----------------------------------

#: Node names (fixed; params-file section names).
PLANT_NODE = "plant"
TRAJECTORY_NODE = "trajectory"
DISTURBANCE_NODE = "disturbance"
COLLECTOR_NODE = "collector"
CONTROLLER_NODES = tuple(f"{j}_controller" for j in JOINT_NAMES)

CLOCK_TOPIC = "/clock"
JOINT_STATES_TOPIC = "/joint_states"
#: A real robot's joint_state_broadcaster, remapped here (``-r /joint_states:=/hardware/joint_states``);
#: the stamp relay republishes its states on /joint_states on the control grid (docs/hardware.md).
HARDWARE_JOINT_STATES_TOPIC = "/hardware/joint_states"
REFERENCE_TOPIC = "/reference/joint_states"
DISTURBANCE_TORQUES_TOPIC = "/disturbance/torques"
DISTURBANCE_COMPONENTS_TOPIC = "/disturbance/components"
INTERACTION_TOPIC = "/plant/interaction"
EVENTS_TOPIC = "/plant/events"
#: Start trigger of the plant (std_msgs/Empty, reliable transient local): sim time starts on it.
START_TOPIC = "/plant/start"
DIAGNOSTICS_TOPIC = "/diagnostics"
EFFORT_COMMANDS_TOPIC = "/effort_controller/commands"


def command_topic(joint: str) -> str:
    """Torque command of ``joint``'s controller (sensor_msgs/JointState)."""
    return f"/fuzzy/{joint}/command"


def terms_topic(joint: str) -> str:
    """The controller's parts u_pd, u_pi, u_ff, e, de (std_msgs/Float64MultiArray)."""
    return f"/fuzzy/{joint}/terms"
