# A user's own plant: the AFTI-16 aircraft linearised in level flight (Kapasouris, Athans and
# Stein; the "aircraft with unstable poles" example of MATLAB's MPC toolbox). Open-loop unstable
# (a pole at +5.45 rad/s). States: forward speed, attack angle, pitch rate, pitch angle;
# inputs: elevator and flaperon (degrees); outputs: attack and pitch angle (degrees).
#
#   ./fgmpc run linear --config examples/afti16.yaml --record out/afti16.mcap
#
# Weights in these unscaled units: Q_y = I, R_Δu = 0.01·I keep the condensed Hessian well
# conditioned for f32 and make the attack limit active during the pitch manoeuvre.
model:
  kind: linear
  time: continuous
  a:
    - [-0.0151, -60.5651, 0.0, -32.174]
    - [-0.0001, -1.3411, 0.9929, 0.0]
    - [0.00018, 43.2541, -0.86939, 0.0]
    - [0.0, 0.0, 1.0, 0.0]
  b:
    - [-2.516, -13.136]
    - [-0.1689, -0.2514]
    - [-17.251, -1.5766]
    - [0.0, 0.0]
  c:
    - [0.0, 1.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0]
sample_time: 0.05
prediction_horizon: 10
control_horizon: 3
output_weights: [1, 1]
input_rate_weights: [0.01, 0.01]
input_min: [-25, -25]
input_max: [25, 25]
output_limits:
  # attack angle within ±0.5°, soft, over the whole prediction horizon
  min: [-0.5, null]
  max: [0.5, null]
solver: { warm_start: true }
constraint_solver: { iterations: 200 }
# The closed-loop scenario of `fgmpc run` (not part of the controller: a bag stores the
# controller without it, the nodes ignore it; see mpc_core::design::Scenario): from rest, a
# pitch step to 10° with the attack angle held at 0, for 10 s.
scenario:
  duration: 10
  references:
    - { time: 0, value: [0, 10] }
