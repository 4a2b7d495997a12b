# State of the pH neutralisation CSTR (method §3.2), one sample.
# header.stamp is the simulated time of the sample; header.frame_id is unused.
std_msgs/Header header

# Concentration of the acid anion [A-] (state x1), mol/L.
float64 acid

# Concentration of the base cation [B+] (state x2), mol/L.
float64 base

# Concentration of the buffer anion [X-] (state x3), mol/L.
float64 buffer

# Measured output pH = -log10 [H+].
float64 ph
