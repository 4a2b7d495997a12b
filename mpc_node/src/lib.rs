//! The ROS 2 MPC controller node and the `fgmpc` tool: reports, closed-loop runs, bags.
#![warn(missing_docs)]

pub mod backend;
pub mod bagcli;
pub mod codegen;
pub mod link_backend;
pub mod node;
pub mod oracle;
pub mod play;
pub mod plot;
pub mod recorder;
pub mod replay;
pub mod report;
pub mod run;
pub mod safety;
pub mod simulate;
