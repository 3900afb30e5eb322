# The grasp that the closed_chain plant model simulates, and the grip controller's settings for it.
# dualarm-run, dualarm-sweep and the tools apply this file to every closed_chain run, after the
# node files and before the scenario (dualarm_msgs_util.param_files.default_param_files); a
# --params file still overrides it. Grip control reads it only with --grip on.
#
# The model (Eq. 1, MODEL-NOTES item 2) holds a load that translates only: the tips keep it from
# turning, so the internal shear is a truly internal force. For that grasp the controller takes the
# joint controllers' internal wrench out of its command, as the same rigid closed-chain model
# predicts it (kappa = 1), and its shear PI, left with what the model misses, runs at half the
# default gain: the white noise of the readings it feeds back one sample late grows with the gain
# (docs/results.md, "Command decoupling"; 12 chosen on the 200 random runs of
# docs/sweeps/grip_closed_chain_on.yaml, not on the paper run).
#
# Not for point contacts (the mujoco model, the defaults of controllers.yaml): there the load can
# turn between the tips, the shear is the moment that turns it, and kappa >= 0.9 loses the load.
grip_controller:
  ros__parameters:
    command_decoupling_gain: 1.0
    shear_sf_du_N: 12.0
