//! The simulator's parameters (`-p name:=value` / `--params-file`), with defaults and checks.
//!
//! | parameter | default | meaning |
//! |---|---|---|
//! | `plant` | `quadrotor` | `quadrotor`, `ph` or `linear` |
//! | `config` | none | `linear` only, required: the controller YAML whose `model:` block is the plant (as mpc_node's `config`) |
//! | `mode` | `lockstep` | `lockstep` (wait for the command of each step) or `paced` |
//! | `real_time_factor` | 1.0 | paced mode: simulated seconds per wall second |
//! | `sample_time` | 0.05 / 30 / the config's | Ts in s (quadrotor / pH / linear: only the configuration's, at which its model is discretised) |
//! | `duration` | 0 | simulated seconds to run (0: until stopped) |
//! | `lockstep_timeout` | 1.0 | wall seconds to wait for a command before holding the last one |
//! | `startup_timeout` | 30.0 | wall seconds to wait for subscribers and the first command |
//! | `wait_for_subscribers` | 1 | state subscribers (controller, recorder) to wait for |
//! | `start_gate` | `matched` | `matched`: start once they match; `stdin`: then also hold step 0 until a line `start` on standard input (below) |
//! | `initial_state` | method §3.1 scenario / steady state / zero | 12, 3 or NX numbers |
//! | `initial_input` | hover / the flow of `initial_ph` / zero | 4, 1 or NU numbers (ZOH before the first command) |
//! | `initial_ph` | 7.0 | pH: start at the steady state of this pH |
//! | `reference_times` | none | simulated times (s) at which the scenario publishes a reference |
//! | `reference_values` | none | per time: `x, y, z, yaw` (quadrotor), a pH, or NY outputs (linear) |
//! | `input_step_time`, `input_step` | none | actuator offset from that time on |
//! | `output_step_time`, `output_step` | none | measurement offset (NY numbers) |
//! | `output_noise_std`, `state_noise_std`, `noise_seed` | none, none, 0 | Gaussian noise |
//! | `foxglove` | none | `IP:PORT` on loopback: serve the loop live to Foxglove ([`crate::live`]) |
//!
//! A parameter that the configuration would not use is an error rather than ignored:
//! `real_time_factor` without `mode:=paced`, `lockstep_timeout` with it, `initial_ph` for the
//! quadrotor (or with both `initial_state` and `initial_input`), `noise_seed` without noise,
//! `config` for the built-in plants.
//!
//! `start_gate:=stdin` is for an orchestrator that must know its recorder hears the loop before
//! the loop starts (`fgmpc run --keystore`). Under DDS Security, two endpoints match before their
//! keys are exchanged; until then a writer cannot encrypt for the reader, and a best-effort
//! reader (the plant state's, `/clock`'s) loses those samples for good, and so may a volatile
//! one (the recorder's reference, once in a CI run). So the held simulator publishes step 0 (its
//! references first, then `/clock` and the state) every 250 ms and takes no command until
//! `start` arrives; the orchestrator sends it once its recorder has received the state, `/clock`
//! and reference of step 0 and the controller's answer to it. The step then runs as
//! usual (the controller answers the repeated stamp with the same command), and in paced mode
//! the wall clock of the run starts there. End of input before `start` stops the simulator, as
//! does `startup_timeout`.
//!
//! The linear plant ([`mpc_core::sim::LinearPlant`]) is the configuration's model as its
//! design discretises it (zero-order hold at the configuration's `sample_time` for a
//! continuous model), saturated at the configuration's input box.

use anyhow::{bail, Context, Result};
use mpc_core::design::{ControllerConfig, ControllerSpec};
use mpc_core::plant::{quadrotor, PhParams, QuadrotorParams};
use mpc_core::sim::{Disturbances, NoiseSpec, StepDisturbance};
use mpc_ros::args::Parameters;

use mpc_ros::convert::PlantKind;

/// How simulated time advances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Wait for the command of step k (matched by stamp) before integrating to k + 1.
    Lockstep,
    /// Advance at `real_time_factor` simulated seconds per wall second.
    Paced {
        /// Simulated seconds per wall second (> 0).
        real_time_factor: f64,
    },
}

