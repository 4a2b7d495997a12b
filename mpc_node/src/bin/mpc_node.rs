//! `mpc_node`: the MPC controller node. `mpc_node --ros-args -p plant:=ph -p use_sim_time:=true`;
//! parameters in [`mpc_node::node`].

use anyhow::{Context, Result};
use mpc_node::node::NodeOptions;
use mpc_ros::args::{DdsEnv, RosArgs};
use mpc_ros::node::{NodeConfig, RosNode};

fn main() -> Result<()> {
    let stop = mpc_ros::signals::install().map_err(anyhow::Error::msg)?;
    let (_rest, ros_args) = RosArgs::parse(std::env::args().skip(1))?;
    let env = DdsEnv::from_env()?;
    // The plant parameter picks the default namespace, so read it before the namespace is known.
    let probe = NodeConfig::from_command_line("mpc_node", "/", &ros_args, &env)?;
    let plant = ros_args
        .parameters(&probe.names.fully_qualified_node())?
        .string("plant")?
        .unwrap_or_else(|| "quadrotor".into());
    let node_config =
        NodeConfig::from_command_line("mpc_node", &format!("/{plant}"), &ros_args, &env)?;
    let params = ros_args.parameters(&node_config.names.fully_qualified_node())?;
    let options = NodeOptions::from_parameters(&params).context("mpc_node parameters")?;
    let mut node = RosNode::new(node_config)?;
    let summary = mpc_node::node::run(&mut node, &options, stop)?;
    println!("MPC_SUMMARY {}", serde_json::to_string(&summary)?);
    Ok(())
}
