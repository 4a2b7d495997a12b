//! The simulator's ROS 2 parameters as the `rcl_interfaces` services show them
//! ([`mpc_ros::params`]): the parameters of [`crate::config`], each with the value in use (the
//! given one, or the default the configuration chose; unset when a parameter has no default and
//! was not given), all read-only: the plant, its timing, initial condition, scenario and
//! disturbances are fixed when the simulation starts.

use mpc_ros::args::Parameters;
use mpc_ros::params::{from_arg, Declaration, Kind, ParameterTable, Range};
use mpc_ros::ros2_client::parameters::ParameterValue;

use crate::config::{Mode, SimConfig};

const WHY: &str = "the simulation's plant, timing, scenario and disturbances are fixed at start";

/// Every simulator parameter with its value: `given` as on the command line, `config` what it
/// made of them.
pub fn declarations(given: &Parameters, config: &SimConfig) -> ParameterTable {
    let mut t = ParameterTable::new();
    let doubles = |v: &[f64]| ParameterValue::DoubleArray(v.to_vec());
    let (rtf, paced) = match config.mode {
        Mode::Lockstep => (ParameterValue::NotSet, false),
        Mode::Paced { real_time_factor } => (ParameterValue::Double(real_time_factor), true),
    };
    let positive = Range::Double {
        from: 0.0,
        to: f64::INFINITY,
    };
    let table: Vec<(&str, Kind, &str, Range, Option<ParameterValue>)> = vec![
        (
            "plant",
            Kind::String,
            "quadrotor, ph or linear",
            Range::None,
            Some(ParameterValue::String(config.plant.name().into())),
        ),
        (
            "config",
            Kind::String,
            "linear plant: the controller YAML whose model: block is the plant",
            Range::None,
            None,
        ),
        (
            "mode",
            Kind::String,
            "lockstep (wait for each command) or paced (against the wall clock)",
            Range::None,
            Some(ParameterValue::String(
                if paced { "paced" } else { "lockstep" }.into(),
            )),
        ),
        (
            "real_time_factor",
            Kind::Double,
            "paced mode: simulated seconds per wall second",
            positive,
            Some(rtf),
        ),
        (
            "sample_time",
            Kind::Double,
            "Ts, s",
            positive,
            Some(ParameterValue::Double(config.sample_time)),
        ),
        (
            "duration",
            Kind::Double,
            "simulated seconds to run (0: until stopped)",
            positive,
            Some(ParameterValue::Double(config.duration.unwrap_or(0.0))),
        ),
        (
            "lockstep_timeout",
            Kind::Double,
            "wall seconds to wait for a command before holding the last one",
            positive,
            Some(if paced {
                ParameterValue::NotSet
            } else {
                ParameterValue::Double(config.lockstep_timeout)
            }),
        ),
        (
            "startup_timeout",
            Kind::Double,
            "wall seconds to wait for subscribers and the first command",
            positive,
            Some(ParameterValue::Double(config.startup_timeout)),
        ),
        (
            "wait_for_subscribers",
            Kind::Integer,
            "state subscribers to wait for before the first step",
            Range::Integer {
                from: 0,
                to: i64::MAX,
                step: 0,
            },
            Some(ParameterValue::Integer(config.wait_for_subscribers as i64)),
        ),
        (
            "start_gate",
            Kind::String,
            "matched (start once the subscribers match) or stdin (then hold step 0 until a line \
             start on standard input)",
            Range::None,
            Some(ParameterValue::String(
                if config.start_on_stdin {
                    "stdin"
                } else {
                    "matched"
                }
                .into(),
            )),
        ),
        (
            "initial_state",
            Kind::DoubleArray,
            "the plant's initial state",
            Range::None,
            Some(doubles(&config.initial_state)),
        ),
        (
            "initial_input",
            Kind::DoubleArray,
            "the input held until the first command",
            Range::None,
            Some(doubles(&config.initial_input)),
        ),
        (
            "initial_ph",
            Kind::Double,
            "pH plant: start at the steady state of this pH",
            Range::Double {
                from: 0.0,
                to: 14.0,
            },
            None,
        ),
        (
            "reference_times",
            Kind::DoubleArray,
            "simulated times (s) at which the scenario publishes a reference",
            Range::None,
            None,
        ),
        (
            "reference_values",
            Kind::DoubleArray,
            "per time: x, y, z, yaw (quadrotor), a pH, or NY outputs (linear)",
            Range::None,
            None,
        ),
        (
            "input_step_time",
            Kind::Double,
            "time of the actuator offset, s",
            Range::None,
            None,
        ),
        (
            "input_step",
            Kind::DoubleArray,
            "actuator offset, one per input",
            Range::None,
            None,
        ),
        (
            "output_step_time",
            Kind::Double,
            "time of the measurement offset, s",
            Range::None,
            None,
        ),
        (
            "output_step",
            Kind::DoubleArray,
            "measurement offset, one per output",
            Range::None,
            None,
        ),
        (
            "output_noise_std",
            Kind::DoubleArray,
            "Gaussian measurement noise, standard deviation per output",
            Range::None,
            None,
        ),
        (
            "state_noise_std",
            Kind::DoubleArray,
            "Gaussian process noise, standard deviation per state",
            Range::None,
            None,
        ),
        (
            "noise_seed",
            Kind::Integer,
            "seed of the noise generator",
            Range::None,
            None,
        ),
        (
            "foxglove",
            Kind::String,
            "IP:PORT on loopback where the live view is served to Foxglove (unset: off)",
            Range::None,
            None,
        ),
        (
            "use_sim_time",
            Kind::Bool,
            "the simulator is the source of /clock; its time is simulated time",
            Range::None,
            Some(ParameterValue::Boolean(false)),
        ),
    ];
    for (name, kind, description, range, effective) in table {
        let d = Declaration::new(name, kind, description)
            .read_only(WHY)
            .range(range);
        // The given value in the declared type (a number list given as integers is a double
        // list), else what the configuration made of it.
        let value = match given.get(name) {
            Some(v) => d.coerce(&from_arg(v)).unwrap_or_else(|_| from_arg(v)),
            None => effective.unwrap_or(ParameterValue::NotSet),
        };
        t.declare(d, value);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpc_ros::args::RosArgs;

    #[test]
    fn every_parameter_is_declared_read_only_with_its_value() {
        let (_, ros) = RosArgs::parse([
            "--ros-args",
            "-p",
            "plant:=ph",
            "-p",
            "initial_ph:=6",
            "-p",
            "mode:=paced",
            "-p",
            "real_time_factor:=100",
        ])
        .unwrap();
        let p = ros.parameters("/ph/sim_node").unwrap();
        let c = SimConfig::from_parameters(&p).unwrap();
        let t = declarations(&p, &c);
        assert_eq!(t.get("initial_ph"), Some(&ParameterValue::Double(6.0)));
        assert_eq!(
            t.get("real_time_factor"),
            Some(&ParameterValue::Double(100.0))
        );
        assert_eq!(t.get("sample_time"), Some(&ParameterValue::Double(30.0)));
        assert_eq!(t.get("lockstep_timeout"), Some(&ParameterValue::NotSet));
        assert_eq!(t.get("noise_seed"), Some(&ParameterValue::NotSet));
        for name in t.names() {
            assert!(t.declaration(&name).unwrap().read_only.is_some(), "{name}");
        }
        let e = t
            .check("duration", &ParameterValue::Double(5.0))
            .unwrap_err();
        assert!(e.starts_with("parameter 'duration' is read-only"), "{e}");
    }
}
