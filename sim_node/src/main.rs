//! `sim_node`: the plant simulator. `sim_node --ros-args -p plant:=ph -p mode:=paced …`;
//! parameters in [`sim_node::config`].

use anyhow::{Context, Result};
use mpc_ros::args::{DdsEnv, RosArgs};
use mpc_ros::node::{NodeConfig, RosNode};
use sim_node::config::SimConfig;

fn main() -> Result<()> {
    let stop = mpc_ros::signals::install().map_err(anyhow::Error::msg)?;
    let (_rest, ros_args) = RosArgs::parse(std::env::args().skip(1))?;
    let env = DdsEnv::from_env()?;
    // The plant parameter picks the default namespace, so read it under either.
    let probe = NodeConfig::from_command_line("sim_node", "/", &ros_args, &env)?;
    let plant = ros_args
        .parameters(&probe.names.fully_qualified_node())?
        .string("plant")?
        .unwrap_or_else(|| "quadrotor".into());
    let node_config =
        NodeConfig::from_command_line("sim_node", &format!("/{plant}"), &ros_args, &env)?;
    let params = ros_args.parameters(&node_config.names.fully_qualified_node())?;
    let config = SimConfig::from_parameters(&params).context("sim_node parameters")?;
    let mut node = RosNode::new(node_config)?;
    // The rcl_interfaces parameter services; every simulator parameter is read-only.
    let parameters = mpc_ros::params::ParameterServer::start(
        &mut node,
        sim_node::params::declarations(&params, &config),
        Box::new(|_| Err("the simulator's parameters are read-only".into())),
    )?;
    let summary = sim_node::run::run(&mut node, &config, stop)?;
    drop(parameters);
    println!("SIM_SUMMARY {}", serde_json::to_string(&summary)?);
    Ok(())
}
