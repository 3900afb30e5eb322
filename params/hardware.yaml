# The hardware swap (docs/hardware.md): a ros2_control stack replaces plant_node, and the
# disturbance node is not started. The robot's joint_state_broadcaster publishes /joint_states;
# effort_bridge gathers the four controllers' commands into /effort_controller/commands for
# effort_controllers/JointGroupEffortController (named effort_controller).
# Apply after the scenario file, e.g.
#   --params-file params/robot.yaml ... --params-file params/scenarios/paper.yaml --params-file params/hardware.yaml
/**:
  ros__parameters:
    # Real hardware runs on the wall clock: nobody publishes /clock. (A simulated ros2_control
    # stack that publishes /clock, e.g. Gazebo, wants true here.)
    use_sim_time: false

effort_bridge:
  ros__parameters:
    # Our joint names in the order of the effort_controller's `joints` parameter: data[i] of
    # /effort_controller/commands is the command of joints[i]. A permutation of
    # arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2.
    joints: [arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2]
    # When a state's four commands are not all in command_timeout_s after its first one:
    #   wait      - send nothing for that state; the JointGroupEffortController holds its last command
    #   hold_last - send it, the missing joints at the torque they were last sent (0 before the first)
    #   zero      - send it, the missing joints at 0 N m
    missing_command_policy: wait
    command_timeout_s: 0.005   # wall time (s); 5 control periods at dt = 1 ms
