# Output reference of a linear plant's controller (plant kind `linear`).
# header.stamp is the simulated time from which it holds; header.frame_id is "plant".
std_msgs/Header header

# The reference of each output y, NY values in the model's output units.
float64[] values
