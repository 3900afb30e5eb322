# Robustness of the grasp with grip-force control on (the grip-force issue's sweep): 200 random
# runs of the 4 s paper scenario on the closed_chain plant, PI+PD, over payload, friction, torque noise,
# the elastic element and the tip wrench sensors' noise; the closed chain's grasp file applies
# (params/grasps/closed_chain.yaml), as in dualarm-run.
#   dualarm-sweep docs/sweeps/grip_closed_chain_on.yaml --out results/sweeps/grip_closed_chain_on
base:
  scenario: paper
  plant: closed_chain
  controller: pi_pd
  grip: on
samples: 200
seed: 14
axes:
  /**.load_mass_kg: {uniform: [0.5, 3.0]}
  /**.friction_coefficient: {uniform: [0.25, 0.6]}
  disturbance.noise_std_N_m: {uniform: [0.0, 5.0]}
  disturbance.noise_seed: {integers: [0, 100000]}
  disturbance.elastic_stiffness_N_per_m: {uniform: [0.0, 2000.0]}
  plant.tip_wrench_noise_std_N: {uniform: [0.0, 1.0]}
  plant.tip_wrench_noise_seed: {integers: [0, 100000]}
