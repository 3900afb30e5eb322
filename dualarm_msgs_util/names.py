"""Joint, node and topic names: the one place they are spelled out."""

#: Joint order everywhere (the paper's alpha_1..alpha_4).
JOINT_NAMES = ("arm1_joint1", "arm1_joint2", "arm2_joint1", "arm2_joint2")
N_JOINTS = len(JOINT_NAMES)

#: Controller types of the fuzzy controller.
CONTROLLER_TYPES = ("pi_pd", "pd")
#: Plant models of the simulator.
PLANT_MODELS = ("paper", "closed_chain", "mujoco")
#: Sim timing of the plant node: lockstep (deterministic) or realtime (wall-clock timer).
TIMING_MODES = ("lockstep", "realtime")
#: Suffix of the run name of a run with grip-force control (``dualarm-run --grip``).
GRIP_SUFFIX = "_grip"


def run_name(controller: str, grip: bool = False) -> str:
    """The name of a run in a run directory: the controller type, ``_grip`` with grip control."""
    return controller + (GRIP_SUFFIX if grip else "")


def joint_index(joint: str) -> int:
    """Index of ``joint`` in :data:`JOINT_NAMES`; ValueError naming the valid names otherwise."""
    try:
        return JOINT_NAMES.index(joint)
    except ValueError:
        raise ValueError(
            f"unknown joint {joint!r}; expected one of {', '.join(JOINT_NAMES)}"
        ) from None


# --- Node and topic names of the ROS graph (docs/interfaces.md)
# -----------------------------------

#: Node names (fixed; params-file section names).
PLANT_NODE = "plant"
TRAJECTORY_NODE = "trajectory"
DISTURBANCE_NODE = "disturbance"
COLLECTOR_NODE = "collector"
CONTROLLER_NODES = tuple(f"{j}_controller" for j in JOINT_NAMES)
#: The grip-force controller (``dualarm-run --grip on``).
GRIP_NODE = "grip_controller"

# Topic names are relative, as ROS nodes write them: they resolve against the node's namespace
# (``--ros-args -r __ns:=/cell1`` moves a node, ``dualarm-run --namespace /cell1`` a whole graph).
# /clock and /diagnostics stay global by ROS convention (rclpy's time source and the diagnostic
# aggregator read them there).
CLOCK_TOPIC = "/clock"
JOINT_STATES_TOPIC = "joint_states"
# : A real robot's joint_state_broadcaster, remapped here (``-r
# joint_states:=hardware/joint_states``);
#: the stamp relay republishes its states on /joint_states on the control grid (docs/hardware.md).
HARDWARE_JOINT_STATES_TOPIC = "hardware/joint_states"
REFERENCE_TOPIC = "reference/joint_states"
DISTURBANCE_TORQUES_TOPIC = "disturbance/torques"
DISTURBANCE_COMPONENTS_TOPIC = "disturbance/components"
INTERACTION_TOPIC = "plant/interaction"
EVENTS_TOPIC = "plant/events"
#: Start trigger of the plant (std_msgs/Empty, reliable transient local): sim time starts on it.
START_TOPIC = "plant/start"
DIAGNOSTICS_TOPIC = "/diagnostics"
EFFORT_COMMANDS_TOPIC = "effort_controller/commands"
#: Simulated fingertip force/torque sensors (geometry_msgs/WrenchStamped) of arm 1 and arm 2.
ARM1_TIP_WRENCH_TOPIC = "arm1/tip_wrench"
ARM2_TIP_WRENCH_TOPIC = "arm2/tip_wrench"
TIP_WRENCH_TOPICS = (ARM1_TIP_WRENCH_TOPIC, ARM2_TIP_WRENCH_TOPIC)
#: ``header.frame_id`` of each tip's wrench (docs/interfaces.md, ``arm<i>/tip_wrench``).
TIP_FRAMES = ("arm1_tip", "arm2_tip")
#: The robot as visualization_msgs/MarkerArray in frame ``world`` (plant; Foxglove, RViz).
MARKERS_TOPIC = "visualization/markers"
#: The grip-force controller's internal-force torques (sensor_msgs/JointState effort, N m), which
#: the plant adds to the joint commands when its ``grip_torques_enabled`` is set.
GRIP_TORQUES_TOPIC = "grip/torques"
#: What the grip torques came from (labelled vector, layouts.GRIP_TERMS_FIELDS).
GRIP_TERMS_TOPIC = "grip/terms"
#: The collector's progress (std_msgs/UInt64: the next row it waits for, i.e. rows 0..n-1 are
#: assembled); a lockstep plant with ``collector_window_steps`` stays within that many steps of it.
COLLECTOR_PROGRESS_TOPIC = "collector/progress"
#: Steps a lockstep plant may run ahead of the collector (its ``collector_window_steps``, which
#: dualarm-run sets): half of ``qos.DATA_DEPTH``, so no sample the collector has yet to take is
#: ever overwritten in a writer's history (a 10-minute soak on a loaded machine lost one step's
#: commands when the collector fell more than DATA_DEPTH steps behind; the run failed at the end).
COLLECTOR_WINDOW_STEPS = 500


