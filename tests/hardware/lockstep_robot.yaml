# The lockstep stand-in robot (dualarm_hardware/stand_in_robot.py) waits for the command of each
# state, as a simulated ros2_control robot in lockstep does. A vector filled by the bridge's
# hold_last policy after a short timeout would then be integrated instead of the real answer (the
# four answers of one state can arrive milliseconds apart on a loaded machine), so for a robot
# that waits the bridge waits too: a state is only sent complete.
effort_bridge:
  ros__parameters:
    missing_command_policy: wait
    command_timeout_s: 5.0
    # and a step may take longer than the bridge's 50 ms watchdog on a loaded machine: its safe
    # command would be taken as the answer of the step the robot waits on
    watchdog_s: 10.0
