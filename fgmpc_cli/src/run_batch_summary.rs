//! The summary of `fgmpc run` as it was computed before it streamed (every state and command
//! kept until the end), for the test that the streaming summary prints the same text on the
//! golden bags (run.rs, `the_streaming_summary_prints_what_the_batch_one_did`).

use std::collections::BTreeMap;

use super::{Limits, RunOptions, RunReport, TimeMode};
use mpc_core::plant::{quadrotor, PhParams, QuadrotorParams};
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::latency::LatencyStats;
use mpc_ros::msg::{
    from_cdr, ConstraintStats, Float64, FlowCommand, InputVector, LinearState, Odometry, PhState,
    PoseStamped, ReferenceVector, SolverStats, WrenchStamped,
};

/// Decoded copies of the recorded messages, for the summary: state by stamp, command by stamp,
/// solver status counts, references (time, value) in arrival order; a linear plant's outputs by
/// stamp; the constraint reports (status counts, largest soft violation, most iterations).
#[derive(Default)]
pub(super) struct Analysis {
    states: BTreeMap<i64, Vec<f64>>,
    commands: BTreeMap<i64, Vec<f64>>,
    statuses: BTreeMap<u8, u64>,
    references: Vec<(i64, Vec<f64>)>,
    outputs: BTreeMap<i64, Vec<f64>>,
    qp_statuses: BTreeMap<u8, u64>,
    qp_soft_violation: f64,
    qp_iterations: u32,
}

impl Analysis {
    /// Takes one stored message (the first of its stamp on its topic) of `plant`'s loop.
    pub(super) fn observe(&mut self, plant: PlantKind, topic: &str, t: i64, cdr: &[u8]) {
        let Some(name) = topic
            .strip_prefix('/')
            .and_then(|s| s.strip_prefix(plant.name()))
        else {
            return;
        };
        match (plant, name) {
            (_, "/mpc/stats") => {
                if let Ok(m) = from_cdr::<SolverStats>(cdr) {
                    *self.statuses.entry(m.status).or_default() += 1;
                }
            }
            (_, "/mpc/constraints") => {
                if let Ok(m) = from_cdr::<ConstraintStats>(cdr) {
                    *self.qp_statuses.entry(m.qp_status).or_default() += 1;
                    if m.qp_status != ConstraintStats::QP_NOT_SOLVED {
                        self.qp_soft_violation = self.qp_soft_violation.max(m.soft_violation);
                        self.qp_iterations = self.qp_iterations.max(m.iterations);
                    }
                }
            }
            (PlantKind::Linear, "/state") => {
                if let Ok(m) = from_cdr::<LinearState>(cdr) {
                    self.states.entry(t).or_insert(m.x);
                    self.outputs.entry(t).or_insert(m.y);
                }
            }
            (PlantKind::Linear, "/cmd") => {
                if let Ok(m) = from_cdr::<InputVector>(cdr) {
                    self.commands.entry(t).or_insert(m.u);
                }
            }
            (PlantKind::Linear, "/reference") => {
                if let Ok(m) = from_cdr::<ReferenceVector>(cdr) {
                    self.references.push((t, m.values));
                }
            }
            (PlantKind::Quadrotor, "/state") => {
                if let Some(x) = from_cdr::<Odometry>(cdr)
                    .ok()
                    .and_then(|m| convert::state_from_odometry(&m).ok())
                {
                    self.states.entry(t).or_insert(x.to_vec());
                }
            }
            (PlantKind::Quadrotor, "/cmd") => {
                if let Ok(m) = from_cdr::<WrenchStamped>(cdr) {
                    self.commands
                        .entry(t)
                        .or_insert(convert::input_from_wrench(&m).to_vec());
                }
            }
            (PlantKind::Quadrotor, "/reference") => {
                if let Some(v) = from_cdr::<PoseStamped>(cdr)
                    .ok()
                    .and_then(|m| convert::reference_from_pose(&m).ok())
                {
                    self.references.push((t, v.to_vec()));
                }
            }
            (PlantKind::Ph, "/state") => {
                if let Ok(m) = from_cdr::<PhState>(cdr) {
                    self.states
                        .entry(t)
                        .or_insert(vec![m.acid, m.base, m.buffer, m.ph]);
                }
            }
            (PlantKind::Ph, "/cmd") => {
                if let Ok(m) = from_cdr::<FlowCommand>(cdr) {
                    self.commands.entry(t).or_insert(vec![m.base_flow]);
                }
            }
            (PlantKind::Ph, "/reference") => {
                if let Ok(m) = from_cdr::<Float64>(cdr) {
                    self.references.push((t, vec![m.data]));
                }
            }
            _ => {}
        }
    }
}

