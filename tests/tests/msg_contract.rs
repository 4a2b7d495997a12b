//! Every recorded message obeys its definition: each message of each bag in `bags/` is read
//! with `mpc_bag`, decoded with `mpc_ros`'s CDR mirrors, and checked field by field against
//! what the `.msg` comments (`mpc_msgs/msg/*.msg`, `mpc_ros/interfaces/`) and the topic
//! conventions of method §5 (frames, stamps, units) promise:
//!
//! - every message re-encodes to its recorded bytes (nothing outside the definition);
//! - `builtin_interfaces/Time`: `0 ≤ nanosec < 1e9`; stamped messages are logged at their stamp
//!   and `/clock` at its value (method §6);
//! - states: finite, frames `world` → `base_link`, a unit quaternion (Odometry); finite,
//!   concentrations ≥ 0, 0 ≤ pH ≤ 14 (PhState); one per stamp, in order;
//! - commands: finite and inside the controller's input bounds (SolverStats.msg: every status
//!   comes with a command inside the input bounds), stamped like the state they were computed
//!   from; WrenchStamped in `base_link` with the thrust on `force.z` only;
//! - references: finite, a unit quaternion in `world`, inside the envelope or answered with
//!   `STATUS_INVALID_REFERENCE`;
//! - linear plant (`mpc_msgs/LinearState`, `InputVector`, `ReferenceVector`): frame `plant`,
//!   finite vectors of the controller's NX and NY / NU / NY entries, the command inside the
//!   input box, the reference inside the envelope or rejected;
//! - ConstraintStats (only with constraints beyond the box): a declared `QP_*` status, one per
//!   SolverStats and of its stamp; `QP_NOT_SOLVED` exactly on held steps (zero counts, NaN
//!   cost), otherwise finite violations ≥ 0 and a finite cost;
//! - SolverStats: a declared status; stamped like its state (node time only for holds no state
//!   caused); one per command; on a solved step iterations ≥ 1 and within the budget (exactly
//!   the budget for `STATUS_MAX_ITERATIONS` of one model), a finite cost J ≥ 0, a bound ≥ 0
//!   or +∞ (+∞ for the fuzzy blend), model weights one per model, each in [0, 1], summing to
//!   1 (`[1]` for one model); on a held step iterations 0, cost NaN, bound +∞, no weights.
//!
//! The goldens are recorded with the in-process controller (bags/README.md), which evaluates
//! the cost of every solved step, so a NaN cost on a solved step is a violation here.
//!
//! Every violation is collected; the test fails with each rule broken, how often and where
//! first.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use mpc_bag::Bag;
use mpc_core::design::ControllerSpec;
use mpc_core::plant::{PhParams, QuadrotorParams};
use mpc_ros::convert::{self, PlantKind, UNIT_QUATERNION_TOLERANCE};
use mpc_ros::msg::{
    from_cdr, to_cdr, Clock, ConstraintStats, Float64, FlowCommand, Header, InputVector,
    LinearState, Odometry, PhState, PoseStamped, Quaternion, ReferenceVector, RosMessage,
    SolverStats, Time, WrenchStamped,
};
use mpc_ros::msgdef;

/// Σ ω = 1 for the normalised weights: f64 rounding of a division by the sum and m ≤ 64 terms.
const WEIGHT_SUM_TOLERANCE: f64 = 1e-12;

/// Violations by rule: how often, and the first place (log time in s, detail).
#[derive(Default)]
struct Violations(BTreeMap<String, (usize, String)>);

impl Violations {
    fn check(&mut self, ok: bool, rule: &str, at_ns: u64, detail: impl FnOnce() -> String) {
        if !ok {
            let e = self.0.entry(rule.to_string()).or_insert_with(|| {
                (
                    0,
                    format!("first at t = {:.3} s: {}", at_ns as f64 * 1e-9, detail()),
                )
            });
            e.0 += 1;
        }
    }

