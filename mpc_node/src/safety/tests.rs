use super::*;
use crate::backend::{BackendOutput, CoreBackend};
use mpc_core::design::{ControllerConfig, SolverConfig};
use mpc_core::plant::QuadrotorParams;
use mpc_ros::convert;

const TS: f64 = 0.05;
const MS50: i64 = 50_000_000;

/// A backend that answers what it is told to, and counts its solves.
struct Scripted {
    answer: Result<Vec<f64>, BackendError>,
    steps: usize,
    restarts: Vec<Vec<f64>>,
}

impl Backend for Scripted {
    fn state_dim(&self) -> usize {
        1
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![0.0], vec![1.0])
    }
    fn reference_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-1.0], vec![1.0])
    }
    fn step(&mut self, _x: &[f64], _y: &[f64], _r: &[f64]) -> Result<BackendOutput, BackendError> {
        self.steps += 1;
        self.answer.clone().map(|input| BackendOutput {
            input,
            status: Status::MaxIterations,
            iterations: 7,
            cost: 1.5,
            suboptimality_bound: 0.1,
            model_weights: vec![1.0],
            constraints: None,
        })
    }
    fn restart(&mut self, input: &[f64]) {
        self.restarts.push(input.to_vec());
    }
}

fn scripted(answer: Result<Vec<f64>, BackendError>) -> Supervisor<Scripted> {
    let b = Scripted {
        answer,
        steps: 0,
        restarts: vec![],
    };
    Supervisor::new(b, TS, 3, &[0.5], &[0.2], &[0.0]).unwrap()
}

fn t(k: i64) -> Time {
    Time::from_nanos(k * MS50)
}

fn good() -> Result<(Vec<f64>, Vec<f64>), StateFault> {
    Ok((vec![0.0], vec![0.0]))
}

#[test]
fn solved_commands_are_clamped_into_the_bounds() {
    let mut s = scripted(Ok(vec![3.0]));
    let d = s.on_state(t(0), 0, good());
    assert_eq!(d.status, SolverStats::STATUS_MAX_ITERATIONS);
    assert_eq!(d.input, vec![1.0]);
    assert_eq!((d.iterations, d.cost), (7, 1.5));
    assert_eq!(d.stats(12.0).header.stamp, t(0));
}

#[test]
fn non_finite_and_invalid_states_hold_the_last_command() {
    let mut s = scripted(Ok(vec![0.7]));
    assert_eq!(s.on_state(t(0), 0, good()).input, vec![0.7]);
    let d = s.on_state(t(1), MS50, Err(StateFault::NonFinite("x".into())));
    assert_eq!(d.status, SolverStats::STATUS_NON_FINITE_INPUT);
    assert_eq!(d.input, vec![0.7]);
    // A held step says it solved nothing, as SolverStats.msg defines it.
    let m = d.stats(0.0);
    assert_eq!(m.iterations, 0);
    assert!(m.cost.is_nan());
    assert_eq!(m.suboptimality_bound, f64::INFINITY);
    assert!(m.model_weights.is_empty());
    assert!(d.reason.unwrap().contains("holding the last command"));
    let d = s.on_state(t(2), 2 * MS50, Err(StateFault::Invalid("q".into())));
    assert_eq!(d.status, SolverStats::STATUS_INVALID_STATE);
    // Still bad after more than 3 periods since the last good state: the safe input.
    let d = s.on_state(t(5), 5 * MS50, Err(StateFault::Invalid("q".into())));
    assert_eq!(d.input, vec![0.5]);
    assert!(d.reason.unwrap().contains("safe input"));
    assert_eq!(s.backend().steps, 1, "bad states never reach the backend");
    // The gap restarts Δx: the backend was restarted before the next good state.
    assert!(!s.backend().restarts.is_empty());
}

#[test]
fn a_quaternion_that_is_not_unit_is_an_invalid_state() {
    let mut m = convert::odometry_from_state(&[0.0; 12], t(0));
    m.pose.pose.orientation.w = 2.0;
    let e = convert::state_from_odometry(&m).unwrap_err();
    assert!(matches!(StateFault::from(&e), StateFault::Invalid(_)));
    m.pose.pose.orientation.w = f64::NAN;
    let e = convert::state_from_odometry(&m).unwrap_err();
    assert!(matches!(StateFault::from(&e), StateFault::NonFinite(_)));
}

#[test]
fn references_outside_the_envelope_are_rejected_and_reported() {
    let mut s = scripted(Ok(vec![0.7]));
    assert!(s.on_reference(Ok(vec![0.5])).is_none());
    let line = s.on_reference(Ok(vec![5.0])).unwrap();
    assert!(line.contains("outside the envelope"), "{line}");
    assert!(s.on_reference(Ok(vec![f64::NAN])).is_some());
    assert!(s.on_reference(Err("data is not finite".into())).is_some());
    assert_eq!(s.reference(), &[0.5]);
    let d = s.on_state(t(0), 0, good());
    assert_eq!(d.status, SolverStats::STATUS_INVALID_REFERENCE);
    assert_eq!(
        d.input,
        vec![0.7],
        "control goes on towards the last good reference"
    );
    assert!(s.on_reference(Ok(vec![-0.5])).is_none());
    assert_eq!(
        s.on_state(t(1), MS50, good()).status,
        SolverStats::STATUS_MAX_ITERATIONS
    );
}

