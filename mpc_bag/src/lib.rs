//! mpc_bag
