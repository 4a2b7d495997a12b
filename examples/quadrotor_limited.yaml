# The quadrotor of method §3.1 with the limits a real airframe has: roll and pitch within
# ±0.05 rad (soft, over the whole prediction horizon: met exactly whenever that is possible,
# the least violation otherwise) and per-sample input moves within 0.1 N (thrust),
# 0.03 N·m (roll and pitch torques) and 0.01 N·m (yaw torque), hard.
#
#   ./fgmpc run quadrotor --config examples/quadrotor_limited.yaml --record out/quadrotor_limited.mcap
model: { kind: quadrotor }
sample_time: 0.05
prediction_horizon: 20
control_horizon: 3
output_weights: [10, 10, 10, 1, 1, 3]
input_rate_weights: [1, 1, 1, 1]
input_rate_max: [0.1, 0.03, 0.03, 0.01]
output_limits:
  min: [null, null, null, -0.05, -0.05, null]
  max: [null, null, null, 0.05, 0.05, null]
solver: { warm_start: true }
constraint_solver: { iterations: 200 }
