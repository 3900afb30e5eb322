# PI+PD fuzzy joint controllers (paper Sect. 2, Fig. 4, Table 1; values from the Appendix).
# Shared by the four controller nodes arm1_joint1_controller ... arm2_joint2_controller; each one
# overrides what differs in its own section below (at least `joint`). Other nodes ignore these keys.
# Documented in docs/controller.md. Doubles must be written with a decimal point (ROS 2 typing).
#
# The sample time is the task's dt_s (params/scenarios/paper.yaml: 0.0005 s), not repeated here:
# the PI part adds SFdu * Delta u_N once per sample, so its integral gain is SFdu/dt.
/**:
  ros__parameters:
    controller_type: pi_pd      # pi_pd: PI+PD (Eq. 16) | pd: the paper's conventional controller (PD part alone)
    # PD part (Eqs. 17-19): e_N = SF1 e, de_N = SF2 de, u_PD = SFu u_N
    pd_sf_e: 10.0               # SF1 (1/rad)
    pd_sf_de: 1.0               # SF2 (s/rad)
    pd_sf_u_N_m: 1500.0         # SFu (N m)
    # PI part (Eqs. 20-22, 15): e_N = SF3 e, de_N = SF4 de, u_PI(k) = u_PI(k-1) + SFdu Delta u_N
    pi_sf_e: 10.0               # SF3 (1/rad)
    pi_sf_de: 1.0               # SF4 (s/rad)
    pi_sf_du_N_m: 20.0          # SFdu (N m per sample)
    # Gaussian terms on [-1, 1] (Fig. 5; the paper gives no widths): equally spaced centres,
    # neighbours crossing at membership 0.5, sigma = spacing / (2 sqrt(2 ln 2)).
    input_term_centers: [-1.0, -0.5, 0.0, 0.5, 1.0]                      # NB NS Z PS PB (e_N and de_N)
    input_term_sigmas: [0.2123, 0.2123, 0.2123, 0.2123, 0.2123]
    output_term_centers: [-1.0, -0.6666666666666666, -0.3333333333333333, 0.0,
                          0.3333333333333333, 0.6666666666666666, 1.0]    # NB NM NS Z PS PM PB
    output_term_sigmas: [0.1415, 0.1415, 0.1415, 0.1415, 0.1415, 0.1415, 0.1415]
    universe_points: 201        # output universe resolution for the centroid (max error ~1e-4)
    # Saturation of every command, as a URDF joint's <limit effort=...> (N m; 0 = none), with
    # conditional integration of the PI part (anti-windup). An assumption: the paper gives no
    # limit; this one is above every torque of the paper scenario (peak 1156 N m at dt = 1 ms), so
    # its results are unchanged, and far below the 7-12 kN m a runaway PI part reached against a
    # free-running robot. A real robot's URDF effort limit belongs here.
    effort_limit_N_m: 2000.0

arm1_joint1_controller:
  ros__parameters:
    joint: arm1_joint1
arm1_joint2_controller:
  ros__parameters:
    joint: arm1_joint2
arm2_joint1_controller:
  ros__parameters:
    joint: arm2_joint1
arm2_joint2_controller:
  ros__parameters:
    joint: arm2_joint2

# The grip-force controller (dualarm-run --grip on; docs/controller.md, "Grip-force control"):
# regulates the squeeze (F1 + F2)/2 to F_des and the internal shear (Fs1y - Fs2y)/2 to zero with
# internal-force torques J1^T h1 + J2^T h2, h1 = -h2, from the measured tip forces.
grip_controller:
  ros__parameters:
    squeeze_safety_factor: 1.5        # s: F_des = s x the squeeze the friction cones need
    noise_allowance_sigmas: 5.0       # z: F_des also holds against z sigma of the sensed force noise
    noise_time_constant_s: 0.1        # running estimate of that noise (s)
    # Squeeze before the support goes, once both tips feel the load (mean normal force over the
    # window above the threshold); F_des then is the squeeze needed at t_grasp
    pregrasp_squeeze_enabled: true
    pregrasp_contact_N: 2.0
    pregrasp_window_s: 0.005
    pregrasp_ramp_s: 0.005            # F_des rises from 0 over this time (s), not in one step
    # kappa: take kappa x the internal wrench of the joint controllers' commands u_k (rigid
    # closed-chain model) out of the command. 0: off. It assumes a load that cannot turn between
    # the tips; where it can (mujoco), kappa >= 0.9 loses it (docs/results.md)
    command_decoupling_gain: 0.0
    # Fuzzy PI per channel (the paper's PI part, Eq. 15): c(k) = c(k-1) + SFdu F(SFe e, SFde de)
    squeeze_sf_e_per_N: 0.05
    squeeze_sf_de_s_per_N: 0.0
    squeeze_sf_du_N: 12.0
    shear_sf_e_per_N: 0.05
    shear_sf_de_s_per_N: 0.0
    shear_sf_du_N: 24.0
    correction_limit_N: 200.0         # anti-windup of each correction (N)
    # Own terms: flat near zero (noise), steep for large errors (engagement)
    input_term_centers: [-1.0, -0.7, 0.0, 0.7, 1.0]
    output_term_centers: [-1.0, -0.9, -0.1, 0.0, 0.1, 0.9, 1.0]
