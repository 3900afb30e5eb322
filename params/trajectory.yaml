# Trajectory generator (dualarm_trajectory, node "trajectory"). See docs/trajectory.md.
trajectory:
  ros__parameters:
    # Approach (0 .. t_grasp): straight line in tip space from the home tips to the load faces.
    approach_profile: quintic                 # quintic (minimum jerk) | septic (also zero jerk at the ends)
    # check() samples [0, t_end] before a run and refuses a task that comes closer than these:
    singularity_margin_min_abs_sin: 0.1       # min |sin(elbow)| (about 5.7 deg from stretched/folded)
    workspace_margin_m: 0.02                  # m from the reach annulus [|L1-L2|, L1+L2]
    check_step_s: 0.001                       # s
    # Grip feed-forward J_i^T h_i, h_1 = (-f, 0) = -h_2, f = factor x min(F1, F2) of the min-grip law.
    grip_feedforward_enabled: true
    grip_safety_factor: 1.0                   # 1.0 reproduces the paper's residual force Mg/(2 mu)
