# Robustness of the grasp over payload, friction, noise and the elastic element (the issue's
# example): 200 random runs of the 4 s paper scenario on the closed-chain plant, PI+PD.
#   dualarm-sweep docs/sweeps/robustness.yaml --out results/sweeps/robustness
base:
  scenario: paper
  plant: closed_chain
  controller: pi_pd
  params: []
  overrides: {}
samples: 200
seed: 1
axes:
  /**.load_mass_kg: {uniform: [0.5, 3.0]}
  /**.friction_coefficient: {uniform: [0.25, 0.6]}
  disturbance.noise_seed: {integers: [0, 100000]}
  disturbance.noise_std_N_m: {uniform: [0.0, 5.0]}
  disturbance.elastic_stiffness_N_per_m: {values: [0.0, 1000.0, 2000.0]}
