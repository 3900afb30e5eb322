# For a grasp that cannot let the load turn between the tips (the closed_chain model, Eq. 1): the
# grip controller also takes out the internal wrench of the joint controllers' commands, as the
# rigid closed-chain model predicts it (docs/results.md, "Command decoupling"). Not for point
# contacts (mujoco): there the joint loops' shear holds the load's turn back, and it is lost.
#   dualarm-run --plant closed_chain --grip on --params params/grip_rigid_grasp.yaml
grip_controller:
  ros__parameters:
    command_decoupling_gain: 1.0
