//! The ROS 2 MPC controller node and the `fgmpc` tool: reports, closed-loop runs, bags.
#![warn(missing_docs)]

pub mod backend;
pub mod node;
pub mod oracle;
pub mod report;
pub mod run;
pub mod safety;