/// One reference change of the scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceChange {
    /// Simulated time from which it holds, s.
    pub time_s: f64,
    /// `x, y, z, yaw` (quadrotor), `[pH]`, or the NY outputs (linear).
    pub value: Vec<f64>,
}

/// Everything the simulator needs.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// The plant.
    pub plant: PlantKind,
    /// The linear plant's configuration (its `model:` block, sample time and input box); `None`
    /// for the built-in plants.
    pub model: Option<Box<ControllerConfig>>,
    /// Time mode.
    pub mode: Mode,
    /// Ts, s.
    pub sample_time: f64,
    /// Simulated run length, s (`None`: until stopped).
    pub duration: Option<f64>,
    /// Wall-time wait for a lockstep command, s.
    pub lockstep_timeout: f64,
    /// Wall-time wait for subscribers and the first command, s.
    pub startup_timeout: f64,
    /// State subscribers to wait for before the first step.
    pub wait_for_subscribers: usize,
    /// `start_gate:=stdin`: hold step 0 until a line `start` on standard input.
    pub start_on_stdin: bool,
    /// Initial plant state.
    pub initial_state: Vec<f64>,
    /// Input held until the first command arrives.
    pub initial_input: Vec<f64>,
    /// Scenario references, in time order.
    pub references: Vec<ReferenceChange>,
    /// Disturbances and noise.
    pub disturbances: Disturbances,
    /// Where to serve the live view (`foxglove:=IP:PORT`), if anywhere.
    pub foxglove: Option<std::net::SocketAddr>,
}

fn array(p: &Parameters, name: &str, len: usize) -> Result<Option<Vec<f64>>> {
    match p.f64_array(name)? {
        Some(v) if v.len() != len => {
            bail!("parameter {name}: expected {len} numbers, got {}", v.len())
        }
        Some(v) if v.iter().any(|x| !x.is_finite()) => bail!("parameter {name}: must be finite"),
        other => Ok(other),
    }
}

fn positive(p: &Parameters, name: &str, default: f64) -> Result<f64> {
    let v = p.f64(name)?.unwrap_or(default);
    if !(v.is_finite() && v > 0.0) {
        bail!("parameter {name}: must be a positive number, got {v}");
    }
    Ok(v)
}

fn step(p: &Parameters, time: &str, name: &str, len: usize) -> Result<Option<StepDisturbance>> {
    match (p.f64(time)?, array(p, name, len)?) {
        (None, None) => Ok(None),
        (t, Some(magnitude)) => Ok(Some(StepDisturbance {
            time_s: t.unwrap_or(0.0),
            magnitude,
        })),
        (Some(_), None) => bail!("parameter {time} given without {name}"),
    }
}