pub(super) fn summarise(
    plant: PlantKind,
    rec: &Analysis,
    report: &mut RunReport,
    ts: f64,
    options: &RunOptions,
    limits: &Limits,
) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let (lo, hi) = match plant {
        PlantKind::Quadrotor => {
            let q = QuadrotorParams::default();
            (q.input_lower().to_vec(), q.input_upper().to_vec())
        }
        PlantKind::Ph => {
            let p = PhParams::default();
            (vec![p.base_flow_min], vec![p.base_flow_max])
        }
        PlantKind::Linear => (limits.u_min.clone(), limits.u_max.clone()),
    };
    // The hard rate bounds, on consecutive recorded commands. Allowed: the rounding of u ± δ in
    // the controller's precision (f64 in this process; a board computes in f32, where a few ulps
    // of |u| stay far below δ, which validation keeps at 64 ulps or more).
    let ulp = if options.backend.is_some() {
        f64::from(f32::EPSILON)
    } else {
        f64::EPSILON
    };
    let rate_violation = limits.rate_max.as_ref().map_or(0.0, |d| {
        rec.commands
            .values()
            .zip(rec.commands.values().skip(1))
            .flat_map(|(a, b)| {
                a.iter().zip(b).zip(d).map(|((a, b), d)| {
                    let slack = 4.0 * ulp * (a.abs().max(b.abs()) + d);
                    ((b - a).abs() - d - slack).max(0.0)
                })
            })
            .fold(0.0, f64::max)
    });
    let violation = rec
        .commands
        .values()
        .flat_map(|u| {
            u.iter()
                .zip(lo.iter().zip(&hi))
                .map(|(v, (l, h))| (l - v).max(v - h).max(0.0))
        })
        .fold(0.0, f64::max);
    let violation = violation.max(rate_violation);
    report.bound_violation = violation;
    let _ = writeln!(
        out,
        "fgmpc run {} over ROS 2 ({}), {} states, {} commands recorded",
        plant.name(),
        match options.mode {
            TimeMode::Lockstep => "lockstep".to_string(),
            TimeMode::Realtime(f) => format!("real-time factor {f}"),
        },
        rec.states.len(),
        rec.commands.len()
    );
    let reference_at = |t: i64| -> Vec<f64> {
        rec.references
            .iter()
            .rev()
            .find(|(rt, _)| *rt <= t)
            .or(rec.references.first())
            .map(|(_, v)| v.clone())
            .unwrap_or_default()
    };
    match plant {
        PlantKind::Quadrotor => {
            // Position error and yaw error against the reference in force.
            let errors: Vec<(i64, f64, f64)> = rec
                .states
                .iter()
                .map(|(t, x)| {
                    let r = reference_at(*t);
                    let r = if r.len() == 6 {
                        r
                    } else {
                        vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
                    };
                    let e = ((x[quadrotor::X] - r[0]).powi(2)
                        + (x[quadrotor::Y] - r[1]).powi(2)
                        + (x[quadrotor::Z] - r[2]).powi(2))
                    .sqrt();
                    (*t, e, (x[quadrotor::PSI] - r[5]).abs())
                })
                .collect();
            let band = 0.02;
            let settle = errors
                .iter()
                .rposition(|(_, e, yaw)| *e > band || *yaw > band)
                .map(|i| errors.get(i + 1).map(|s| s.0));
            let _ = match settle {
                None => writeln!(
                    out,
                    "  settling time (|Δp| ≤ {band} m, |Δψ| ≤ {band} rad): 0 s"
                ),
                Some(Some(t)) => writeln!(
                    out,
                    "  settling time (|Δp| ≤ {band} m, |Δψ| ≤ {band} rad): {:.2} s",
                    t as f64 * 1e-9
                ),
                Some(None) => writeln!(out, "  settling time: not settled within the run"),
            };
            if let Some((_, e, yaw)) = errors.last() {
                let _ = writeln!(
                    out,
                    "  final position error {e:.2e} m, yaw error {yaw:.2e} rad"
                );
            }
        }
        PlantKind::Ph => {
            let mut segments: Vec<(i64, f64)> =
                rec.references.iter().map(|(t, v)| (*t, v[0])).collect();
            segments.dedup_by(|a, b| a.1 == b.1);
            for (i, (start, ph_ref)) in segments.iter().enumerate() {
                let end = segments.get(i + 1).map_or(i64::MAX, |s| s.0);
                let inside: Vec<(i64, f64)> = rec
                    .states
                    .range(*start..end)
                    .map(|(t, s)| (*t, s[3]))
                    .collect();
                let Some(last) = inside.last() else { continue };
                let settled = inside
                    .iter()
                    .rposition(|(_, ph)| (ph - ph_ref).abs() > 0.1)
                    .map_or(Some(*start), |i| inside.get(i + 1).map(|s| s.0));
                let _ = writeln!(
                    out,
                    "  pH {ph_ref:.1} from {:.0} min: settled (±0.1) after {}, final error {:.1e}",
                    *start as f64 / 60e9,
                    settled.map_or("not settled".into(), |t| format!(
                        "{:.1} min",
                        (t - start) as f64 / 60e9
                    )),
                    last.1 - ph_ref
                );
            }
        }
        PlantKind::Linear => summarise_linear(&mut out, rec, limits),
    }
    let _ = writeln!(
        out,
        "  constraint check: largest bound violation of {} commands: {violation:.1e}",
        rec.commands.len()
    );
    let names = [
        "converged",
        "max_iterations",
        "non_finite_input",
        "invalid_state",
        "stale_state",
        "invalid_reference",
        "time_jump",
        "no_state",
        "hold",
    ];
    let statuses: Vec<String> = rec
        .statuses
        .iter()
        .map(|(s, n)| format!("{} {n}", names.get(*s as usize).unwrap_or(&"?")))
        .collect();
    let _ = writeln!(out, "  solver status: {}", statuses.join(", "));
    if !rec.qp_statuses.is_empty() {
        let qp_names = [
            "converged",
            "iteration_limit",
            "infeasible",
            "invalid_input",
        ];
        let qp: Vec<String> = rec
            .qp_statuses
            .iter()
            .map(|(s, n)| {
                let name = if *s == ConstraintStats::QP_NOT_SOLVED {
                    "not_solved"
                } else {
                    qp_names.get(*s as usize).unwrap_or(&"?")
                };
                format!("{name} {n}")
            })
            .collect();
        let _ = writeln!(
            out,
            "  constrained QP: {}; at most {} active-set iterations; largest soft violation {:.3e}",
            qp.join(", "),
            rec.qp_iterations,
            rec.qp_soft_violation
        );
    }
    let s = &report.sim;
    let l: &LatencyStats = &s.latency;
    let _ = writeln!(
        out,
        "  DDS state → command latency over {} steps: median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        l.count, l.median_us, l.p99_us, l.max_us
    );
    let _ = writeln!(
        out,
        "  missed deadlines: {} of {} steps ({}); {:.0} steps/s ({:.1} s wall for {:.1} s simulated, Ts = {ts} s)",
        s.missed_deadlines,
        s.steps,
        match options.mode {
            TimeMode::Lockstep => "lockstep timeout".to_string(),
            TimeMode::Realtime(f) => format!("no command within Ts/{f}"),
        },
        s.steps_per_s,
        s.wall_s,
        s.final_time_s
    );
    let st = &report.node.solve_time;
    let _ = writeln!(
        out,
        "  controller step in mpc_node: median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        st.median_us, st.p99_us, st.max_us
    );
    if let Some(path) = &options.record {
        let _ = writeln!(
            out,
            "  bag: {} ({} messages)",
            path.display(),
            report.recorded
        );
    }
    out
}

