# The robot and the load (paper, Appendix). Shared by every node: plant, trajectory, disturbance.
# Arrays are in joint order: arm1_joint1, arm1_joint2, arm2_joint1, arm2_joint2.
/**:
  ros__parameters:
    link_mass_kg: [2.0, 2.0, 2.0, 2.0]
    link_inertia_kg_m2: [0.135, 0.135, 0.135, 0.135]
    link_length_m: [0.9, 0.9, 0.9, 0.9]
    link_com_m: [0.36, 0.36, 0.36, 0.36]
    joint_damping_N_m_s_rad: [90.0, 90.0, 90.0, 90.0]
    load_mass_kg: 1.5
    friction_coefficient: 0.4
    load_width_m: 0.15        # d1
    base_distance_m: 0.9      # d2; arm 1 at (+d2/2, 0), arm 2 at (-d2/2, 0)
    gravity_m_s2: 9.81
