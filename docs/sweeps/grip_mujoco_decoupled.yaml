# The 50 runs of grip_mujoco_on.yaml with the command decoupling at kappa = 0.8 (docs/results.md,
# "Command decoupling": 48 of 50 hold; change the gain to 0.6 for the other row there): random
# runs of the 4 s paper scenario on the mujoco plant, PI+PD, over payload, friction, torque noise,
# the elastic element and the tip wrench sensors' noise.
#   dualarm-sweep docs/sweeps/grip_mujoco_decoupled.yaml --out results/sweeps/grip_mujoco_decoupled
base:
  scenario: paper
  plant: mujoco
  controller: pi_pd
  grip: on
  overrides:
    grip_controller.command_decoupling_gain: 0.8
samples: 50
seed: 14
axes:
  /**.load_mass_kg: {uniform: [0.5, 3.0]}
  /**.friction_coefficient: {uniform: [0.25, 0.6]}
  disturbance.noise_std_N_m: {uniform: [0.0, 5.0]}
  disturbance.noise_seed: {integers: [0, 100000]}
  disturbance.elastic_stiffness_N_per_m: {uniform: [0.0, 2000.0]}
  plant.tip_wrench_noise_std_N: {uniform: [0.0, 1.0]}
  plant.tip_wrench_noise_seed: {integers: [0, 100000]}
