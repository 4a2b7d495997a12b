//! The controller node's decisions, without DDS: what to command for each received state,
//! reference and clock tick, and why (SolverStats status and a rosout line).
//!
//! Rules (method §5 safety):
//! - Every command is finite and inside the input bounds, whatever the backend returned.
//! - A state with a NaN/∞ field (`NON_FINITE_INPUT`) or an invalid one — a non-unit
//!   quaternion, a negative concentration, a pH outside 0 … 14 (`INVALID_STATE`) — is not
//!   used: the last command is held while the last good state is recent (≤ `stale_periods`
//!   samples), the safe input afterwards. The next good state restarts Δx (rest convention).
//! - A reference outside the envelope (or not finite) is rejected: control continues towards the
//!   last good reference and every stats message says `INVALID_REFERENCE` until a good one
//!   arrives.
//! - No state for `stale_periods` samples of node time (`STALE_STATE`), or none yet
//!   (`NO_STATE`): the safe input is commanded once per sample period.
//! - Time going backwards (a simulator restart) on `/clock` or in state stamps
//!   (`TIME_JUMP`): the controller restarts from the safe input; a state older than the last one
//!   gets the safe input.
//! - A state with the stamp of the last one (a repeat) gets the same answer again, unsolved.
//! - A backend failure or a non-finite answer (`HOLD`): the last command is held.

use mpc_core::controller::Status;
use mpc_ros::msg::{ConstraintStats, SolverStats, Time};

use crate::backend::{Backend, BackendError};

/// One command to publish, with its report.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// Stamp of the command and stats: the state's stamp, or node time for unsolicited holds.
    pub stamp: Time,
    /// The input, finite and inside the bounds.
    pub input: Vec<f64>,
    /// A `SolverStats::STATUS_*` value.
    pub status: u8,
    /// FGM iterations (0 when nothing was solved).
    pub iterations: u32,
    /// Full cost J of the applied plan; NaN when nothing was solved (a held command is no
    /// solution), see `mpc_msgs/msg/SolverStats.msg`.
    pub cost: f64,
    /// Bound on J − J*: +∞ (unknown) when nothing was solved, never NaN.
    pub suboptimality_bound: f64,
    /// Normalised model validities (`[1]` for one model); empty when nothing was solved (no
    /// model made the held command).
    pub model_weights: Vec<f64>,
    /// Why a safe command is held (for rosout), if it is.
    pub reason: Option<String>,
    /// Whether this answers a repeated state (no new solve).
    pub repeat: bool,
    /// The constrained QP's report of a solved step (controllers with constraints beyond the
    /// input box); `None` for a held step or the box-only FGM.
    pub constraints: Option<crate::backend::ConstraintReport>,
}

impl Decision {
    /// The SolverStats message of this decision (`solve_time_us` given by the caller).
    pub fn stats(&self, solve_time_us: f64) -> SolverStats {
        SolverStats {
            header: mpc_ros::msg::Header {
                stamp: self.stamp,
                frame_id: String::new(),
            },
            status: self.status,
            iterations: self.iterations,
            solve_time_us,
            cost: self.cost,
            suboptimality_bound: self.suboptimality_bound,
            model_weights: self.model_weights.clone(),
        }
    }

    /// The ConstraintStats message of this decision: the constrained QP's report, or
    /// `QP_NOT_SOLVED` when none ran (a held step).
    pub fn constraint_stats(&self) -> ConstraintStats {
        match &self.constraints {
            None => ConstraintStats::not_solved(self.stamp),
            Some(c) => ConstraintStats {
                header: mpc_ros::msg::Header {
                    stamp: self.stamp,
                    frame_id: String::new(),
                },
                qp_status: c.qp_status,
                iterations: c.iterations,
                cost: c.cost,
                soft_violation: c.soft_violation,
                hard_violation: c.hard_violation,
                active: c.active,
                saturated: c.saturated,
                relaxed_moves: c.relaxed_moves,
            },
        }
    }
}

/// Why a state message was unusable.
#[derive(Clone, Debug, PartialEq)]
pub enum StateFault {
    /// A NaN or infinite field.
    NonFinite(String),
    /// Finite but impossible (non-unit quaternion, negative concentration, pH out of range).
    Invalid(String),
}

