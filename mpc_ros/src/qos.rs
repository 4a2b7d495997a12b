//! ROS 2 command-line conventions.
