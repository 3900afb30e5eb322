# Scaling factors of the PI+PD controllers of the 1 kHz scenario (params/scenarios/paper_1khz.yaml,
# dt = 1 ms; dualarm-tune-rate's grid found its factors), paper plant, searched with Optuna for RMS
# tracking error plus a torque-chatter penalty:
#   dualarm-sweep docs/sweeps/tune_1khz.yaml --out results/sweeps/tune_1khz \
#       --optimize "rms_error_rad + 1e-6*torque_tv_N_m_per_s" --minimize --trials 80
# The best values land in results/sweeps/tune_1khz/best_params.yaml (a params file for
# dualarm-run --params). The same axes as a random sweep: drop --optimize.
base:
  scenario: paper_1khz
  plant: paper
  controller: pi_pd
samples: 100
seed: 2
axes:
  /**.pd_sf_e: {loguniform: [3.0, 30.0]}
  /**.pd_sf_de: {loguniform: [0.3, 3.0]}
  /**.pd_sf_u_N_m: {loguniform: [500.0, 3000.0]}
  /**.pi_sf_du_N_m: {loguniform: [5.0, 60.0]}