impl From<&mpc_ros::convert::MessageError> for StateFault {
    fn from(e: &mpc_ros::convert::MessageError) -> Self {
        match e {
            mpc_ros::convert::MessageError::NonFinite(_) => Self::NonFinite(e.to_string()),
            _ => Self::Invalid(e.to_string()),
        }
    }
}

/// The supervisor: safety rules around a [`Backend`].
pub struct Supervisor<B> {
    backend: B,
    sample_ns: i64,
    stale_periods: i64,
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    r_min: Vec<f64>,
    r_max: Vec<f64>,
    safe_input: Vec<f64>,
    /// The safe input as configured (before clamping into the bounds in use).
    safe_requested: Vec<f64>,
    last_input: Vec<f64>,
    reference: Vec<f64>,
    rejected_reference: Option<String>,
    last_stamp: Option<Time>,
    last_answer: Option<Decision>,
    last_good_at: Option<i64>,
    first_seen: Option<i64>,
    latest_time: Option<i64>,
    next_hold_report: i64,
}

fn clamp_into(u: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    u.iter()
        .zip(lo.iter().zip(hi))
        .map(|(v, (l, h))| v.max(*l).min(*h))
        .collect()
}

impl<B: Backend> Supervisor<B> {
    /// Wraps `backend`. `safe_input` (clamped into the bounds) is commanded when no usable state
    /// is known; `initial_input` is u(−1); `reference` the reference until one is received.
    ///
    /// # Errors
    /// Wrong lengths, non-finite values, or an initial reference outside the envelope.
    pub fn new(
        mut backend: B,
        sample_time_s: f64,
        stale_periods: u32,
        safe_input: &[f64],
        initial_input: &[f64],
        reference: &[f64],
    ) -> Result<Self, BackendError> {
        let (u_min, u_max) = backend.input_bounds();
        let (r_min, r_max) = backend.reference_bounds();
        let nu = u_min.len();
        for (v, name) in [(safe_input, "safe_input"), (initial_input, "initial_input")] {
            if v.len() != nu || v.iter().any(|x| !x.is_finite()) {
                return Err(BackendError(format!(
                    "{name}: expected {nu} finite numbers"
                )));
            }
        }
        if let Err(why) = check_reference(reference, &r_min, &r_max) {
            return Err(BackendError(format!("reference: {why}")));
        }
        let initial = clamp_into(initial_input, &u_min, &u_max);
        backend.restart(&initial);
        Ok(Self {
            backend,
            sample_ns: (sample_time_s * 1e9).round() as i64,
            stale_periods: i64::from(stale_periods.max(1)),
            safe_input: clamp_into(safe_input, &u_min, &u_max),
            safe_requested: safe_input.to_vec(),
            last_input: initial,
            u_min,
            u_max,
            r_min,
            r_max,
            reference: reference.to_vec(),
            rejected_reference: None,
            last_stamp: None,
            last_answer: None,
            last_good_at: None,
            first_seen: None,
            latest_time: None,
            next_hold_report: i64::MIN,
        })
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The reference in use.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// Replaces the backend between two steps (a run-time parameter set, [`crate::params`]) and
    /// returns the old one. The new backend continues where the old one stopped: u(k−1) is the
    /// last command (clamped into the new input bounds), Δx differences against the old
    /// backend's last state ([`Backend::resume`]), the next solve starts cold (a new design's
    /// warm start would not be the old one's). The new input bounds and reference envelope hold
    /// from now on; the safe input is the configured one clamped into the new bounds. The
    /// stale-state timer, the reference and the answer to a repeated stamp carry over.
    ///
    /// # Errors
    /// Other dimensions than the old backend's, or a reference in use outside the new
    /// envelope: the new backend is handed back with the reason and nothing changed.
    pub fn replace_backend(&mut self, mut backend: B) -> Result<B, (B, BackendError)> {
        let dims = |b: &B| (b.state_dim(), b.output_dim(), b.input_bounds().0.len());
        if dims(&backend) != dims(&self.backend) {
            let (old, new) = (dims(&self.backend), dims(&backend));
            return Err((
                backend,
                BackendError(format!(
                    "the new controller has (NX, NY, NU) = {new:?}, the running one {old:?}"
                )),
            ));
        }
        let (u_min, u_max) = backend.input_bounds();
        let (r_min, r_max) = backend.reference_bounds();
        if let Err(why) = check_reference(&self.reference, &r_min, &r_max) {
            return Err((
                backend,
                BackendError(format!(
                    "controller.reference_min/max: the reference in use is outside the new \
                     envelope ({why})"
                )),
            ));
        }
        let last_input = clamp_into(&self.last_input, &u_min, &u_max);
        backend.restart(&last_input);
        if let Some(x_prev) = self.backend.previous_state() {
            backend.resume(&x_prev);
        }
        self.safe_input = clamp_into(&self.safe_requested, &u_min, &u_max);
        self.last_input = last_input;
        (self.u_min, self.u_max, self.r_min, self.r_max) = (u_min, u_max, r_min, r_max);
        Ok(std::mem::replace(&mut self.backend, backend))
    }

    fn hold(&self, stamp: Time, input: Vec<f64>, status: u8, reason: String) -> Decision {
        Decision {
            stamp,
            input,
            status,
            iterations: 0,
            cost: f64::NAN,
            suboptimality_bound: f64::INFINITY,
            model_weights: Vec::new(),
            reason: Some(reason),
            repeat: false,
            constraints: None,
        }
    }

    fn restart(&mut self) {
        self.backend.restart(&self.safe_input);
        self.last_input = self.safe_input.clone();
        self.last_stamp = None;
        self.last_answer = None;
        self.last_good_at = None;
    }

    /// A new reference message (already decoded: `Err` names the bad field). Returns a log line
    /// when it is rejected.
    pub fn on_reference(&mut self, reference: Result<Vec<f64>, String>) -> Option<String> {
        let checked = reference.and_then(|r| {
            check_reference(&r, &self.r_min, &self.r_max)?;
            Ok(r)
        });
        match checked {
            Ok(r) => {
                self.reference = r;
                self.rejected_reference = None;
                None
            }
            Err(why) => {
                let line = format!(
                    "reference rejected ({why}); still tracking {:?}",
                    self.reference
                );
                self.rejected_reference = Some(why);
                Some(line)
            }
        }
    }

    /// Node time advanced to `now_ns` (a `/clock` message, or the wall clock). Returns a report
    /// when time jumped backwards (a simulator restart): the controller was reset.
    pub fn on_time(&mut self, now_ns: i64) -> Option<Decision> {
        let previous = self.latest_time.replace(now_ns);
        match previous {
            Some(p) if now_ns < p => {
                self.restart();
                let mut d = self.hold(
                    Time::from_nanos(now_ns),
                    self.safe_input.clone(),
                    SolverStats::STATUS_TIME_JUMP,
                    format!(
                        "time jumped back from {:.3} s to {:.3} s: controller restarted",
                        p as f64 * 1e-9,
                        now_ns as f64 * 1e-9
                    ),
                );
                // Nothing to command until the restarted simulator sends a state.
                d.repeat = true;
                Some(d)
            }
            _ => None,
        }
    }

    /// A sample-period tick at node time `now_ns`: the safe hold when no usable state came for
    /// `stale_periods` samples (once per period).
    pub fn on_tick(&mut self, now_ns: i64) -> Option<Decision> {
        let first = *self.first_seen.get_or_insert(now_ns);
        let limit = self.stale_periods * self.sample_ns;
        let (status, since) = match self.last_good_at {
            Some(t) => (SolverStats::STATUS_STALE_STATE, t),
            None => (SolverStats::STATUS_NO_STATE, first),
        };
        if now_ns - since <= limit || now_ns < self.next_hold_report {
            return None;
        }
        self.next_hold_report = now_ns + self.sample_ns;
        self.backend.restart(&self.safe_input);
        self.last_input = self.safe_input.clone();
        let why = if status == SolverStats::STATUS_NO_STATE {
            "no state received yet".to_string()
        } else {
            format!(
                "no usable state for {:.3} s: holding the safe input",
                (now_ns - since) as f64 * 1e-9
            )
        };
        Some(self.hold(
            Time::from_nanos(now_ns),
            self.safe_input.clone(),
            status,
            why,
        ))
    }

    /// A state message stamped `stamp`, received at node time `now_ns`: its measured state and
    /// output, or why it is unusable.
    pub fn on_state(
        &mut self,
        stamp: Time,
        now_ns: i64,
        measurement: Result<(Vec<f64>, Vec<f64>), StateFault>,
    ) -> Decision {
        self.first_seen.get_or_insert(now_ns);
        if let (Some(last), Some(answer)) = (self.last_stamp, &self.last_answer) {
            if stamp == last {
                let mut again = answer.clone();
                again.repeat = true;
                return again;
            }
            if stamp < last {
                self.restart();
                return self.hold(
                    stamp,
                    self.safe_input.clone(),
                    SolverStats::STATUS_TIME_JUMP,
                    format!(
                        "state stamp went back from {:.3} s to {:.3} s: controller restarted",
                        last.to_secs_f64(),
                        stamp.to_secs_f64()
                    ),
                );
            }
        }
        self.last_stamp = Some(stamp);
        let decision = match measurement {
            Err(fault) => {
                let recent = self
                    .last_good_at
                    .is_some_and(|t| now_ns - t <= self.stale_periods * self.sample_ns);
                let input = if recent {
                    self.last_input.clone()
                } else {
                    self.safe_input.clone()
                };
                // The next good state must not difference against the one before this gap.
                self.backend.restart(&input);
                self.last_input = input.clone();
                let (status, why) = match fault {
                    StateFault::NonFinite(w) => (SolverStats::STATUS_NON_FINITE_INPUT, w),
                    StateFault::Invalid(w) => (SolverStats::STATUS_INVALID_STATE, w),
                };
                let held = if recent { "last command" } else { "safe input" };
                self.hold(
                    stamp,
                    input,
                    status,
                    format!("state rejected ({why}): holding the {held}"),
                )
            }
            Ok((x, y)) => {
                self.last_good_at = Some(now_ns);
                self.solve(stamp, &x, &y)
            }
        };
        self.last_answer = Some(decision.clone());
        decision
    }

    fn solve(&mut self, stamp: Time, x: &[f64], y: &[f64]) -> Decision {
        match self.backend.step(x, y, &self.reference) {
            Ok(out)
                if out.input.len() == self.u_min.len()
                    && out.input.iter().all(|v| v.is_finite()) =>
            {
                let input = clamp_into(&out.input, &self.u_min, &self.u_max);
                self.last_input = input.clone();
                let mut status = match out.status {
                    Status::Converged => SolverStats::STATUS_CONVERGED,
                    _ => SolverStats::STATUS_MAX_ITERATIONS,
                };
                let mut reason = None;
                if let Some(why) = &self.rejected_reference {
                    status = SolverStats::STATUS_INVALID_REFERENCE;
                    reason = Some(format!(
                        "last reference rejected ({why}); tracking {:?}",
                        self.reference
                    ));
                }
                Decision {
                    stamp,
                    input,
                    status,
                    iterations: out.iterations,
                    cost: out.cost,
                    // A bound the backend could not state is unknown: +∞, never NaN.
                    suboptimality_bound: if out.suboptimality_bound.is_nan() {
                        f64::INFINITY
                    } else {
                        out.suboptimality_bound
                    },
                    model_weights: out.model_weights,
                    reason,
                    repeat: false,
                    constraints: out.constraints,
                }
            }
            Ok(out) => {
                self.backend.restart(&self.last_input);
                self.hold(
                    stamp,
                    self.last_input.clone(),
                    SolverStats::STATUS_HOLD,
                    format!("backend answered {:?}: holding the last command", out.input),
                )
            }
            Err(e) => {
                self.backend.restart(&self.last_input);
                self.hold(
                    stamp,
                    self.last_input.clone(),
                    SolverStats::STATUS_HOLD,
                    format!("backend failed ({e}): holding the last command"),
                )
            }
        }
    }
}

fn check_reference(r: &[f64], lo: &[f64], hi: &[f64]) -> Result<(), String> {
    if r.len() != lo.len() {
        return Err(format!("expected {} values, got {}", lo.len(), r.len()));
    }
    for (i, (v, (l, h))) in r.iter().zip(lo.iter().zip(hi)).enumerate() {
        if !v.is_finite() {
            return Err(format!("component {i} is not finite"));
        }
        if v < l || v > h {
            return Err(format!(
                "component {i} = {v} outside the envelope [{l}, {h}]"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
