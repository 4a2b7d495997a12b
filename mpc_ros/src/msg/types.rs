//! The message types of method §5, field by field in `.msg` order.

use std::fmt;

use serde::{de, ser::SerializeTuple, Deserialize, Deserializer, Serialize, Serializer};

use mpc_core::status::Status;

use super::{ros_message, FieldKind};

macro_rules! interface {
    ($path:literal) => {
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/", $path))
    };
}

ros_message! {
    /// `builtin_interfaces/msg/Time`: seconds and nanoseconds (`0 ≤ nanosec < 1e9`).
    #[derive(Default, Copy, Eq, PartialOrd, Ord, Hash)]
    Time = "builtin_interfaces" / "Time", interface!("interfaces/builtin_interfaces/msg/Time.msg");
    { sec: i32, nanosec: u32 }
}

impl Time {
    /// The time `nanos` nanoseconds after the epoch (negative values count back), saturating
    /// at the range of `sec`.
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(1_000_000_000);
        let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Self { sec, nanosec },
            Err(_) if sec < 0 => Self {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Self {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_nanos(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The time `seconds` after the epoch, rounded to the nanosecond (NaN maps to 0).
    pub fn from_secs_f64(seconds: f64) -> Self {
        // `as` saturates and maps NaN to 0, which is what a stamp should do.
        Self::from_nanos((seconds * 1e9).round() as i64)
    }

    /// Seconds since the epoch.
    pub fn to_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

ros_message! {
    /// `std_msgs/msg/Header`: stamp and coordinate frame.
    #[derive(Default)]
    Header = "std_msgs" / "Header", interface!("interfaces/std_msgs/msg/Header.msg");
    { stamp: Time, frame_id: String }
}

ros_message! {
    /// `std_msgs/msg/Float64` (the pH reference).
    #[derive(Default, Copy)]
    Float64 = "std_msgs" / "Float64", interface!("interfaces/std_msgs/msg/Float64.msg");
    { data: f64 }
}

ros_message! {
    /// `geometry_msgs/msg/Point`.
    #[derive(Default, Copy)]
    Point = "geometry_msgs" / "Point", interface!("interfaces/geometry_msgs/msg/Point.msg");
    { x: f64, y: f64, z: f64 }
}

ros_message! {
    /// `geometry_msgs/msg/Quaternion`; the default is the identity (w = 1), as in the `.msg`.
    #[derive(Copy)]
    Quaternion = "geometry_msgs" / "Quaternion",
        interface!("interfaces/geometry_msgs/msg/Quaternion.msg");
    { x: f64, y: f64, z: f64, w: f64 }
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

ros_message! {
    /// `geometry_msgs/msg/Pose`.
    #[derive(Default, Copy)]
    Pose = "geometry_msgs" / "Pose", interface!("interfaces/geometry_msgs/msg/Pose.msg");
    { position: Point, orientation: Quaternion }
}

ros_message! {
    /// `geometry_msgs/msg/PoseWithCovariance`.
    #[derive(Default)]
    PoseWithCovariance = "geometry_msgs" / "PoseWithCovariance",
        interface!("interfaces/geometry_msgs/msg/PoseWithCovariance.msg");
    { pose: Pose, covariance: Covariance }
}

ros_message! {
    /// `geometry_msgs/msg/PoseStamped` (the quadrotor reference).
    #[derive(Default)]
    PoseStamped = "geometry_msgs" / "PoseStamped",
        interface!("interfaces/geometry_msgs/msg/PoseStamped.msg");
    { header: Header, pose: Pose }
}

ros_message! {
    /// `geometry_msgs/msg/Vector3`.
    #[derive(Default, Copy)]
    Vector3 = "geometry_msgs" / "Vector3", interface!("interfaces/geometry_msgs/msg/Vector3.msg");
    { x: f64, y: f64, z: f64 }
}

ros_message! {
    /// `geometry_msgs/msg/Twist`.
    #[derive(Default, Copy)]
    Twist = "geometry_msgs" / "Twist", interface!("interfaces/geometry_msgs/msg/Twist.msg");
    { linear: Vector3, angular: Vector3 }
}

ros_message! {
    /// `geometry_msgs/msg/TwistWithCovariance`.
    #[derive(Default)]
    TwistWithCovariance = "geometry_msgs" / "TwistWithCovariance",
        interface!("interfaces/geometry_msgs/msg/TwistWithCovariance.msg");
    { twist: Twist, covariance: Covariance }
}

ros_message! {
    /// `geometry_msgs/msg/Wrench`.
    #[derive(Default, Copy)]
    Wrench = "geometry_msgs" / "Wrench", interface!("interfaces/geometry_msgs/msg/Wrench.msg");
    { force: Vector3, torque: Vector3 }
}

ros_message! {
    /// `geometry_msgs/msg/WrenchStamped` (the quadrotor command).
    #[derive(Default)]
    WrenchStamped = "geometry_msgs" / "WrenchStamped",
        interface!("interfaces/geometry_msgs/msg/WrenchStamped.msg");
    { header: Header, wrench: Wrench }
}

ros_message! {
    /// `nav_msgs/msg/Odometry` (the quadrotor state).
    #[derive(Default)]
    Odometry = "nav_msgs" / "Odometry", interface!("interfaces/nav_msgs/msg/Odometry.msg");
    {
        header: Header,
        child_frame_id: String,
        pose: PoseWithCovariance,
        twist: TwistWithCovariance,
    }
}

ros_message! {
    /// `rosgraph_msgs/msg/Clock`: simulated time on `/clock`.
    #[derive(Default, Copy)]
    Clock = "rosgraph_msgs" / "Clock", interface!("interfaces/rosgraph_msgs/msg/Clock.msg");
    { clock: Time }
}

ros_message! {
    /// `mpc_msgs/msg/PhState`: the pH reactor state (mol/L) and measured pH.
    #[derive(Default)]
    PhState = "mpc_msgs" / "PhState", include_str!("../../../mpc_msgs/msg/PhState.msg");
    { header: Header, acid: f64, base: f64, buffer: f64, ph: f64 }
}

ros_message! {
    /// `mpc_msgs/msg/FlowCommand`: base flow in L/min.
    #[derive(Default)]
    FlowCommand = "mpc_msgs" / "FlowCommand",
        include_str!("../../../mpc_msgs/msg/FlowCommand.msg");
    { header: Header, base_flow: f64 }
}

ros_message! {
    /// `mpc_msgs/msg/SolverStats`: one MPC step's report; `status` is one of the `STATUS_*`
    /// constants of [`SolverStats`].
    #[derive(Default)]
    SolverStats = "mpc_msgs" / "SolverStats",
        include_str!("../../../mpc_msgs/msg/SolverStats.msg");
    {
        header: Header,
        status: u8,
        iterations: u32,
        solve_time_us: f64,
        cost: f64,
        suboptimality_bound: f64,
        model_weights: Vec<f64>,
    }
}

ros_message! {
    /// `mpc_msgs/msg/LinearState`: a linear plant's state x (NX) and measured output y (NY).
    #[derive(Default)]
    LinearState = "mpc_msgs" / "LinearState",
        include_str!("../../../mpc_msgs/msg/LinearState.msg");
    { header: Header, x: Vec<f64>, y: Vec<f64> }
}

ros_message! {
    /// `mpc_msgs/msg/InputVector`: a linear plant's input command u (NU).
    #[derive(Default)]
    InputVector = "mpc_msgs" / "InputVector",
        include_str!("../../../mpc_msgs/msg/InputVector.msg");
    { header: Header, u: Vec<f64> }
}

ros_message! {
    /// `mpc_msgs/msg/ReferenceVector`: a linear plant's output reference (NY).
    #[derive(Default)]
    ReferenceVector = "mpc_msgs" / "ReferenceVector",
        include_str!("../../../mpc_msgs/msg/ReferenceVector.msg");
    { header: Header, values: Vec<f64> }
}

ros_message! {
    /// `mpc_msgs/msg/ConstraintStats`: the constrained QP of one step; `qp_status` is one of the
    /// `QP_*` constants of [`ConstraintStats`].
    #[derive(Default)]
    ConstraintStats = "mpc_msgs" / "ConstraintStats",
        include_str!("../../../mpc_msgs/msg/ConstraintStats.msg");
    {
        header: Header,
        qp_status: u8,
        iterations: u32,
        cost: f64,
        soft_violation: f64,
        hard_violation: f64,
        active: u16,
        saturated: u16,
        relaxed_moves: u32,
    }
}

/// The `QP_*` constants of `ConstraintStats.msg` (a test holds the `.msg` file to them).
impl ConstraintStats {
    /// The KKT conditions hold: the optimum of the slack formulation.
    pub const QP_CONVERGED: u8 = 0;
    /// The active-set iteration cap was reached.
    pub const QP_ITERATION_LIMIT: u8 = 1;
    /// The hard rows have no common point.
    pub const QP_INFEASIBLE: u8 = 2;
    /// The QP data was refused; nothing was solved.
    pub const QP_INVALID_INPUT: u8 = 3;
    /// No constrained QP ran this step (a held step).
    pub const QP_NOT_SOLVED: u8 = 255;

    /// `(name, value)` of every `QP_*` constant, in `.msg` order.
    pub const QP_CONSTANTS: [(&'static str, u8); 5] = [
        ("QP_CONVERGED", Self::QP_CONVERGED),
        ("QP_ITERATION_LIMIT", Self::QP_ITERATION_LIMIT),
        ("QP_INFEASIBLE", Self::QP_INFEASIBLE),
        ("QP_INVALID_INPUT", Self::QP_INVALID_INPUT),
        ("QP_NOT_SOLVED", Self::QP_NOT_SOLVED),
    ];

    /// The report of a step on which no constrained QP ran, stamped `stamp`.
    pub fn not_solved(stamp: Time) -> Self {
        Self {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            qp_status: Self::QP_NOT_SOLVED,
            cost: f64::NAN,
            ..Self::default()
        }
    }
}

/// The `STATUS_*` constants are the values of [`mpc_core::status::Status`], the one status
/// numbering of the core, the board link and this message (a test holds the `.msg` file to it).
impl SolverStats {
    /// The solver met its stopping test.
    pub const STATUS_CONVERGED: u8 = Status::Converged.code();
    /// The solver stopped at its iteration limit (feasible, maybe suboptimal).
    pub const STATUS_MAX_ITERATIONS: u8 = Status::MaxIterations.code();
    /// A state or reference field was NaN or infinite; the last command is held.
    pub const STATUS_NON_FINITE_INPUT: u8 = Status::NonFiniteInput.code();
    /// The state is finite but invalid (e.g. a non-unit quaternion); the last command is held.
    pub const STATUS_INVALID_STATE: u8 = Status::InvalidState.code();
    /// No new state for 3 sample periods; the last command is held.
    pub const STATUS_STALE_STATE: u8 = Status::StaleState.code();
    /// The reference is outside the safe envelope and was rejected.
    pub const STATUS_INVALID_REFERENCE: u8 = Status::InvalidReference.code();
    /// Time went backwards (simulator restart); the controller state was reset.
    pub const STATUS_TIME_JUMP: u8 = Status::TimeJump.code();
    /// No state received yet; the initial safe command is held.
    pub const STATUS_NO_STATE: u8 = Status::NoState.code();
    /// A safe command is held for another reason (e.g. backend failure); see rosout.
    pub const STATUS_HOLD: u8 = Status::Hold.code();

    /// `(name, value)` of every status constant, in `.msg` order (checked against the `.msg`
    /// and against [`Status::ALL`]).
    pub const STATUS_CONSTANTS: [(&'static str, u8); 9] = [
        ("STATUS_CONVERGED", Self::STATUS_CONVERGED),
        ("STATUS_MAX_ITERATIONS", Self::STATUS_MAX_ITERATIONS),
        ("STATUS_NON_FINITE_INPUT", Self::STATUS_NON_FINITE_INPUT),
        ("STATUS_INVALID_STATE", Self::STATUS_INVALID_STATE),
        ("STATUS_STALE_STATE", Self::STATUS_STALE_STATE),
        ("STATUS_INVALID_REFERENCE", Self::STATUS_INVALID_REFERENCE),
        ("STATUS_TIME_JUMP", Self::STATUS_TIME_JUMP),
        ("STATUS_NO_STATE", Self::STATUS_NO_STATE),
        ("STATUS_HOLD", Self::STATUS_HOLD),
    ];

    /// The status as the core's enum (`None` for a value outside the table).
    pub fn status_enum(&self) -> Option<Status> {
        Status::try_from(self.status).ok()
    }
}

/// A row-major 6×6 covariance, `float64[36]` (serde derives stop at 32-element arrays).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl FieldKind for Covariance {
    fn msg_type() -> String {
        "float64[36]".to_string()
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // A fixed-size array is a tuple in serde's model: CDR writes no length for it.
        let mut tuple = serializer.serialize_tuple(36)?;
        for value in &self.0 {
            tuple.serialize_element(value)?;
        }
        tuple.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> de::Visitor<'de> for Visitor {
            type Value = Covariance;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("36 float64 values")
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut out = [0.0; 36];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(out))
            }
        }
        deserializer.deserialize_tuple(36, Visitor)
    }
}
