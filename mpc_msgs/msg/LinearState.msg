# State and output of a linear plant (plant kind `linear`: the `model:` block of the controller
# configuration, x(k+1) = A x(k) + B u(k), y(k) = C x(k)), one sample.
# header.stamp is the simulated time of the sample; header.frame_id is "plant".
std_msgs/Header header

# Plant state x, NX values in the model's state coordinates and units (with the simulator's
# state noise, if any).
float64[] x

# Measured output y = C x, NY values in the model's output units (with the simulator's output
# step and noise, if any).
float64[] y