def command_topic(joint: str) -> str:
    """Torque command of ``joint``'s controller (sensor_msgs/JointState)."""
    return f"fuzzy/{joint}/command"


def terms_topic(joint: str) -> str:
    """The controller's parts u_pd, u_pi, u_ff, e, de (std_msgs/Float64MultiArray)."""
    return f"fuzzy/{joint}/terms"


def check_namespace(namespace: str) -> str:
    """``namespace`` as a ROS namespace (``""`` or ``"/"`` is the root ``"/"``; ``cell1`` is
    ``/cell1``); ValueError naming the value unless its tokens are ROS names
    (``[A-Za-z_][A-Za-z0-9_]*``)."""
    ns = "/" + namespace.strip("/") if namespace else "/"
    for token in ns.strip("/").split("/") if ns != "/" else ():
        if (
            not token
            or not (token[0].isalpha() or token[0] == "_")
            or not all(c.isalnum() or c == "_" for c in token)
            or not token.isascii()
        ):
            raise ValueError(f"namespace {namespace!r}: {token!r} is not a valid ROS name token")
    return ns


def resolve(topic: str, namespace: str = "/") -> str:
    """The fully qualified name of ``topic`` in ``namespace``, as rcl resolves it: an absolute name
    stays as it is, a relative one is put under the namespace (``resolve("joint_states",
    "/cell1")``
    is ``/cell1/joint_states``)."""
    if topic.startswith("/"):
        return topic
    ns = check_namespace(namespace)
    return f"{ns.rstrip('/')}/{topic}"


def namespace_of(topics) -> str:
    """The namespace a graph's fully qualified topic names were resolved in, found from its
    ``joint_states`` topic (the shortest name ending in ``/joint_states`` that is not the
    reference's
    or the hardware's); ``"/"`` when there is none."""
    cands = [
        t
        for t in topics
        if t.endswith("/" + JOINT_STATES_TOPIC)
        and not t.endswith("/" + REFERENCE_TOPIC)
        and not t.endswith("/" + HARDWARE_JOINT_STATES_TOPIC)
    ]
    if not cands:
        return "/"
    return min(cands, key=len)[: -len(JOINT_STATES_TOPIC) - 1] or "/"


def relative_to(topic: str, namespace: str) -> str:
    """``topic`` (fully qualified) as the graph's relative name in ``namespace``; global names
    (/clock, /diagnostics) and names outside the namespace stay as they are."""
    if topic in (CLOCK_TOPIC, DIAGNOSTICS_TOPIC):
        return topic
    prefix = namespace.rstrip("/") + "/"
    return topic[len(prefix) :] if topic.startswith(prefix) else topic