/// A linear plant's summary: per output, the reference in force at the end, the final error,
/// and when the output last left a band of 1 % of the largest reference step (settling); the
/// largest output-limit violation at the sample instants (soft limits).
fn summarise_linear(out: &mut String, rec: &Analysis, limits: &Limits) {
    use std::fmt::Write;
    let Some((_, y0)) = rec.outputs.iter().next() else {
        return;
    };
    let reference_at = |t: i64| -> Option<&Vec<f64>> {
        rec.references
            .iter()
            .rev()
            .find(|(rt, _)| *rt <= t)
            .or(rec.references.first())
            .map(|(_, v)| v)
    };
    let mut step = 0.0_f64;
    let mut previous = y0.clone();
    for (_, r) in &rec.references {
        for (a, b) in r.iter().zip(&previous) {
            step = step.max((a - b).abs());
        }
        previous = r.clone();
    }
    let band = 0.01 * step;
    for i in 0..y0.len() {
        let errors: Vec<(i64, f64)> = rec
            .outputs
            .iter()
            .filter_map(|(t, y)| Some((*t, y.get(i)? - reference_at(*t)?.get(i)?)))
            .collect();
        let Some((_, last)) = errors.last() else {
            continue;
        };
        let settled = errors
            .iter()
            .rposition(|(_, e)| e.abs() > band)
            .map_or(Some(errors[0].0), |k| errors.get(k + 1).map(|s| s.0));
        let _ = writeln!(
            out,
            "  output y{i}: final error {last:.2e}; within ±{band:.3} (1 % of the largest \
             reference step) {}",
            settled.map_or("not within the run".to_string(), |t| format!(
                "from {:.2} s on",
                t as f64 * 1e-9
            ))
        );
    }
    if let (Some(lo), Some(hi)) = (&limits.output_min, &limits.output_max) {
        let worst = rec
            .outputs
            .values()
            .flat_map(|y| {
                y.iter()
                    .zip(lo.iter().zip(hi))
                    .map(|(v, (l, h))| (l - v).max(v - h).max(0.0))
            })
            .fold(0.0, f64::max);
        let _ = writeln!(
            out,
            "  output limits (soft): largest violation at the samples {worst:.3e}"
        );
    }
}
