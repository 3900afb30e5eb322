# The plant node: interaction model, integration and the grasp check (docs/plant.md).
plant:
  ros__parameters:
    # paper: while grasped the tip forces follow the minimum-grip law of the load's reference
    #   acceleration and the two arms are integrated separately (the paper's equations);
    # closed_chain: the tips are rigidly on the load faces and the forces come out of the dynamics.
    model: paper
    # RK4 steps per control period (torques held over dt). Step-halving study (docs/plant.md), PD-driven
    # closed loop over 0-4 s, both models: going from 8 to 16 substeps changes q by <= 2.3e-11 rad and
    # dq by <= 4.8e-10 rad/s anywhere in the run (4 -> 8: 3.8e-10 rad, 7.9e-9 rad/s), the state at
    # t = 4 s by ~1e-14. 8 is the smallest count with a >10x margin to the 1e-8 criterion over the
    # whole run; it costs about 0.1 ms per control step.
    substeps: 8
    # warn: a violated grasp (F_i < 0 or Eqs. 12-13) gives a "slip" event and the load stays attached;
    # release: the load is let go (it falls out of the plane), the arms continue free.
    slip_policy: warn
    # A friction margin below -slip_tolerance_N counts as slip (N). The paper model sits exactly at the
    # limit (margin 0) by construction; this absorbs rounding only.
    slip_tolerance_N: 1.0e-06
    # --- the mujoco model (MuJoCo soft contacts hold the load after t_grasp; docs/plant.md) ---------
    # Physics timestep (s): must divide dt_s; 8 steps per 1 ms control period.
    mujoco_timestep_s: 0.000125
    # Joint damping integrated implicitly; the elliptic cone is Coulomb's |F_t| <= mu F_n.
    mujoco_integrator: implicitfast
    mujoco_cone: elliptic
    # 4: soft-finger contact (sliding + torsional friction). With point contacts (3) the load spins
    # freely about the line through the two contacts (measured: half a turn during transport).
    mujoco_condim: 4
    mujoco_torsional_friction_m: 0.005
    # Stiffer friction and the no-slip post-solver: a held load creeps 12 nm in 1 s (4.5 um without
    # noslip, 45 um also with impratio 1; docs/plant.md).
    mujoco_impratio: 10.0
    mujoco_noslip_iterations: 20
    mujoco_solver_iterations: 100
    mujoco_solver_tolerance: 1.0e-10
    # Contact (and support weld) stiffness: time constant 2 timesteps, critically damped; MuJoCo's
    # default impedance 0.9-0.95 (0.99 made the contacts flicker: docs/plant.md). The tips stay
    # within micrometres of the faces.
    mujoco_solref: [0.00025, 1.0]
    mujoco_solimp: [0.9, 0.95, 0.001, 0.5, 2.0]
    mujoco_weld_solref: [0.00025, 1.0]
    # Geometry: fingertip spheres centred on the tip points; the load box is load_width_m - 2 r wide.
    mujoco_fingertip_radius_m: 0.005
    mujoco_load_depth_m: 0.1
    mujoco_load_height_m: 0.1
    # Events: slip above this tangential speed at a contact (m/s); drop below this fall (m) or after
    # this long without any contact force (s).
    mujoco_slip_speed_m_s: 0.001
    mujoco_drop_height_m: 0.01
    mujoco_contact_loss_s: 0.02
    # --- simulated tip force/torque sensors (arm1/tip_wrench, arm2/tip_wrench; every model) ---------
    # Gaussian noise per component (N, N m), drawn from default_rng([seed, k]); 0 = exact (default).
    tip_wrench_noise_std_N: 0.0
    tip_wrench_noise_std_N_m: 0.0
    tip_wrench_noise_seed: 0
