//! The ROS 2 MPC controller node: it subscribes to the plant's state, reference and `/clock`,
//! checks every measurement ([`safety`]), steps the controller through a [`backend`] (in this
//! process, or the board over its link, [`link`]) and publishes the command and the
//! solver's figures (method §5). It links neither the simulator, nor plotting, nor the bag
//! reader: the `fgmpc` tool does those.
#![warn(missing_docs)]

pub mod backend;
pub mod link;
pub mod node;
pub mod params;
pub mod safety;
