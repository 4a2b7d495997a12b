//! mpc_node library
