//! One status numbering for the whole stack: what a control step did, as the core's
//! [`crate::law::ControlLaw`] reports it, as the board's Command carries it on the link (its
//! `status` byte, [`crate::link::Command`]), and as the controller node publishes it in
//! `mpc_msgs/SolverStats` (whose `STATUS_*` constants are these values; a test in `mpc_ros`
//! holds the `.msg` file to this table).
//!
//! | value | status | raised by | meaning |
//! |---|---|---|---|
//! | 0 | [`Converged`](Status::Converged) | law | the solver met its stopping test (or the exact finish proved optimality) |
//! | 1 | [`MaxIterations`](Status::MaxIterations) | law | the iteration budget ran out; the input is feasible |
//! | 2 | [`NonFiniteInput`](Status::NonFiniteInput) | law, node | a measurement or reference was NaN/∞: u(k−1) is held |
//! | 3 | [`InvalidState`](Status::InvalidState) | law, node | the measurement does not fit: wrong length (law) or implausible (node: non-unit quaternion, negative concentration, …): u(k−1) is held |
//! | 4 | [`StaleState`](Status::StaleState) | node | no usable state for `stale_periods` samples: the safe input |
//! | 5 | [`InvalidReference`](Status::InvalidReference) | law, node | the reference has the wrong length or lies outside the safe envelope (law: u(k−1) is held; node: the previous reference is kept) |
//! | 6 | [`TimeJump`](Status::TimeJump) | node | time went backwards: the controller restarted |
//! | 7 | [`NoState`](Status::NoState) | node | no state received yet: the safe input |
//! | 8 | [`Hold`](Status::Hold) | node | a safe command is held for another reason (the backend failed) |
//!
//! Only 0 and 1 mean the solver ran ([`Status::solved`]). The law never raises a node status.

/// Outcome of one control step (see the module table). The applied input is always feasible.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Status {
    /// The early-exit criterion was met, or the active-set finish proved optimality.
    Converged = 0,
    /// The iteration budget ran out (the usual case for a fixed count); the input is feasible.
    MaxIterations = 1,
    /// A measurement or reference was NaN/∞: the solver was not run and `u(k−1)` is held.
    NonFiniteInput = 2,
    /// The measured state or output has the wrong length (law), or is finite but implausible
    /// (node): nothing was computed and `u(k−1)` is held.
    InvalidState = 3,
    /// Node: no usable state for `stale_periods` samples; the safe input is commanded.
    StaleState = 4,
    /// The reference has the wrong length or lies outside the safe envelope. The law holds
    /// `u(k−1)`; the node keeps controlling towards the last good reference.
    InvalidReference = 5,
    /// Node: time went backwards (a simulator restart); the controller was restarted.
    TimeJump = 6,
    /// Node: no state received yet; the safe input is commanded.
    NoState = 7,
    /// Node: a safe command is held for another reason (e.g. the backend failed).
    Hold = 8,
}

/// A status byte outside the table (see [`Status`]'s `TryFrom<u8>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownStatus(pub u8);

impl core::fmt::Display for UnknownStatus {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "unknown status {}", self.0)
    }
}

impl Status {
    /// Every status, in the order of its value.
    pub const ALL: [Status; 9] = [
        Status::Converged,
        Status::MaxIterations,
        Status::NonFiniteInput,
        Status::InvalidState,
        Status::StaleState,
        Status::InvalidReference,
        Status::TimeJump,
        Status::NoState,
        Status::Hold,
    ];

    /// `true` when the solver ran (the input is the solver's, not a held one).
    pub const fn solved(self) -> bool {
        matches!(self, Status::Converged | Status::MaxIterations)
    }

    /// The status as its byte (the wire and `SolverStats.status` value).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The name of its `mpc_msgs/SolverStats` constant (`STATUS_` + this).
    pub const fn name(self) -> &'static str {
        match self {
            Status::Converged => "CONVERGED",
            Status::MaxIterations => "MAX_ITERATIONS",
            Status::NonFiniteInput => "NON_FINITE_INPUT",
            Status::InvalidState => "INVALID_STATE",
            Status::StaleState => "STALE_STATE",
            Status::InvalidReference => "INVALID_REFERENCE",
            Status::TimeJump => "TIME_JUMP",
            Status::NoState => "NO_STATE",
            Status::Hold => "HOLD",
        }
    }
}

impl From<Status> for u8 {
    fn from(s: Status) -> u8 {
        s as u8
    }
}

impl TryFrom<u8> for Status {
    type Error = UnknownStatus;

    fn try_from(byte: u8) -> Result<Self, UnknownStatus> {
        Status::ALL
            .get(usize::from(byte))
            .copied()
            .ok_or(UnknownStatus(byte))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_round_trip_and_the_table_is_dense() {
        for (i, s) in Status::ALL.iter().enumerate() {
            assert_eq!(usize::from(s.code()), i, "{s:?}");
            assert_eq!(Status::try_from(s.code()), Ok(*s));
        }
        for byte in Status::ALL.len() as u8..=u8::MAX {
            assert_eq!(Status::try_from(byte), Err(UnknownStatus(byte)));
        }
        let solved: Vec<Status> = Status::ALL.into_iter().filter(|s| s.solved()).collect();
        assert_eq!(solved, [Status::Converged, Status::MaxIterations]);
    }
}
