# Report of the constrained QP of one MPC step: input-rate bounds and soft output limits
# beyond the input box (method §2.4.3). Published on mpc/constraints, next to mpc/stats, only by
# a controller configured with input_rate_max or output_limits; one per SolverStats.
# header.stamp equals the stamp of the SolverStats of the same step.
# The fuzzy pH MPC with input-rate bounds solves one constrained QP per valid local model: then
# qp_status is the worst of their statuses, iterations their sum, cost the validity-weighted sum
# of their costs, hard_violation that of the blended plan sum_j w_j U_j (first move as applied),
# active the largest working set; soft_violation, saturated and relaxed_moves are 0.

# Values of qp_status.
# The KKT conditions hold to the tolerance: the optimum of the slack formulation.
uint8 QP_CONVERGED=0
# The active-set iteration cap was reached; the command still meets the hard bounds.
uint8 QP_ITERATION_LIMIT=1
# The hard rows have no common point; the command still meets the hard bounds of the first move.
uint8 QP_INFEASIBLE=2
# The QP data was refused (wrong lengths, non-finite values); nothing was solved.
uint8 QP_INVALID_INPUT=3
# No constrained QP ran this step (a held step: the SolverStats status says why); every
# field below is then 0, the cost NaN.
uint8 QP_NOT_SOLVED=255

std_msgs/Header header

# One of the QP_* values above.
uint8 qp_status

# Active-set iterations of the constrained solve.
uint32 iterations

# 1/2 z'Hz + f'z + sum rho * s of the returned plan (s: the soft rows' violations), without the
# constant term of method §2.3; NaN when not solved.
float64 cost

# Largest violation of a soft row (an output limit), in the output's units; 0 when all hold.
float64 soft_violation

# Largest violation of a hard row (input box, rate bound) by the plan, in the input's units; 0
# when all hold (the applied first move always meets its hard bounds).
float64 hard_violation

# Rows in the final working set (active at their bound).
uint16 active

# Soft rows whose multiplier sits at its cap rho (violated, or exactly at the limit).
uint16 saturated

# Moves, counted from the first, whose box was widened because it was out of reach at the
# maximal rate (0 normally).
uint32 relaxed_moves