impl SimConfig {
    /// Reads the parameters.
    ///
    /// # Errors
    /// A parameter of the wrong type, length or range (the message names it).
    pub fn from_parameters(p: &Parameters) -> Result<Self> {
        let plant = PlantKind::parse(&p.string("plant")?.unwrap_or_else(|| "quadrotor".into()))
            .map_err(anyhow::Error::msg)
            .context("parameter plant")?;
        let mode = match p.string("mode")?.as_deref().unwrap_or("lockstep") {
            "lockstep" => Mode::Lockstep,
            "paced" => Mode::Paced {
                real_time_factor: positive(p, "real_time_factor", 1.0)?,
            },
            other => bail!("parameter mode: expected lockstep or paced, got {other:?}"),
        };
        // A parameter that the chosen mode or plant would not use is refused, not ignored.
        match mode {
            Mode::Lockstep if p.get("real_time_factor").is_some() => {
                bail!("parameter real_time_factor: only used with mode:=paced (mode is lockstep)")
            }
            Mode::Paced { .. } if p.get("lockstep_timeout").is_some() => {
                bail!("parameter lockstep_timeout: only used with mode:=lockstep (mode is paced)")
            }
            _ => {}
        }
        let model = match (plant, p.string("config")?) {
            (PlantKind::Linear, None) => {
                bail!("parameter config: required with plant:=linear (the controller YAML whose model: block is the plant)")
            }
            (PlantKind::Linear, Some(path)) => Some(Box::new(linear_model(&path)?)),
            (_, Some(_)) => bail!(
                "parameter config: only used with plant:=linear (plant is {})",
                plant.name()
            ),
            (_, None) => None,
        };
        let (nx, nu, ny, ts) = match (plant, &model) {
            (PlantKind::Quadrotor, _) => (
                quadrotor::NX,
                quadrotor::NU,
                quadrotor::NY,
                quadrotor::SAMPLE_TIME_S,
            ),
            (PlantKind::Ph, _) => (3, 1, 1, PhParams::default().sample_time_s),
            (PlantKind::Linear, c) => {
                let c = c
                    .as_ref()
                    .context("parameter config: required with plant:=linear")?;
                let m = c.design().context("parameter config")?.problem.model;
                (m.nx(), m.nu(), m.ny(), c.sample_time)
            }
        };
        let sample_time = positive(p, "sample_time", ts)?;
        if plant == PlantKind::Linear && sample_time != ts {
            bail!(
                "parameter sample_time: the linear plant is discretised at its configuration's \
                 sample_time ({ts} s), got {sample_time}"
            );
        }
        let duration = match p.f64("duration")? {
            None => None,
            Some(0.0) => None,
            Some(d) if d.is_finite() && d > 0.0 => Some(d),
            Some(d) => bail!("parameter duration: must be ≥ 0, got {d}"),
        };
        let (default_state, default_input) = match plant {
            PlantKind::Quadrotor => {
                if p.get("initial_ph").is_some() {
                    bail!("parameter initial_ph: only used with plant:=ph");
                }
                let q = QuadrotorParams::default();
                let s = mpc_core::design::quadrotor::paper_scenario(&q);
                (s.x0.to_vec(), s.u_prev.to_vec())
            }
            PlantKind::Ph => {
                if p.get("initial_ph").is_some()
                    && p.get("initial_state").is_some()
                    && p.get("initial_input").is_some()
                {
                    bail!(
                        "parameter initial_ph: unused when initial_state and initial_input are \
                         both given"
                    );
                }
                let params = PhParams::default();
                let ph = p.f64("initial_ph")?.unwrap_or(7.0);
                let qb = params
                    .base_flow_for_ph(ph)
                    .with_context(|| format!("parameter initial_ph: {ph} is not reachable"))?;
                let x = params
                    .steady_state(qb)
                    .context("parameter initial_ph: no steady state")?;
                (x.to_vec(), vec![qb])
            }
            PlantKind::Linear => {
                if p.get("initial_ph").is_some() {
                    bail!("parameter initial_ph: only used with plant:=ph");
                }
                (vec![0.0; nx], vec![0.0; nu])
            }
        };
        let initial_state = array(p, "initial_state", nx)?.unwrap_or(default_state);
        let initial_input = array(p, "initial_input", nu)?.unwrap_or(default_input);
        let per_reference = match plant {
            PlantKind::Quadrotor => 4,
            PlantKind::Ph => 1,
            PlantKind::Linear => ny,
        };
        let times = p.f64_array("reference_times")?.unwrap_or_default();
        let values = p.f64_array("reference_values")?.unwrap_or_default();
        if values.len() != times.len() * per_reference {
            bail!(
                "parameter reference_values: expected {per_reference} numbers per entry of \
                 reference_times ({} numbers), got {}",
                times.len() * per_reference,
                values.len()
            );
        }
        if times.windows(2).any(|w| w[0] > w[1]) || times.iter().any(|t| !t.is_finite()) {
            bail!("parameter reference_times: must be finite and non-decreasing");
        }
        let references = times
            .iter()
            .zip(values.chunks(per_reference))
            .map(|(t, v)| ReferenceChange {
                time_s: *t,
                value: v.to_vec(),
            })
            .collect();
        if p.get("noise_seed").is_some()
            && p.get("output_noise_std").is_none()
            && p.get("state_noise_std").is_none()
        {
            bail!("parameter noise_seed: unused without output_noise_std or state_noise_std");
        }
        let seed = p.i64("noise_seed")?.unwrap_or(0) as u64;
        let noise = |name: &str, len| -> Result<Option<NoiseSpec>> {
            Ok(array(p, name, len)?.map(|std_dev| NoiseSpec { std_dev, seed }))
        };
        let disturbances = Disturbances {
            input_step: step(p, "input_step_time", "input_step", nu)?,
            output_step: step(p, "output_step_time", "output_step", ny)?,
            output_noise: noise("output_noise_std", ny)?,
            // A different stream for the state noise, so that both can be on at once.
            state_noise: noise("state_noise_std", nx)?.map(|mut n| {
                n.seed = n.seed.wrapping_add(0x5EED);
                n
            }),
        };
        let wait = p.i64("wait_for_subscribers")?.unwrap_or(1);
        if wait < 0 {
            bail!("parameter wait_for_subscribers: must be ≥ 0, got {wait}");
        }
        let start_on_stdin = match p.string("start_gate")?.as_deref() {
            None | Some("matched") => false,
            Some("stdin") => true,
            Some(other) => {
                bail!("parameter start_gate: must be matched or stdin, got {other:?}")
            }
        };
        Ok(Self {
            plant,
            model,
            mode,
            sample_time,
            duration,
            lockstep_timeout: positive(p, "lockstep_timeout", 1.0)?,
            startup_timeout: positive(p, "startup_timeout", 30.0)?,
            wait_for_subscribers: wait as usize,
            start_on_stdin,
            initial_state,
            initial_input,
            references,
            disturbances,
            foxglove: p
                .string("foxglove")?
                .map(|a| mpc_live::parse_address("parameter foxglove", &a))
                .transpose()?,
        })
    }
}

