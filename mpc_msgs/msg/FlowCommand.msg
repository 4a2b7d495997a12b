# Base flow command for the pH neutralisation CSTR (method §3.2).
# header.stamp equals the stamp of the state the command was computed from.
std_msgs/Header header

# Base flow qB, L/min; held constant (zero-order hold) until the next command.
float64 base_flow
