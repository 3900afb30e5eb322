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
