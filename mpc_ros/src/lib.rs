//! mpc_ros
