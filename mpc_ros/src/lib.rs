//! The ROS 2 layer shared by `sim_node` and `mpc_node` (SPEC 5).
//!
//! - [`msg`]: Rust mirrors of every message type the nodes use, their ROS/DDS names and `.msg`
//!   texts, the rosbag2 `ros2msg` schema, and CDR bytes (for bags).
//! - [`msgdef`]: a `.msg` parser, used to check the mirrors against their definitions.
//! - [`args`]: ROS 2 command-line conventions (`--ros-args`, remaps, parameters, params files)
//!   and the DDS environment variables.
//! - [`qos`]: the QoS profiles of SPEC 5's table and their rosbag2 YAML form.
//! - [`node`]: a thin wrapper over `ros2-client`: a loopback-restricted context, a node with
//!   rosout and `ros_discovery_info`, typed publishers and subscriptions, `/clock`.
#![warn(missing_docs)]

pub mod args;
pub mod msg;
pub mod msgdef;
pub mod node;
pub mod qos;

pub use ros2_client;
pub use rustdds;
