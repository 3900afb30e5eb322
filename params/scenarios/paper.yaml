# The paper's scenario (Section 3): approach until 2 s, transport (Eqs. 29-30) until 4 s.
/**:
  ros__parameters:
    use_sim_time: true
    # 0.5 ms (2 kHz): the largest dt of the sample-time study at which the paper's scaling factors
    # keep abs(u(k+1) - u(k)) <= 60 N m (no sample-rate limit cycle) on every joint, both
    # controllers, both plant models (docs/results.md, "Sample time"). The paper gives no dt; at
    # 1 ms these factors limit-cycle. For a 1 kHz loop use paper_1khz.yaml (retuned factors).
    dt_s: 0.0005
    t_end_s: 4.0
    t_grasp_s: 2.0
    # (0, 9 pi/10, pi, -9 pi/10) rad
    initial_joint_positions_rad: [0.0, 2.827433388230814, 3.141592653589793, -2.827433388230814]
    load_initial_m: [0.3, 0.8]
    load_final_m: [-0.3, 1.2]
    transport_rate_1_s2: 20.0