    fn report(&self) -> String {
        self.0
            .iter()
            .map(|(rule, (n, first))| format!("  {rule}: {n}× ({first})"))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// What the bag's controller (its `fgmpc` metadata) fixes about the messages.
struct Contract {
    plant: PlantKind,
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    r_min: Vec<f64>,
    r_max: Vec<f64>,
    /// Local models (1 for the linear MPC).
    models: usize,
    /// FGM iteration budget per solve (per local model).
    budget: u32,
    /// The status constants declared in the bag's SolverStats schema.
    statuses: BTreeSet<u8>,
    /// The controller's (NX, NU, NY).
    dims: (usize, usize, usize),
    /// The `QP_*` constants of the bag's ConstraintStats schema (empty without one).
    qp_statuses: BTreeSet<u8>,
}

impl Contract {
    fn of(bag: &Bag, name: &str) -> Self {
        let meta = bag
            .metadata_named("fgmpc")
            .unwrap_or_else(|| panic!("{name}: no fgmpc metadata"));
        let plant = PlantKind::parse(&meta.entries["plant"]).unwrap();
        let spec = ControllerSpec::from_yaml(&meta.entries["controller"], name).unwrap();
        let (models, budget) = match &spec {
            ControllerSpec::Linear(c) => (1, c.solver.iterations),
            ControllerSpec::PhFuzzy(f) => (f.fuzzy.models, f.solver.iterations),
        };
        let u0 = match plant {
            PlantKind::Quadrotor => QuadrotorParams::default().hover_input().to_vec(),
            PlantKind::Ph => vec![PhParams::default().base_flow_for_ph(7.0).unwrap()],
            PlantKind::Linear => match meta.entries.get("initial_input") {
                Some(u) => serde_json::from_str(u).unwrap(),
                None => vec![0.0; spec.dimensions().unwrap().1],
            },
        };
        let dims = spec.dimensions().unwrap();
        let backend = mpc_node::backend::in_process(&spec, &u0).unwrap();
        let ((u_min, u_max), (r_min, r_max)) = (backend.input_bounds(), backend.reference_bounds());
        // The status values as the recorded definition declares them (the schema's own text,
        // before its dependencies).
        let schema = bag
            .schemas()
            .find(|s| s.name == SolverStats::info().ros_name())
            .unwrap_or_else(|| panic!("{name}: no SolverStats schema"));
        let text = schema.text().unwrap();
        let own = text.split("\n====").next().unwrap();
        let statuses = msgdef::parse(own, "mpc_msgs")
            .unwrap()
            .constants
            .iter()
            .filter(|c| c.name.starts_with("STATUS_"))
            .map(|c| c.value.parse().unwrap())
            .collect();
        let qp_statuses = bag
            .schemas()
            .find(|s| s.name == ConstraintStats::info().ros_name())
            .map(|s| {
                let text = s.text().unwrap();
                msgdef::parse(text.split("\n====").next().unwrap(), "mpc_msgs")
                    .unwrap()
                    .constants
                    .iter()
                    .filter(|c| c.name.starts_with("QP_"))
                    .map(|c| c.value.parse().unwrap())
                    .collect()
            })
            .unwrap_or_default();
        Self {
            plant,
            u_min,
            u_max,
            r_min,
            r_max,
            models,
            budget,
            statuses,
            dims,
            qp_statuses,
        }
    }
}

/// A solve ran and its command was applied (SolverStats.msg: CONVERGED, MAX_ITERATIONS, or
/// INVALID_REFERENCE, solved towards the previous reference).
fn solved(status: u8) -> bool {
    matches!(
        status,
        SolverStats::STATUS_CONVERGED
            | SolverStats::STATUS_MAX_ITERATIONS
            | SolverStats::STATUS_INVALID_REFERENCE
    )
}

/// Holds no state caused: stamped with node time, not a state's stamp.
fn node_time_hold(status: u8) -> bool {
    matches!(
        status,
        SolverStats::STATUS_STALE_STATE
            | SolverStats::STATUS_NO_STATE
            | SolverStats::STATUS_TIME_JUMP
    )
}

fn time_ok(v: &mut Violations, t: &Time, what: &str, at: u64) {
    v.check(
        t.nanosec < 1_000_000_000,
        &format!("{what}: nanosec in [0, 1e9)"),
        at,
        || format!("{t:?}"),
    );
}

fn stamped(v: &mut Violations, h: &Header, type_name: &str, at: u64) -> i64 {
    time_ok(v, &h.stamp, &format!("{type_name}.header.stamp"), at);
    let ns = h.stamp.to_nanos();
    v.check(
        ns >= 0 && ns as u64 == at,
        &format!("{type_name}: logged at its header.stamp"),
        at,
        || format!("stamp {ns} ns"),
    );
    ns
}

fn finite(v: &mut Violations, values: &[f64], rule: &str, at: u64) {
    v.check(values.iter().all(|x| x.is_finite()), rule, at, || {
        format!("{values:?}")
    });
}

fn unit(v: &mut Violations, q: &Quaternion, rule: &str, at: u64) {
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    v.check(
        (norm - 1.0).abs() <= UNIT_QUATERNION_TOLERANCE,
        rule,
        at,
        || format!("‖q‖ = {norm}"),
    );
}

fn inside(v: &mut Violations, u: &[f64], lo: &[f64], hi: &[f64], rule: &str, at: u64) {
    let ok = u.len() == lo.len()
        && u.iter()
            .zip(lo.iter().zip(hi))
            .all(|(x, (l, h))| x >= l && x <= h);
    v.check(ok, rule, at, || format!("{u:?} not in [{lo:?}, {hi:?}]"));
}

/// Everything the bag's messages promise, collected per bag.
#[derive(Default)]
struct Seen {
    states: Vec<i64>,
    commands: BTreeMap<i64, u64>,
    stats: BTreeMap<i64, (u8, u64)>,
    /// (log time, in the envelope) of each reference.
    references: Vec<(u64, bool)>,
    /// ConstraintStats (qp_status, log time) by stamp.
    constraint_stats: BTreeMap<i64, (u8, u64)>,
}

fn check_stats(v: &mut Violations, c: &Contract, s: &SolverStats, at: u64, seen: &mut Seen) {
    let stamp = s.header.stamp.to_nanos();
    time_ok(v, &s.header.stamp, "SolverStats.header.stamp", at);
    v.check(
        c.statuses.contains(&s.status),
        "SolverStats.status: one of the declared STATUS_* constants",
        at,
        || format!("status {}", s.status),
    );
    let previous = seen.stats.insert(stamp, (s.status, at));
    v.check(
        previous.is_none(),
        "SolverStats: one per step (stamp)",
        at,
        || format!("stamp {stamp} twice"),
    );
    v.check(
        s.solve_time_us.is_finite() && s.solve_time_us >= 0.0,
        "SolverStats.solve_time_us: finite, ≥ 0",
        at,
        || format!("{}", s.solve_time_us),
    );
    v.check(
        !s.suboptimality_bound.is_nan(),
        "SolverStats.suboptimality_bound: never NaN",
        at,
        || format!("{}", s.suboptimality_bound),
    );
    v.check(
        s.suboptimality_bound >= 0.0,
        "SolverStats.suboptimality_bound: ≥ 0 or +∞",
        at,
        || format!("{}", s.suboptimality_bound),
    );
    if solved(s.status) {
        v.check(
            s.iterations >= 1,
            "SolverStats.iterations: ≥ 1 on a solved step",
            at,
            || format!("{}", s.iterations),
        );
        v.check(
            s.cost.is_finite() && s.cost >= 0.0,
            "SolverStats.cost: finite J ≥ 0 on a solved step",
            at,
            || format!("{}", s.cost),
        );
        let w = &s.model_weights;
        v.check(
            w.len() == c.models,
            "SolverStats.model_weights: one per local model ([1] for one model) on a solved step",
            at,
            || format!("{} weights for {} models: {w:?}", w.len(), c.models),
        );
        v.check(
            w.iter().all(|x| (0.0..=1.0).contains(x)),
            "SolverStats.model_weights: each in [0, 1]",
            at,
            || format!("{w:?}"),
        );
        let sum: f64 = w.iter().sum();
        v.check(
            (sum - 1.0).abs() <= WEIGHT_SUM_TOLERANCE,
            "SolverStats.model_weights: normalised, sum 1",
            at,
            || format!("Σ = {sum} of {w:?}"),
        );
        let active = w.iter().filter(|x| **x > 0.0).count() as u32;
        if c.models == 1 {
            v.check(
                s.iterations <= c.budget,
                "SolverStats.iterations: within the FGM budget",
                at,
                || format!("{} > {}", s.iterations, c.budget),
            );
            v.check(
                s.status != SolverStats::STATUS_MAX_ITERATIONS || s.iterations == c.budget,
                "SolverStats.iterations: the whole budget at STATUS_MAX_ITERATIONS",
                at,
                || format!("{} of {}", s.iterations, c.budget),
            );
        } else {
            // Summed over the solved local models: those with a positive weight.
            v.check(
                s.iterations <= active * c.budget,
                "SolverStats.iterations: within the budget of the valid local models",
                at,
                || format!("{} > {active} × {}", s.iterations, c.budget),
            );
            v.check(
                s.status != SolverStats::STATUS_MAX_ITERATIONS || s.iterations >= c.budget,
                "SolverStats.iterations: a whole budget at STATUS_MAX_ITERATIONS",
                at,
                || format!("{} < {}", s.iterations, c.budget),
            );
            v.check(
                s.suboptimality_bound == f64::INFINITY,
                "SolverStats.suboptimality_bound: +∞ for the fuzzy blend (no a priori bound)",
                at,
                || format!("{}", s.suboptimality_bound),
            );
        }
    } else {
        v.check(
            s.iterations == 0,
            "SolverStats.iterations: 0 on a held step",
            at,
            || format!("{}", s.iterations),
        );
        v.check(
            s.cost.is_nan(),
            "SolverStats.cost: NaN on a held step",
            at,
            || format!("{}", s.cost),
        );
        v.check(
            s.suboptimality_bound == f64::INFINITY,
            "SolverStats.suboptimality_bound: +∞ on a held step",
            at,
            || format!("{}", s.suboptimality_bound),
        );
        v.check(
            s.model_weights.is_empty(),
            "SolverStats.model_weights: empty on a held step",
            at,
            || format!("{:?}", s.model_weights),
        );
    }
}

fn frame(v: &mut Violations, h: &Header, type_name: &str, at: u64) {
    v.check(
        h.frame_id == convert::LINEAR_FRAME,
        &format!("{type_name}.header.frame_id: plant"),
        at,
        || h.frame_id.clone(),
    );
}

fn check_constraint_stats(
    v: &mut Violations,
    c: &Contract,
    s: &ConstraintStats,
    at: u64,
    seen: &mut Seen,
) {
    time_ok(v, &s.header.stamp, "ConstraintStats.header.stamp", at);
    v.check(
        c.qp_statuses.contains(&s.qp_status),
        "ConstraintStats.qp_status: one of the declared QP_* constants",
        at,
        || format!("qp_status {}", s.qp_status),
    );
    let previous = seen
        .constraint_stats
        .insert(s.header.stamp.to_nanos(), (s.qp_status, at));
    v.check(
        previous.is_none(),
        "ConstraintStats: one per step (stamp)",
        at,
        || format!("stamp {:?} twice", s.header.stamp),
    );
    if s.qp_status == ConstraintStats::QP_NOT_SOLVED {
        v.check(
            s.iterations == 0
                && s.cost.is_nan()
                && s.soft_violation == 0.0
                && s.hard_violation == 0.0
                && s.active == 0
                && s.saturated == 0
                && s.relaxed_moves == 0,
            "ConstraintStats: QP_NOT_SOLVED has zero fields and a NaN cost",
            at,
            || format!("{s:?}"),
        );
    } else {
        v.check(
            s.cost.is_finite(),
            "ConstraintStats.cost: finite when solved",
            at,
            || format!("{}", s.cost),
        );
        v.check(
            s.soft_violation.is_finite()
                && s.soft_violation >= 0.0
                && s.hard_violation.is_finite()
                && s.hard_violation >= 0.0,
            "ConstraintStats: violations finite and ≥ 0",
            at,
            || format!("soft {}, hard {}", s.soft_violation, s.hard_violation),
        );
    }
}

fn check_message(
    v: &mut Violations,
    c: &Contract,
    type_name: &str,
    data: &[u8],
    at: u64,
    seen: &mut Seen,
) {
    macro_rules! decode {
        ($t:ty) => {{
            match from_cdr::<$t>(data) {
                Ok(m) => {
                    v.check(
                        to_cdr(&m) == data,
                        &format!("{type_name}: re-encodes to the recorded bytes"),
                        at,
                        || format!("{} bytes recorded", data.len()),
                    );
                    m
                }
                Err(e) => {
                    v.check(false, &format!("{type_name}: decodes"), at, || {
                        e.to_string()
                    });
                    return;
                }
            }
        }};
    }
    match type_name {
        "rosgraph_msgs/msg/Clock" => {
            let m = decode!(Clock);
            time_ok(v, &m.clock, "Clock.clock", at);
            v.check(
                m.clock.to_nanos() as u64 == at,
                "Clock: logged at its value",
                at,
                || format!("{:?}", m.clock),
            );
        }
        "nav_msgs/msg/Odometry" => {
            let m = decode!(Odometry);
            seen.states.push(stamped(v, &m.header, "Odometry", at));
            v.check(
                m.header.frame_id == "world",
                "Odometry.header.frame_id: world",
                at,
                || m.header.frame_id.clone(),
            );
            v.check(
                m.child_frame_id == "base_link",
                "Odometry.child_frame_id: base_link",
                at,
                || m.child_frame_id.clone(),
            );
            let (p, q) = (&m.pose.pose.position, &m.pose.pose.orientation);
            let (l, a) = (&m.twist.twist.linear, &m.twist.twist.angular);
            let mut all = vec![
                p.x, p.y, p.z, q.x, q.y, q.z, q.w, l.x, l.y, l.z, a.x, a.y, a.z,
            ];
            all.extend(m.pose.covariance.0);
            all.extend(m.twist.covariance.0);
            finite(v, &all, "Odometry: every field finite", at);
            unit(v, q, "Odometry.pose.pose.orientation: unit quaternion", at);
        }
        "mpc_msgs/msg/PhState" => {
            let m = decode!(PhState);
            seen.states.push(stamped(v, &m.header, "PhState", at));
            finite(
                v,
                &[m.acid, m.base, m.buffer, m.ph],
                "PhState: every field finite",
                at,
            );
            v.check(
                m.acid >= 0.0 && m.base >= 0.0 && m.buffer >= 0.0,
                "PhState: concentrations (mol/L) ≥ 0",
                at,
                || format!("{m:?}"),
            );
            v.check(
                (0.0..=14.0).contains(&m.ph),
                "PhState.ph: in 0 … 14",
                at,
                || format!("{}", m.ph),
            );
        }
        "geometry_msgs/msg/WrenchStamped" => {
            let m = decode!(WrenchStamped);
            let stamp = stamped(v, &m.header, "WrenchStamped", at);
            seen.commands.insert(stamp, at);
            v.check(
                m.header.frame_id == "base_link",
                "WrenchStamped.header.frame_id: base_link",
                at,
                || m.header.frame_id.clone(),
            );
            let (f, t) = (&m.wrench.force, &m.wrench.torque);
            finite(
                v,
                &[f.x, f.y, f.z, t.x, t.y, t.z],
                "WrenchStamped: every field finite",
                at,
            );
            v.check(
                f.x == 0.0 && f.y == 0.0,
                "WrenchStamped: thrust on force.z only",
                at,
                || format!("{f:?}"),
            );
            let u = convert::input_from_wrench(&m);
            inside(
                v,
                &u,
                &c.u_min,
                &c.u_max,
                "WrenchStamped: inside the input bounds",
                at,
            );
        }
        "mpc_msgs/msg/FlowCommand" => {
            let m = decode!(FlowCommand);
            let stamp = stamped(v, &m.header, "FlowCommand", at);
            seen.commands.insert(stamp, at);
            finite(v, &[m.base_flow], "FlowCommand.base_flow: finite", at);
            inside(
                v,
                &[m.base_flow],
                &c.u_min,
                &c.u_max,
                "FlowCommand.base_flow: inside the input bounds",
                at,
            );
        }
        "geometry_msgs/msg/PoseStamped" => {
            let m = decode!(PoseStamped);
            stamped(v, &m.header, "PoseStamped", at);
            v.check(
                m.header.frame_id == "world",
                "PoseStamped.header.frame_id: world",
                at,
                || m.header.frame_id.clone(),
            );
            let (p, q) = (&m.pose.position, &m.pose.orientation);
            finite(
                v,
                &[p.x, p.y, p.z, q.x, q.y, q.z, q.w],
                "PoseStamped: every field finite",
                at,
            );
            unit(v, q, "PoseStamped.pose.orientation: unit quaternion", at);
            let r = convert::reference_from_pose(&m).map(|r| r.to_vec());
            let ok = r.is_ok_and(|r| {
                r.iter()
                    .zip(c.r_min.iter().zip(&c.r_max))
                    .all(|(x, (l, h))| x >= l && x <= h)
            });
            seen.references.push((at, ok));
        }
        "std_msgs/msg/Float64" => {
            let m = decode!(Float64);
            finite(v, &[m.data], "Float64 (pH reference): finite", at);
            let ok = m.data >= c.r_min[0] && m.data <= c.r_max[0];
            seen.references.push((at, ok));
        }
        "mpc_msgs/msg/SolverStats" => {
            let m = decode!(SolverStats);
            check_stats(v, c, &m, at, seen);
        }
        "mpc_msgs/msg/LinearState" => {
            let m = decode!(LinearState);
            seen.states.push(stamped(v, &m.header, "LinearState", at));
            frame(v, &m.header, "LinearState", at);
            let (nx, _, ny) = c.dims;
            v.check(
                m.x.len() == nx && m.y.len() == ny,
                "LinearState: NX states and NY outputs",
                at,
                || format!("{} and {} for {nx} and {ny}", m.x.len(), m.y.len()),
            );
            finite(v, &m.x, "LinearState.x: finite", at);
            finite(v, &m.y, "LinearState.y: finite", at);
        }
        "mpc_msgs/msg/InputVector" => {
            let m = decode!(InputVector);
            let stamp = stamped(v, &m.header, "InputVector", at);
            seen.commands.insert(stamp, at);
            frame(v, &m.header, "InputVector", at);
            finite(v, &m.u, "InputVector.u: finite", at);
            inside(
                v,
                &m.u,
                &c.u_min,
                &c.u_max,
                "InputVector.u: NU values inside the input bounds",
                at,
            );
        }
        "mpc_msgs/msg/ReferenceVector" => {
            let m = decode!(ReferenceVector);
            stamped(v, &m.header, "ReferenceVector", at);
            frame(v, &m.header, "ReferenceVector", at);
            finite(v, &m.values, "ReferenceVector.values: finite", at);
            let ok = m.values.len() == c.r_min.len()
                && m.values
                    .iter()
                    .zip(c.r_min.iter().zip(&c.r_max))
                    .all(|(x, (l, h))| x >= l && x <= h);
            seen.references.push((at, ok));
        }
        "mpc_msgs/msg/ConstraintStats" => {
            let m = decode!(ConstraintStats);
            check_constraint_stats(v, c, &m, at, seen);
        }
        other => v.check(
            false,
            "a known message type (add its contract here)",
            at,
            || other.to_string(),
        ),
    }
}

/// Checks one bag; returns the violations report (empty: none) and the messages checked.
fn check_bag(path: &Path) -> (String, usize) {
    let name = path
        .strip_prefix(fgmpc_tests::repo_root())
        .unwrap_or(path)
        .display()
        .to_string();
    let bag = Bag::open(path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let c = Contract::of(&bag, &name);
    let mut v = Violations::default();
    let mut seen = Seen::default();
    let mut checked = 0;
    for m in bag.messages() {
        checked += 1;
        check_message(
            &mut v,
            &c,
            &m.channel.type_name,
            m.data,
            m.log_time,
            &mut seen,
        );
    }
    // One state per sample, in order (the recorder stores repeats once).
    let at = seen.states.first().map_or(0, |s| *s as u64);
    v.check(
        seen.states.windows(2).all(|w| w[0] < w[1]),
        "states: stamps strictly increasing",
        at,
        String::new,
    );
    let states: BTreeSet<i64> = seen.states.iter().copied().collect();
    for (stamp, (status, at)) in &seen.stats {
        if !node_time_hold(*status) {
            v.check(
                states.contains(stamp),
                "SolverStats.header.stamp: the stamp of the state the step used",
                *at,
                || format!("stamp {stamp} ns, status {status}"),
            );
        }
        // TIME_JUMP seen on /clock commands nothing (the node waits for the restarted
        // simulator's state); every other step publishes its command.
        if *status != SolverStats::STATUS_TIME_JUMP || states.contains(stamp) {
            v.check(
                seen.commands.contains_key(stamp),
                "SolverStats: a command of the same stamp",
                *at,
                || format!("stamp {stamp} ns"),
            );
        }
    }
    for (stamp, at) in &seen.commands {
        let status = seen.stats.get(stamp).map(|s| s.0);
        v.check(
            status.is_some(),
            "command: a SolverStats of the same stamp",
            *at,
            || format!("stamp {stamp} ns"),
        );
        if !status.is_some_and(node_time_hold) {
            v.check(
                states.contains(stamp),
                "command: header.stamp equals the stamp of the state it was computed from",
                *at,
                || format!("stamp {stamp} ns"),
            );
        }
    }
    // ConstraintStats: one per SolverStats, of the same stamp; not solved exactly on holds.
    if !c.qp_statuses.is_empty() {
        for (stamp, (status, at)) in &seen.stats {
            let qp = seen.constraint_stats.get(stamp).map(|q| q.0);
            v.check(
                qp.is_some(),
                "SolverStats: a ConstraintStats of the same stamp",
                *at,
                || format!("stamp {stamp} ns"),
            );
            if let Some(qp) = qp {
                v.check(
                    (qp == ConstraintStats::QP_NOT_SOLVED) != solved(*status),
                    "ConstraintStats.qp_status: QP_NOT_SOLVED exactly on held steps",
                    *at,
                    || format!("status {status}, qp_status {qp}"),
                );
            }
        }
        v.check(
            seen.constraint_stats.len() == seen.stats.len(),
            "ConstraintStats: as many as SolverStats",
            0,
            || format!("{} vs {}", seen.constraint_stats.len(), seen.stats.len()),
        );
    }
    for (at, ok) in &seen.references {
        let rejected = seen
            .stats
            .values()
            .any(|(s, t)| *s == SolverStats::STATUS_INVALID_REFERENCE && t >= at);
        v.check(
            *ok || rejected,
            "reference: inside the envelope, or rejected with STATUS_INVALID_REFERENCE",
            *at,
            String::new,
        );
    }
    for (topic, what) in [
        ("state", !seen.states.is_empty()),
        ("cmd", !seen.commands.is_empty()),
        ("mpc/stats", !seen.stats.is_empty()),
    ] {
        v.check(
            what,
            &format!("/{}/{topic}: recorded", c.plant.name()),
            0,
            String::new,
        );
    }
    (v.report(), checked)
}

#[test]
fn every_recorded_message_obeys_its_definition() {
    let mut failures = vec![];
    for path in fgmpc_tests::golden_bags() {
        let (report, checked) = check_bag(&path);
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if report.is_empty() {
            println!("bags/{name}: {checked} messages, every one obeys its definition");
        } else {
            failures.push(format!("bags/{name} ({checked} messages):\n{report}"));
        }
    }
    assert!(
        failures.is_empty(),
        "recorded messages break their .msg definitions:\n{}",
        failures.join("\n")
    );
}

/// The checks are not vacuous: a copy of a golden bag with one held step reporting a NaN bound
/// (the old producer), one solved step with a NaN cost and one command beyond the input bounds
/// fails on exactly those rules.
#[test]
fn the_checks_catch_broken_messages() {
    use mpc_bag::{BagWriter, TopicSpec, WriterOptions};
    let golden = fgmpc_tests::repo_root().join("bags/quadrotor_hover.mcap");
    let bag = Bag::open(&golden).unwrap();
    let dir = std::env::temp_dir().join(format!("fgmpc_msg_contract_{}", std::process::id()));
    let path = dir.join("tampered.mcap");
    let mut w = BagWriter::create(&path, WriterOptions::default()).unwrap();
    let mut ids = BTreeMap::new();
    for c in bag.channels() {
        let schema = bag.schema(c.schema_id).unwrap();
        let id = w
            .add_topic(&TopicSpec {
                topic: c.topic.clone(),
                type_name: c.type_name.clone(),
                schema_text: schema.text().unwrap().to_string(),
                offered_qos_profiles: c.offered_qos_profiles().unwrap().to_string(),
            })
            .unwrap();
        ids.insert(c.id, id);
    }
    let meta = bag.metadata_named("fgmpc").unwrap();
    w.add_metadata("fgmpc", meta.entries.clone()).unwrap();
    let (mut stats, mut commands) = (0, 0);
    for m in bag.messages() {
        let mut data = m.data.to_vec();
        if m.channel.type_name == SolverStats::info().ros_name() {
            stats += 1;
            let mut s: SolverStats = from_cdr(&data).unwrap();
            if stats == 5 {
                s.status = SolverStats::STATUS_NON_FINITE_INPUT;
                (s.iterations, s.cost, s.suboptimality_bound) = (0, f64::NAN, f64::NAN);
                s.model_weights.clear();
            } else if stats == 6 {
                s.cost = f64::NAN;
            }
            data = to_cdr(&s);
        } else if m.channel.type_name == WrenchStamped::info().ros_name() {
            commands += 1;
            if commands == 7 {
                let mut c: WrenchStamped = from_cdr(&data).unwrap();
                c.wrench.force.z = 1e6;
                data = to_cdr(&c);
            }
        }
        w.write(ids[&m.channel.id], m.log_time, m.log_time, &data)
            .unwrap();
    }
    w.finish().unwrap();
    let (report, _) = check_bag(&path);
    let _ = std::fs::remove_dir_all(&dir);
    for rule in [
        "SolverStats.suboptimality_bound: never NaN: 1×",
        "SolverStats.suboptimality_bound: +∞ on a held step: 1×",
        "SolverStats.cost: finite J ≥ 0 on a solved step: 1×",
        "WrenchStamped: inside the input bounds: 1×",
    ] {
        assert!(report.contains(rule), "{rule} not reported:\n{report}");
    }
}

/// Builds the node binaries of this test's profile and returns the `fgmpc` path.
fn fgmpc_binary() -> std::path::PathBuf {
    use std::process::Command;
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    let target_dir = profile_dir.parent().unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    build
        .args([
            "build", "-p", "fgmpc", "-p", "mpc_node", "-p", "sim_node", "--bins",
        ])
        .arg("--target-dir")
        .arg(target_dir)
        .current_dir(fgmpc_tests::repo_root());
    if profile_dir.file_name().is_some_and(|n| n == "release") {
        build.arg("--release");
    }
    assert!(
        build.status().unwrap().success(),
        "building the node binaries"
    );
    profile_dir.join("fgmpc")
}

/// The linear plant's messages and the constraint reports, as `fgmpc run linear` records them
/// (the AFTI-16 example, 2 s, with its soft attack-angle limit: so mpc/constraints is there),
/// obey their definitions here and decode in both Python readers (`bag_check.py`: rosbags and
/// mcap-ros2-support, each from the bag's own schema texts).
#[test]
fn a_recorded_linear_loop_obeys_its_definitions() {
    let fgmpc = fgmpc_binary();
    let dir =
        std::env::temp_dir().join(format!("fgmpc_msg_contract_linear_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("afti16.mcap");
    let config = fgmpc_tests::repo_root().join("examples/afti16.yaml");
    // fgmpc run isolates DDS itself (a loopback-only namespace); nothing starts DDS here.
    let out = std::process::Command::new(&fgmpc)
        .args(["run", "linear", "--duration", "2", "--config"])
        .arg(&config)
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "fgmpc run linear: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let bag = Bag::open(&path).unwrap();
    let topics: BTreeSet<&str> = bag.channels().map(|c| c.topic.as_str()).collect();
    for t in [
        "/linear/state",
        "/linear/cmd",
        "/linear/reference",
        "/linear/mpc/stats",
        "/linear/mpc/constraints",
    ] {
        assert!(topics.contains(t), "{t} not recorded: {topics:?}");
    }
    let (report, checked) = check_bag(&path);
    assert!(report.is_empty(), "{checked} messages:\n{report}");
    let out = std::process::Command::new(fgmpc_tests::python::python_path())
        .arg(fgmpc_tests::repo_root().join("tests/interop/bag_check.py"))
        .arg(&path)
        .args([
            "--expect",
            "/linear/state=41",
            "--expect",
            "/linear/mpc/constraints=41",
        ])
        .args(["--check", "/linear/reference[0].header.frame_id=plant"])
        .args(["--check", "/linear/state[0].header.frame_id=plant"])
        .output()
        .expect("run the venv's python (./run-tests creates it)");
    assert!(
        out.status.success(),
        "bag_check.py:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
