# The pH reactor of paper Fig. 9 (method §3.2–3.3) with a rate-limited base pump: the six-model
# fuzzy MPC with |qB(k) − qB(k−1)| ≤ 0.02 L/min per sample (Ts = 30 s), hard, over the whole
# control horizon (method §2.4.3). Each valid local model then solves its QP in absolute moves
# with the box and rate rows by the dual active-set method, its Hessian H(λ) factorised online;
# the blended input keeps the bound exactly. The set-point programme's steady-state qB changes
# need at least 6, 3, 6 and 8 samples at this rate, so the loop settles more slowly than the
# box-only one (mpc_core/tests/fuzzy_rate_limits.rs prints the settling times).
#
#   ./fgmpc simulate ph --config examples/ph_rate_limited.yaml
#   ./fgmpc run ph --config examples/ph_rate_limited.yaml --record out/ph_rate_limited.mcap
fuzzy:
  models: 6
  prediction_horizon: 10
  control_horizon: 10
  output_weights: [10]
  rate_weight_scale: 1
  schedule_reference_weight: 0.5
  input_rate_max: [0.02]   # L/min per sample, hard
solver: { iterations: 50, warm_start: false, preconditioner: jacobi }
