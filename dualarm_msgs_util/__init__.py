"""dualarm_msgs_util: Names, parameter schemas and loading, robot and task parameters, sim timing
(no rclpy here; the ROS adapters are the modules qos, conversions, ros_params, runtime, dds).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .names import (
    JOINT_NAMES,
    CONTROLLER_NODES,
    CONTROLLER_TYPES,
    PLANT_MODELS,
    TIMING_MODES,
    resolve,
)
from .params import (
    ParamDocument,
    ParamError,
    ParamSpec,
    check_files,
    load_documents,
    resolve_node_params,
)
from .robot import ROBOT_SCHEMA, TASK_SCHEMA, RobotParams, TaskParams
from .param_files import default_param_files, grasp_param_file, params_dir
from .timing import stamp_ns, step_time

__all__ = [
    "JOINT_NAMES",
    "CONTROLLER_NODES",
    "CONTROLLER_TYPES",
    "PLANT_MODELS",
    "TIMING_MODES",
    "resolve",
    "ParamDocument",
    "ParamError",
    "ParamSpec",
    "check_files",
    "load_documents",
    "resolve_node_params",
    "ROBOT_SCHEMA",
    "TASK_SCHEMA",
    "RobotParams",
    "TaskParams",
    "default_param_files",
    "grasp_param_file",
    "params_dir",
    "stamp_ns",
    "step_time",
]