#[test]
fn a_stale_state_commands_the_safe_input_once_per_period() {
    let mut s = scripted(Ok(vec![0.7]));
    assert_eq!(s.on_tick(0), None);
    s.on_state(t(0), 0, good());
    assert_eq!(s.on_tick(3 * MS50), None, "3 periods is not yet stale");
    let d = s.on_tick(3 * MS50 + 1).unwrap();
    assert_eq!(d.status, SolverStats::STATUS_STALE_STATE);
    assert_eq!(d.input, vec![0.5]);
    assert_eq!(s.on_tick(3 * MS50 + 2), None, "reported once per period");
    assert!(s.on_tick(4 * MS50 + 1).is_some());
    // A fresh state ends it.
    assert_eq!(
        s.on_state(t(5), 5 * MS50, good()).status,
        SolverStats::STATUS_MAX_ITERATIONS
    );
    assert_eq!(s.on_tick(6 * MS50), None);
}

#[test]
fn no_state_at_all_is_reported() {
    let mut s = scripted(Ok(vec![0.7]));
    assert_eq!(s.on_tick(0), None);
    let d = s.on_tick(4 * MS50).unwrap();
    assert_eq!(d.status, SolverStats::STATUS_NO_STATE);
    assert_eq!(d.input, vec![0.5]);
}

#[test]
fn time_jumps_restart_the_controller() {
    let mut s = scripted(Ok(vec![0.7]));
    for k in 0..4 {
        s.on_time(k * MS50);
        s.on_state(t(k), k * MS50, good());
    }
    // The state stamp goes back (a simulator restarted without /clock).
    let d = s.on_state(t(1), 4 * MS50, good());
    assert_eq!(d.status, SolverStats::STATUS_TIME_JUMP);
    assert_eq!(d.input, vec![0.5]);
    assert_eq!(s.backend().restarts.last().unwrap(), &vec![0.5]);
    // And the next state is solved afresh.
    assert_eq!(
        s.on_state(t(2), 5 * MS50, good()).status,
        SolverStats::STATUS_MAX_ITERATIONS
    );
    // /clock goes back: reset, reported, and the restarted run's first state is solved.
    let d = s.on_time(0).unwrap();
    assert_eq!(d.status, SolverStats::STATUS_TIME_JUMP);
    assert_eq!(
        s.on_state(t(0), 0, good()).status,
        SolverStats::STATUS_MAX_ITERATIONS
    );
}

#[test]
fn a_repeated_state_gets_the_same_answer_without_a_new_solve() {
    let mut s = scripted(Ok(vec![0.7]));
    let first = s.on_state(t(0), 0, good());
    let again = s.on_state(t(0), 1, good());
    assert!(again.repeat);
    assert_eq!(again.input, first.input);
    assert_eq!(s.backend().steps, 1);
}

#[test]
fn backend_failures_and_nonsense_hold_the_last_command() {
    let mut s = scripted(Err(BackendError("link timeout".into())));
    let d = s.on_state(t(0), 0, good());
    assert_eq!(d.status, SolverStats::STATUS_HOLD);
    assert_eq!(d.input, vec![0.2], "u(−1) clamped");
    assert!(d.reason.unwrap().contains("link timeout"));
    let mut s = scripted(Ok(vec![f64::NAN]));
    let d = s.on_state(t(0), 0, good());
    assert_eq!(d.status, SolverStats::STATUS_HOLD);
    assert!(d.input.iter().all(|v| v.is_finite()));
}

#[test]
fn the_quadrotor_supervisor_never_leaves_the_bounds() {
    // Any sequence of good, bad, stale and jumping inputs: every command inside the box.
    let p = QuadrotorParams::default();
    let config = ControllerConfig::quadrotor(SolverConfig::default());
    let backend = CoreBackend::new(&config, &p.hover_input()).unwrap();
    let mut s = Supervisor::new(
        backend,
        TS,
        3,
        &p.hover_input(),
        &p.hover_input(),
        &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    )
    .unwrap();
    let (lo, hi) = (p.input_lower(), p.input_upper());
    let inside = |d: &Decision| {
        d.input
            .iter()
            .zip(lo.iter().zip(&hi))
            .all(|(u, (l, h))| u.is_finite() && u >= l && u <= h)
    };
    let mut x = mpc_core::design::quadrotor::paper_scenario(&p).x0;
    let mut rng = mpc_core::sim::SplitMix64::new(9);
    let mut k = 0i64;
    for i in 0..400 {
        let r = rng.next_u64();
        for v in x.iter_mut() {
            *v += (rng.next_open01() - 0.5) * 0.4;
        }
        let d = match r % 7 {
            0 => s.on_state(t(k), k * MS50, Err(StateFault::NonFinite("x".into()))),
            1 => s.on_tick(k * MS50 + 4 * MS50).unwrap_or_else(|| {
                s.on_state(
                    t(k),
                    k * MS50,
                    Ok((x.to_vec(), QuadrotorParams::output(&x).to_vec())),
                )
            }),
            2 => {
                let _ = s.on_reference(Ok(vec![100.0, 0.0, 1.0, 0.0, 0.0, 0.0]));
                s.on_state(
                    t(k),
                    k * MS50,
                    Ok((x.to_vec(), QuadrotorParams::output(&x).to_vec())),
                )
            }
            3 if i % 50 == 0 => {
                k = 0;
                s.on_state(
                    t(k),
                    k * MS50,
                    Ok((x.to_vec(), QuadrotorParams::output(&x).to_vec())),
                )
            }
            _ => s.on_state(
                t(k),
                k * MS50,
                Ok((x.to_vec(), QuadrotorParams::output(&x).to_vec())),
            ),
        };
        assert!(inside(&d), "step {i}: {:?}", d.input);
        k += 1;
    }
}
