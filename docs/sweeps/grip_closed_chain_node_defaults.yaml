# The 200 runs of grip_closed_chain_on.yaml with the grip controller's node defaults instead of the
# closed chain's grasp file (params/grasps/closed_chain.yaml): no command decoupling (kappa = 0)
# and the shear PI's default SFdu, the settings for point contacts (docs/results.md, "Command
# decoupling"): random runs of the 4 s paper scenario on the closed_chain plant, PI+PD, over
# payload, friction, torque noise, the elastic element and the tip wrench sensors' noise.
#   dualarm-sweep docs/sweeps/grip_closed_chain_node_defaults.yaml --out results/sweeps/grip_closed_chain_node_defaults
base:
  scenario: paper
  plant: closed_chain
  controller: pi_pd
  grip: on
  overrides:
    grip_controller.command_decoupling_gain: 0.0
    grip_controller.shear_sf_du_N: 24.0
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
