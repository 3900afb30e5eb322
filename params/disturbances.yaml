# Disturbances (dualarm_sim, node "disturbance"), paper Section 3 / Fig. 7. See docs/trajectory.md.
disturbance:
  ros__parameters:
    # Gaussian torque noise on every joint, one sample per control step: default_rng([seed, k]).
    noise_enabled: true
    noise_std_N_m: 2.0            # the paper gives no size; "a few N m"
    noise_seed: 0
    # Elastic element of Eq. 7 catching link 1 of arm 1 (torque on arm1_joint1 only).
    elastic_enabled: true
    elastic_stiffness_N_per_m: 1000.0   # k, paper Appendix
    elastic_onset_s: 2.2                # Eq. 7
    elastic_attachment_m: 0.45          # c along link 1 from joint 1; L1/2 (not given by the paper)
    elastic_anchor_m: [1.35, 0.0]       # world (x, y); (d3, 0), d3 from the Appendix (used by no equation)
    elastic_tension_only: true          # natural length = distance at onset; pulls only
