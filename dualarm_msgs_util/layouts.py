"""Labels of the ``std_msgs/Float64MultiArray`` vectors of the graph. No rclpy.

A labelled vector has one dimension: ``layout.dim[0].label`` is the comma-separated field list
below, ``layout.dim[0].size`` (and ``stride``) the number of fields, ``data`` the values in that
order. ``stamp_s`` is the sim time t_k = k dt (s) of the state the vector belongs to.
"""

from __future__ import annotations

from .names import JOINT_NAMES

#: /fuzzy/<joint>/terms: the parts of one controller's output at step k.
TERMS_FIELDS = ("stamp_s", "u_pd_N_m", "u_pi_N_m", "u_ff_N_m", "e_rad", "de_rad_s")

#: /disturbance/components: noise and elastic torques per joint (N m) of step k.
DISTURBANCE_FIELDS = (
    ("stamp_s",)
    + tuple(f"noise_{j}_N_m" for j in JOINT_NAMES)
    + tuple(f"elastic_{j}_N_m" for j in JOINT_NAMES)
)

#: /plant/interaction: row k's contact forces at s_k with u_k and d_k (docs/architecture.md).
INTERACTION_FIELDS = (
    "stamp_s",
    "F1_N",
    "F2_N",
    "Fs1y_N",
    "Fs2y_N",
    "friction_margin_N",
    "mismatch_x_m",
    "mismatch_y_m",
    "grasped",
    "load_x_m",
    "load_y_m",
    "Fs1z_N",
    "Fs2z_N",
    "load_z_m",
)

#: /grip/terms: what the grip-force controller's torques of step k came from (N): the squeeze the
#: friction cones need (F_req), its target (F_des), the squeeze and shear it sensed (NaN before the
#: grasp) and the internal force pair it commanded (f, s).
GRIP_TERMS_FIELDS = (
    "stamp_s",
    "squeeze_req_N",
    "squeeze_des_N",
    "squeeze_sensed_N",
    "shear_sensed_N",
    "squeeze_cmd_N",
    "shear_cmd_N",
)

#: /effort_controller/commands: JointGroupEffortController input, joint order (N m).
EFFORT_COMMAND_FIELDS = tuple(JOINT_NAMES)

LAYOUTS = {
    "terms": TERMS_FIELDS,
    "disturbance": DISTURBANCE_FIELDS,
    "interaction": INTERACTION_FIELDS,
    "grip_terms": GRIP_TERMS_FIELDS,
    "effort_commands": EFFORT_COMMAND_FIELDS,
}


def label(fields) -> str:
    """The ``layout.dim[0].label`` of a field list."""
    return ",".join(fields)
