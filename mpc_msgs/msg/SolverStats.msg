# Report of one MPC step: what the solver did and why the command is what it is.
# header.stamp equals the stamp of the state the step used; a hold no state caused
# (STATUS_STALE_STATE, STATUS_NO_STATE, a time jump seen on /clock) carries the node time.

# Values of status. Every status comes with a command inside the input bounds.
# The solver ran and met its stopping test.
uint8 STATUS_CONVERGED=0
# The solver stopped at its iteration limit; the command is feasible, maybe suboptimal.
uint8 STATUS_MAX_ITERATIONS=1
# A state or reference field was NaN or infinite; the last command is held.
uint8 STATUS_NON_FINITE_INPUT=2
# The state is finite but not valid (e.g. a quaternion that is not unit); the last command is held.
uint8 STATUS_INVALID_STATE=3
# No new state for too long (3 sample periods); the last command is held.
uint8 STATUS_STALE_STATE=4
# The reference is outside the safe envelope; it was rejected and the previous one is kept.
uint8 STATUS_INVALID_REFERENCE=5
# Time went backwards (simulator restarted); the controller state was reset (seen on /clock:
# reported alone, the next command answers the restarted simulator's first state).
uint8 STATUS_TIME_JUMP=6
# No state received yet; the initial (safe) command is held.
uint8 STATUS_NO_STATE=7
# A safe command is held for another reason (e.g. the controller backend failed); see rosout.
uint8 STATUS_HOLD=8

std_msgs/Header header

# One of the STATUS_* values above. A solved step (CONVERGED, MAX_ITERATIONS, or
# INVALID_REFERENCE: solved towards the previous reference) applies the solver's command; every
# other status is a held step: no solver ran, and the fields below say so (iterations 0, cost
# NaN, suboptimality_bound infinity, model_weights empty).
uint8 status

# Fast gradient method iterations of this step (summed over local models for fuzzy MPC);
# at least 1 on a solved step, 0 on a held step.
uint32 iterations

# Wall-clock time of the solve, microseconds (0 when the node is told not to report it).
float64 solve_time_us

# Full cost J of the applied solution, including the constant term (method §2.3): J of the
# planned move sequence U whose first move is the command, under the controller's prediction.
# For fuzzy MPC, U is the blended plan sum_j w_j U_j of the local solutions and
# J = sum_j w_j J_j(U), the validity-weighted full costs of the local QPs (each with the move
# weight it was solved with). Finite and >= 0 on a solved step, in the controller's precision
# (a board computing in f32: to about 1e-7 of J(U = 0)), unless the producer cannot evaluate
# it (the fuzzy law on the board over the link reports no plan): then NaN.
# NaN on a held step (no solution is applied).
float64 cost

# A priori bound on J - J* for the iterations run (method §2.6); 0 when the exact finish
# proved optimality; infinity if unknown (fuzzy MPC, whose blend minimises no single QP, and
# held steps). Never NaN.
float64 suboptimality_bound

# Normalised membership weights of the local models (fuzzy MPC: one per model, each in [0, 1],
# sum 1); one entry [1] otherwise. Empty on a held step (no model made the command).
float64[] model_weights
