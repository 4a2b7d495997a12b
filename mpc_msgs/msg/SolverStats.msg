# Report of one MPC step: what the solver did and why the command is what it is.
# header.stamp equals the stamp of the state the step used.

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
# Time went backwards (simulator restarted); the controller state was reset.
uint8 STATUS_TIME_JUMP=6
# No state received yet; the initial (safe) command is held.
uint8 STATUS_NO_STATE=7
# A safe command is held for another reason (e.g. the controller backend failed); see rosout.
uint8 STATUS_HOLD=8

std_msgs/Header header

# One of the STATUS_* values above.
uint8 status

# Fast gradient method iterations of this step (summed over local models for fuzzy MPC).
uint32 iterations

# Wall-clock time of the solve, microseconds.
float64 solve_time_us

# Full cost J of the applied solution, including the constant term (method §2.3).
float64 cost

# A priori bound on J - J* for the iterations run (method §2.6); infinity if unknown.
float64 suboptimality_bound

# Normalised membership weights of the local models (fuzzy MPC, sum 1); one entry [1] otherwise.
float64[] model_weights
