# The paper's task (paper.yaml) at dt = 1 ms, with the scaling factors
# retuned for that rate and a robot that applies each command 1 update
# late, as a ros2_control robot does, by a grid search (docs/results.md,
# "Tuning for one update of delay").
# Written by:
#   dualarm-tune-rate --dt 0.001 --delay-updates 1 --also-delay-updates 0 2 --sf-de 0.025 0.05 0.1 --sf-u 3000 4500 6000 --sf-du 80 160 240 320 --out results/tune-1khz-robot --write params/scenarios/paper_1khz_robot.yaml
/**:
  ros__parameters:
    use_sim_time: true
    dt_s: 0.001
    t_end_s: 4.0
    t_grasp_s: 2.0
    initial_joint_positions_rad: [0.0, 2.827433388230814, 3.141592653589793, -2.827433388230814]
    load_initial_m: [0.3, 0.8]
    load_final_m: [-0.3, 1.2]
    transport_rate_1_s2: 20.0
    # Controllers (params/controllers.yaml keys; SF3 = SF1, SF4 = SF2 as in the paper):
    pd_sf_e: 10.0
    pi_sf_e: 10.0
    pd_sf_de: 0.05
    pi_sf_de: 0.05
    pd_sf_u_N_m: 4500.0
    pi_sf_du_N_m: 320.0
