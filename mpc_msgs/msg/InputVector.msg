# Input command of a linear plant (plant kind `linear`).
# header.stamp equals the stamp of the state the command was computed from; header.frame_id is
# "plant".
std_msgs/Header header

# Input u, NU values in the model's input units, inside the controller's input box; held
# constant (zero-order hold) until the next command.
float64[] u
