# The hardware swap (docs/hardware.md): a ros2_control stack replaces plant_node, and the
# disturbance node is not started. The robot's joint_state_broadcaster is remapped to
# /hardware/joint_states; stamp_relay republishes its states on /joint_states stamped k dt (the
# control grid the controllers and the trajectory expect) and publishes that as /clock.
# effort_bridge gathers the four controllers' commands into /effort_controller/commands for
# effort_controllers/JointGroupEffortController (named effort_controller).
# Apply after the scenario file, e.g.
#   --params-file params/robot.yaml ... --params-file params/scenarios/paper.yaml --params-file params/hardware.yaml
/**:
  ros__parameters:
    # Real hardware runs on the wall clock. Only stamp_relay publishes /clock (step time), and
    # nothing in the graph uses the node clock for matching (everything goes by stamp), so every
    # node stays on wall time; the relay must (see its section). (A simulated ros2_control stack
    # that publishes /clock itself, e.g. Gazebo, without the relay, wants true here.)
    use_sim_time: false
    # A free-running robot does not wait: the controllers and the trajectory read the newest
    # state only (keep-last 1; a state overtaken before it was answered is dropped and counted,
    # never answered late), and the relay forwards only the newest of states that queued up.
    state_policy: latest

effort_bridge:
  ros__parameters:
    # Our joint names in the order of the effort_controller's `joints` parameter: data[i] of
    # /effort_controller/commands is the command of joints[i]. A permutation of
    # arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2.
    joints: [arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2]
    # When a state's four commands are not all in command_timeout_s after its first one:
    #   hold_last - send it, the missing joints at the torque they were last sent (0 before the first)
    #   wait      - send nothing for that state; the JointGroupEffortController holds its last command
    #   zero      - send it, the missing joints at 0 N m
    missing_command_policy: hold_last
    command_timeout_s: 0.002   # wall time (s); 2 robot periods at 1 kHz
    # A joint without a command for watchdog_s gets 0 N m; when no vector at all went out for
    # watchdog_s, the bridge sends the safe command once.
    watchdog_s: 0.05
    # Sent one period after the vector of t_end, at shutdown and by the watchdog: zero = 0 N m on
    # every joint (the JointGroupEffortController would hold the last torque forever).
    safe_command: zero

stamp_relay:
  ros__parameters:
    # The relay is the source of /clock (step time t_k): it runs on the wall clock, whatever the
    # other nodes use. (Set use_sim_time: true for the other nodes if their ROS time, e.g. a bag's
    # log time, should be step time; nothing in the graph matches by the node clock.)
    use_sim_time: false
    # The robot's (joint_state_broadcaster's) names of arm1_joint1, arm1_joint2, arm2_joint1,
    # arm2_joint2, in this order. Incoming states may list them in any order, among other joints.
    joints: [arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2]
    # Nothing is forwarded after the state of t_end (k = round(t_end_s / dt_s)): the trajectory ends there.
    stop_at_t_end: true
    # |incoming period - dt_s| above this counts as off-rate (s); 20 % of dt = 1 ms.
    period_tolerance_s: 0.0002
    # k = 0 is the first state once 4 controllers + trajectory are matched; earlier ones are dropped.
    min_subscribers: 5

fuzzy_controller_manager:
  ros__parameters:
    # The controller manager (dualarm-run --engine hardware, the default controller side): the
    # four controllers (their <joint>_controller sections) and the reference (the trajectory
    # section) in one update loop. data[i] of /effort_controller/commands is joints[i]'s torque:
    # the effort_controller's `joints` parameter, a permutation of our four.
    command_joints: [arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2]
    # The robot's (joint_state_broadcaster's) names of arm1_joint1 .. arm2_joint2, in our order.
    state_joints: [arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2]
    # robot: wall-clock stamps, each accepted state is the next step (the stamp relay's rules)
    state_stamps: robot
    # 50 periods (50 ms at 1 kHz, the bridge's watchdog_s) without a robot state: safe command,
    # inactive, the run fails. (20 was too tight here: beside two CPU-bound processes a 1 kHz
    # stand-in's states once stopped arriving for 20.2 ms.)
    state_timeout_periods: 50
    # 10 rejected robot states in a row (malformed, NaN/inf, a stamp not newer): same.
    max_rejected_states: 10
    # Activation measures the robot's rate over 50 states: refused when it is not 1 / dt_s (10 %).
    rate_check_periods: 50
    rate_tolerance: 0.1
    safe_command: zero
