//! The ROS 2 MPC controller node and the `fgmpc` tool: reports, closed-loop runs, bags.
#![warn(missing_docs)]

pub mod backend;
pub mod codegen;
pub mod link_backend;
pub mod node;
pub mod oracle;
pub mod plot;
pub mod report;
pub mod run;
pub mod safety;
pub mod simulate;