/// The linear configuration in the file at `path` (its `scenario` section, if any, is for
/// `fgmpc run` and ignored here).
fn linear_model(path: &str) -> Result<ControllerConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("parameter config: reading {path}"))?;
    match ControllerSpec::from_yaml(&text, path).context("parameter config")? {
        ControllerSpec::Linear(c) => Ok(c),
        ControllerSpec::PhFuzzy(_) => bail!(
            "parameter config: {path} is a fuzzy pH configuration; plant:=linear needs a \
             configuration with a model: block"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpc_ros::args::RosArgs;

    fn params(args: &[&str]) -> Parameters {
        let mut all = vec!["--ros-args"];
        all.extend_from_slice(args);
        let (_, ros) = RosArgs::parse(all).unwrap();
        ros.parameters("/quadrotor/sim_node").unwrap()
    }

    #[test]
    fn defaults_are_the_paper_scenario_in_lockstep() {
        let c = SimConfig::from_parameters(&params(&[])).unwrap();
        assert_eq!(c.plant, PlantKind::Quadrotor);
        assert_eq!(c.mode, Mode::Lockstep);
        assert_eq!(c.sample_time, 0.05);
        assert_eq!(c.initial_state[quadrotor::Z], 1.2);
        assert_eq!(c.duration, None);
    }

    #[test]
    fn ph_scenario_and_disturbances_parse() {
        let c = SimConfig::from_parameters(&params(&[
            "-p",
            "plant:=ph",
            "-p",
            "mode:=paced",
            "-p",
            "real_time_factor:=100.0",
            "-p",
            "reference_times:=[0.0, 600.0]",
            "-p",
            "reference_values:=[7.0, 4.5]",
            "-p",
            "output_noise_std:=[0.01]",
            "-p",
            "input_step:=[0.01]",
        ]))
        .unwrap();
        assert_eq!(
            c.mode,
            Mode::Paced {
                real_time_factor: 100.0
            }
        );
        assert_eq!(c.sample_time, 30.0);
        assert_eq!(c.references[1].value, vec![4.5]);
        assert_eq!(c.disturbances.input_step.as_ref().unwrap().time_s, 0.0);
        assert!((c.initial_input[0] - 0.369).abs() < 2e-3);
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = SimConfig::from_parameters(&params(&["-p", "initial_state:=[1.0, 2.0]"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("initial_state: expected 12 numbers"), "{e}");
        let e = SimConfig::from_parameters(&params(&["-p", "mode:=fast"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("parameter mode"), "{e}");
        let e = SimConfig::from_parameters(&params(&[
            "-p",
            "reference_times:=[1.0]",
            "-p",
            "reference_values:=[1.0]",
        ]))
        .unwrap_err()
        .to_string();
        assert!(e.contains("4 numbers per entry"), "{e}");
        let e = SimConfig::from_parameters(&params(&["-p", "start_gate:=later"]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("parameter start_gate: must be matched or stdin"),
            "{e}"
        );
        let gate = |args: &[&str]| SimConfig::from_parameters(&params(args)).unwrap();
        assert!(!gate(&[]).start_on_stdin);
        assert!(!gate(&["-p", "start_gate:=matched"]).start_on_stdin);
        assert!(gate(&["-p", "start_gate:=stdin"]).start_on_stdin);
    }

    #[test]
    fn parameters_the_configuration_would_not_use_are_refused() {
        for (args, named) in [
            (&["-p", "real_time_factor:=10.0"][..], "real_time_factor"),
            (
                &["-p", "mode:=paced", "-p", "lockstep_timeout:=5.0"][..],
                "lockstep_timeout",
            ),
            (&["-p", "initial_ph:=6.5"][..], "initial_ph"),
            (
                &[
                    "-p",
                    "plant:=ph",
                    "-p",
                    "initial_ph:=6.5",
                    "-p",
                    "initial_state:=[0.001, 0.001, 0.001]",
                    "-p",
                    "initial_input:=[0.3]",
                ][..],
                "initial_ph",
            ),
            (&["-p", "noise_seed:=3"][..], "noise_seed"),
        ] {
            let e = SimConfig::from_parameters(&params(args))
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("parameter {named}")), "{args:?}: {e}");
        }
        // The same parameters where they are used.
        for args in [
            &["-p", "mode:=paced", "-p", "real_time_factor:=10.0"][..],
            &["-p", "lockstep_timeout:=5.0"][..],
            &["-p", "plant:=ph", "-p", "initial_ph:=6.5"][..],
            &[
                "-p",
                "noise_seed:=3",
                "-p",
                "output_noise_std:=[0.01, 0.01, 0.01, 0.0, 0.0, 0.0]",
            ][..],
        ] {
            SimConfig::from_parameters(&params(args)).unwrap();
        }
    }

    /// A two-state, two-input, one-output continuous model in a YAML file of its own.
    fn linear_file(name: &str, extra: &str) -> String {
        let dir = std::env::temp_dir().join(format!("sim_node_config_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(
            &path,
            format!(
                "model: {{ kind: linear, a: [[0, 1], [-2, -0.5]], b: [[0, 0], [1, 0.5]], \
                 c: [[1, 0]], time: continuous }}\nsample_time: 0.1\nprediction_horizon: 10\n\
                 control_horizon: 2\noutput_weights: [1]\ninput_rate_weights: [0.1, 0.1]\n\
                 input_min: [-1, -1]\ninput_max: [1, 1]\n{extra}"
            ),
        )
        .unwrap();
        path.display().to_string()
    }

    fn linear_params(path: &str, args: &[&str]) -> Parameters {
        let config = format!("config:={path}");
        let mut all = vec!["--ros-args", "-p", "plant:=linear", "-p", &config];
        all.extend_from_slice(args);
        let (_, ros) = RosArgs::parse(all).unwrap();
        ros.parameters("/linear/sim_node").unwrap()
    }

    #[test]
    fn the_linear_plant_reads_its_model_from_the_config() {
        let path = linear_file("ok.yaml", "scenario: { duration: 3 }\n");
        let c = SimConfig::from_parameters(&linear_params(
            &path,
            &[
                "-p",
                "reference_times:=[0.0, 1.0]",
                "-p",
                "reference_values:=[0.5, -0.5]",
                "-p",
                "input_step:=[0.1, 0.0]",
                "-p",
                "state_noise_std:=[0.01, 0.0]",
                "-p",
                "output_step_time:=2.0",
                "-p",
                "output_step:=[0.2]",
                "-p",
                "noise_seed:=7",
            ],
        ))
        .unwrap();
        assert_eq!(c.plant, PlantKind::Linear);
        assert_eq!(c.sample_time, 0.1);
        assert_eq!(
            (c.initial_state.clone(), c.initial_input.clone()),
            (vec![0.0; 2], vec![0.0; 2])
        );
        assert_eq!(c.references[1].value, vec![-0.5]);
        assert_eq!(c.model.as_ref().unwrap().input_rate_weights, vec![0.1, 0.1]);
        assert_eq!(c.disturbances.output_step.as_ref().unwrap().time_s, 2.0);
        let c = SimConfig::from_parameters(&linear_params(
            &path,
            &[
                "-p",
                "initial_state:=[1.0, -1.0]",
                "-p",
                "initial_input:=[0.5, 0.0]",
            ],
        ))
        .unwrap();
        assert_eq!((c.initial_state[0], c.initial_input[0]), (1.0, 0.5));
    }

    #[test]
    fn malformed_linear_parameters_are_named() {
        let path = linear_file("named.yaml", "");
        let bad_model = linear_file("bad.yaml", "").replace("bad.yaml", "bad_model.yaml");
        std::fs::write(
            &bad_model,
            std::fs::read_to_string(&path)
                .unwrap()
                .replace("c: [[1, 0]]", "c: [[1, 0, 0]]"),
        )
        .unwrap();
        let missing = format!("{path}.missing");
        let cases: Vec<(Parameters, &str)> = vec![
            (params(&["-p", "plant:=linear"]), "parameter config: required with plant:=linear"),
            (
                params(&["-p", &format!("config:={path}")]),
                "parameter config: only used with plant:=linear (plant is quadrotor)",
            ),
            (linear_params(&missing, &[]), "parameter config: reading"),
            (linear_params(&bad_model, &[]), "model.c: must have 2 columns"),
            (
                linear_params(&path, &["-p", "initial_state:=[1.0]"]),
                "parameter initial_state: expected 2 numbers, got 1",
            ),
            (
                linear_params(&path, &["-p", "initial_input:=[1.0, 2.0, 3.0]"]),
                "parameter initial_input: expected 2 numbers, got 3",
            ),
            (
                linear_params(&path, &["-p", "initial_state:=[1.0, .nan]"]),
                "parameter initial_state: must be finite",
            ),
            (
                linear_params(&path, &["-p", "sample_time:=0.05"]),
                "parameter sample_time: the linear plant is discretised at its configuration's sample_time (0.1 s)",
            ),
            (
                linear_params(
                    &path,
                    &["-p", "reference_times:=[0.0]", "-p", "reference_values:=[1.0, 2.0]"],
                ),
                "parameter reference_values: expected 1 numbers per entry",
            ),
            (
                linear_params(&path, &["-p", "input_step:=[0.1]"]),
                "parameter input_step: expected 2 numbers, got 1",
            ),
            (
                linear_params(&path, &["-p", "output_noise_std:=[0.1, 0.1]"]),
                "parameter output_noise_std: expected 1 numbers, got 2",
            ),
            (
                linear_params(&path, &["-p", "state_noise_std:=[0.1]"]),
                "parameter state_noise_std: expected 2 numbers, got 1",
            ),
            (
                linear_params(&path, &["-p", "initial_ph:=7.0"]),
                "parameter initial_ph: only used with plant:=ph",
            ),
            (
                linear_params(&path, &["-p", "output_step_time:=1.0"]),
                "parameter output_step_time given without output_step",
            ),
        ];
        for (p, expected) in cases {
            let e = format!("{:#}", SimConfig::from_parameters(&p).unwrap_err());
            assert!(e.contains(expected), "expected {expected:?} in: {e}");
        }
    }
}
