//! Translation between the method §5 messages and the core's plant vectors, without DDS.
//!
//! - Quadrotor state `[x, ẋ, y, ẏ, z, ż, θ, θ̇, φ, φ̇, ψ, ψ̇]` ↔ `nav_msgs/Odometry`:
//!   `pose.position = (x, y, z)`, `pose.orientation` = the quaternion of roll φ, pitch θ, yaw ψ
//!   in ZYX order (q = q_z(ψ) q_y(θ) q_x(φ)), `twist.linear = (ẋ, ẏ, ż)`,
//!   `twist.angular = (φ̇, θ̇, ψ̇)` (the model's Euler-angle rates, not body rates).
//! - Quadrotor input `[u1, u2, u3, u4]` ↔ `geometry_msgs/WrenchStamped`: `force.z = u1`,
//!   `torque.x = u3` (roll), `torque.y = u2` (pitch), `torque.z = u4` (yaw).
//! - pH state `[A⁻, B⁺, X⁻]` (mol/L) and pH ↔ `mpc_msgs/PhState`; base flow ↔ `FlowCommand`.
//! - References: `PoseStamped` → `[x, y, z, 0, 0, ψ]` (outputs of the quadrotor controller),
//!   `Float64` → `[pH]`.
//! - A linear plant (kind `linear`): state x and output y ↔ `mpc_msgs/LinearState`, input u ↔
//!   `mpc_msgs/InputVector`, output reference ↔ `mpc_msgs/ReferenceVector`, all in frame
//!   `plant`, the vectors in the model's own coordinates; decoding checks their lengths
//!   against the model's NX, NU, NY.
//!
//! Decoding checks what a controller must not trust: every field finite, a unit quaternion, and
//! for the reactor non-negative concentrations and a pH inside 0 … 14.

use mpc_core::plant::quadrotor::{
    NU, NX, PHI, PHI_RATE, PSI, PSI_RATE, THETA, THETA_RATE, X, X_RATE, Y, Y_RATE, Z, Z_RATE,
};
pub use mpc_core::plant::PlantKind;

use crate::msg::{
    Float64, FlowCommand, Header, InputVector, LinearState, Odometry, PhState, Point, Pose,
    PoseStamped, PoseWithCovariance, Quaternion, ReferenceVector, Time, Twist, TwistWithCovariance,
    Vector3, Wrench, WrenchStamped,
};

/// `header.frame_id` of the linear plant's messages.
pub const LINEAR_FRAME: &str = "plant";

/// How far ‖q‖ may be from 1 before a quaternion is rejected. A quaternion normalised in f32 and
/// sent as f64 is within ≈ 1e-7 of unit length; anything past 1e-6 is not a rotation someone
/// meant to send.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;

/// Why a received message was not accepted as a measurement or reference.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MessageError {
    /// A field is NaN or infinite.
    #[error("field {0} is not finite")]
    NonFinite(&'static str),
    /// `pose.orientation` is not a unit quaternion.
    #[error("pose.orientation is not a unit quaternion (norm {0})")]
    NonUnitQuaternion(f64),
    /// A concentration is negative.
    #[error("field {0} is negative")]
    Negative(&'static str),
    /// The pH is outside 0 … 14.
    #[error("ph {0} is outside 0 … 14")]
    PhOutOfRange(f64),
    /// A vector field has the wrong number of entries for the model.
    #[error("field {field} has {got} entries, the model has {expected}")]
    Length {
        /// The field.
        field: &'static str,
        /// Entries the model needs.
        expected: usize,
        /// Entries received.
        got: usize,
    },
}

fn finite(value: f64, field: &'static str) -> Result<f64, MessageError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(MessageError::NonFinite(field))
    }
}

/// The quaternion of roll `phi`, pitch `theta`, yaw `psi` in ZYX order.
pub fn quaternion_from_euler(phi: f64, theta: f64, psi: f64) -> Quaternion {
    let (sr, cr) = (0.5 * phi).sin_cos();
    let (sp, cp) = (0.5 * theta).sin_cos();
    let (sy, cy) = (0.5 * psi).sin_cos();
    Quaternion {
        x: sr * cp * cy - cr * sp * sy,
        y: cr * sp * cy + sr * cp * sy,
        z: cr * cp * sy - sr * sp * cy,
        w: cr * cp * cy + sr * sp * sy,
    }
}

/// Roll φ, pitch θ, yaw ψ (ZYX) of a unit quaternion; φ, ψ in (−π, π], θ in [−π/2, π/2].
///
/// # Errors
/// A non-finite component, or a norm further than [`UNIT_QUATERNION_TOLERANCE`] from 1.
pub fn euler_from_quaternion(q: &Quaternion) -> Result<(f64, f64, f64), MessageError> {
    for (v, f) in [
        (q.x, "pose.orientation.x"),
        (q.y, "pose.orientation.y"),
        (q.z, "pose.orientation.z"),
        (q.w, "pose.orientation.w"),
    ] {
        finite(v, f)?;
    }
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
        return Err(MessageError::NonUnitQuaternion(norm));
    }
    let (w, x, y, z) = (q.w / norm, q.x / norm, q.y / norm, q.z / norm);
    let phi = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let theta = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let psi = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    Ok((phi, theta, psi))
}

fn header(stamp: Time, frame_id: &str) -> Header {
    Header {
        stamp,
        frame_id: frame_id.to_string(),
    }
}

/// The Odometry message of quadrotor state `x` at `stamp` (frames `world` → `base_link`).
pub fn odometry_from_state(x: &[f64; NX], stamp: Time) -> Odometry {
    Odometry {
        header: header(stamp, "world"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: x[X],
                    y: x[Y],
                    z: x[Z],
                },
                orientation: quaternion_from_euler(x[PHI], x[THETA], x[PSI]),
            },
            ..Default::default()
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3 {
                    x: x[X_RATE],
                    y: x[Y_RATE],
                    z: x[Z_RATE],
                },
                angular: Vector3 {
                    x: x[PHI_RATE],
                    y: x[THETA_RATE],
                    z: x[PSI_RATE],
                },
            },
            ..Default::default()
        },
    }
}

/// The quadrotor state carried by an Odometry message.
///
/// # Errors
/// A non-finite field or a non-unit quaternion.
pub fn state_from_odometry(m: &Odometry) -> Result<[f64; NX], MessageError> {
    let p = &m.pose.pose.position;
    let v = &m.twist.twist.linear;
    let w = &m.twist.twist.angular;
    let (phi, theta, psi) = euler_from_quaternion(&m.pose.pose.orientation)?;
    let mut x = [0.0; NX];
    x[X] = finite(p.x, "pose.position.x")?;
    x[Y] = finite(p.y, "pose.position.y")?;
    x[Z] = finite(p.z, "pose.position.z")?;
    x[X_RATE] = finite(v.x, "twist.linear.x")?;
    x[Y_RATE] = finite(v.y, "twist.linear.y")?;
    x[Z_RATE] = finite(v.z, "twist.linear.z")?;
    x[PHI_RATE] = finite(w.x, "twist.angular.x")?;
    x[THETA_RATE] = finite(w.y, "twist.angular.y")?;
    x[PSI_RATE] = finite(w.z, "twist.angular.z")?;
    x[PHI] = phi;
    x[THETA] = theta;
    x[PSI] = psi;
    Ok(x)
}

/// The WrenchStamped command of quadrotor input `u = [u1, u2, u3, u4]`.
pub fn wrench_from_input(u: &[f64; NU], stamp: Time) -> WrenchStamped {
    WrenchStamped {
        header: header(stamp, "base_link"),
        wrench: Wrench {
            force: Vector3 {
                x: 0.0,
                y: 0.0,
                z: u[0],
            },
            torque: Vector3 {
                x: u[2],
                y: u[1],
                z: u[3],
            },
        },
    }
}

/// The quadrotor input `[u1, u2, u3, u4]` of a command (values unchecked: the plant holds
/// non-finite components and saturates).
pub fn input_from_wrench(m: &WrenchStamped) -> [f64; NU] {
    let w = &m.wrench;
    [w.force.z, w.torque.y, w.torque.x, w.torque.z]
}

/// The PhState message of reactor state `x` (mol/L) and measured `ph`.
pub fn ph_state_message(x: &[f64; 3], ph: f64, stamp: Time) -> PhState {
    PhState {
        header: header(stamp, "reactor"),
        acid: x[0],
        base: x[1],
        buffer: x[2],
        ph,
    }
}

/// Reactor state `[A⁻, B⁺, X⁻]` and pH of a PhState message.
///
/// # Errors
/// A non-finite field, a negative concentration, or a pH outside 0 … 14.
pub fn ph_state_from_message(m: &PhState) -> Result<([f64; 3], f64), MessageError> {
    let fields = [(m.acid, "acid"), (m.base, "base"), (m.buffer, "buffer")];
    let mut x = [0.0; 3];
    for (slot, (v, f)) in x.iter_mut().zip(fields) {
        *slot = finite(v, f)?;
        if v < 0.0 {
            return Err(MessageError::Negative(f));
        }
    }
    let ph = finite(m.ph, "ph")?;
    if !(0.0..=14.0).contains(&ph) {
        return Err(MessageError::PhOutOfRange(ph));
    }
    Ok((x, ph))
}

/// The FlowCommand of base flow `qb` (L/min).
pub fn flow_command(qb: f64, stamp: Time) -> FlowCommand {
    FlowCommand {
        header: header(stamp, "reactor"),
        base_flow: qb,
    }
}

/// The quadrotor reference message for position `(x, y, z)` and yaw `psi`.
pub fn pose_reference(position: [f64; 3], psi: f64, stamp: Time) -> PoseStamped {
    PoseStamped {
        header: header(stamp, "world"),
        pose: Pose {
            position: Point {
                x: position[0],
                y: position[1],
                z: position[2],
            },
            orientation: quaternion_from_euler(0.0, 0.0, psi),
        },
    }
}

/// The quadrotor controller's output reference `[x, y, z, θ, φ, ψ]` of a PoseStamped
/// (zero pitch and roll: only position and yaw are commanded).
///
/// # Errors
/// A non-finite field or a non-unit quaternion.
pub fn reference_from_pose(m: &PoseStamped) -> Result<[f64; 6], MessageError> {
    let p = &m.pose.position;
    let (_, _, psi) = euler_from_quaternion(&m.pose.orientation)?;
    Ok([
        finite(p.x, "pose.position.x")?,
        finite(p.y, "pose.position.y")?,
        finite(p.z, "pose.position.z")?,
        0.0,
        0.0,
        psi,
    ])
}

/// The pH reference of a Float64.
///
/// # Errors
/// A non-finite value.
pub fn reference_from_float(m: &Float64) -> Result<[f64; 1], MessageError> {
    Ok([finite(m.data, "data")?])
}

fn vector(v: &[f64], len: usize, field: &'static str) -> Result<Vec<f64>, MessageError> {
    if v.len() != len {
        return Err(MessageError::Length {
            field,
            expected: len,
            got: v.len(),
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(MessageError::NonFinite(field));
    }
    Ok(v.to_vec())
}

/// The LinearState message of a linear plant's state `x` and measured output `y`.
pub fn linear_state_message(x: &[f64], y: &[f64], stamp: Time) -> LinearState {
    LinearState {
        header: header(stamp, LINEAR_FRAME),
        x: x.to_vec(),
        y: y.to_vec(),
    }
}

/// State x (`nx` values) and output y (`ny` values) of a LinearState message.
///
/// # Errors
/// A vector of the wrong length or with a non-finite entry.
pub fn linear_state_from_message(
    m: &LinearState,
    nx: usize,
    ny: usize,
) -> Result<(Vec<f64>, Vec<f64>), MessageError> {
    Ok((vector(&m.x, nx, "x")?, vector(&m.y, ny, "y")?))
}

/// The InputVector command of input `u`.
pub fn input_vector(u: &[f64], stamp: Time) -> InputVector {
    InputVector {
        header: header(stamp, LINEAR_FRAME),
        u: u.to_vec(),
    }
}

/// The ReferenceVector of output reference `values`.
pub fn reference_vector(values: &[f64], stamp: Time) -> ReferenceVector {
    ReferenceVector {
        header: header(stamp, LINEAR_FRAME),
        values: values.to_vec(),
    }
}

/// The output reference (`ny` values) of a ReferenceVector.
///
/// # Errors
/// The wrong length or a non-finite entry.
pub fn reference_from_vector(m: &ReferenceVector, ny: usize) -> Result<Vec<f64>, MessageError> {
    vector(&m.values, ny, "values")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_of_known_angles() {
        // Roll 0.1, pitch 0.2, yaw 0.3 (the values of the CycloneDDS interop test).
        let q = quaternion_from_euler(0.1, 0.2, 0.3);
        assert!((q.x - 0.0342708).abs() < 1e-7);
        assert!((q.y - 0.1060205).abs() < 1e-7);
        assert!((q.z - 0.1435721).abs() < 1e-7);
        assert!((q.w - 0.9833474).abs() < 1e-7);
    }

    #[test]
    fn euler_round_trips_over_the_useful_range() {
        // Away from gimbal lock (|θ| < π/2) the angles come back to rounding (a few ulps of π).
        let steps = [-3.0, -1.5, -0.4, 0.0, 0.2, 1.4, 3.1];
        for &phi in &steps {
            for &theta in &[-1.5, -0.7, 0.0, 0.1, 1.2, 1.5] {
                for &psi in &steps {
                    let q = quaternion_from_euler(phi, theta, psi);
                    let (a, b, c) = euler_from_quaternion(&q).unwrap();
                    // 1.5 rad pitch is 0.07 rad from gimbal lock: asin loses digits there.
                    let tol = if theta.abs() > 1.4 { 1e-7 } else { 1e-12 };
                    assert!((a - phi).abs() < tol, "{phi} {theta} {psi}: φ {a}");
                    assert!((b - theta).abs() < tol, "{phi} {theta} {psi}: θ {b}");
                    assert!((c - psi).abs() < tol, "{phi} {theta} {psi}: ψ {c}");
                }
            }
        }
    }

    #[test]
    fn odometry_round_trips_the_state() {
        let x: [f64; NX] = core::array::from_fn(|i| 0.1 * (i as f64) - 0.45);
        let m = odometry_from_state(&x, Time::from_nanos(50_000_000));
        assert_eq!(m.header.frame_id, "world");
        assert_eq!(m.child_frame_id, "base_link");
        assert_eq!(m.pose.pose.position.z, x[Z]);
        assert_eq!(m.twist.twist.angular.x, x[PHI_RATE]);
        assert_eq!(m.twist.twist.angular.y, x[THETA_RATE]);
        let back = state_from_odometry(&m).unwrap();
        for i in 0..NX {
            assert!(
                (back[i] - x[i]).abs() < 1e-14,
                "{i}: {} vs {}",
                back[i],
                x[i]
            );
        }
    }

    #[test]
    fn bad_quaternions_and_non_finite_fields_are_detected() {
        let mut m = odometry_from_state(&[0.0; NX], Time::default());
        m.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.01,
        };
        assert!(matches!(
            state_from_odometry(&m),
            Err(MessageError::NonUnitQuaternion(n)) if (n - 1.01).abs() < 1e-12
        ));
        m.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(matches!(
            state_from_odometry(&m),
            Err(MessageError::NonUnitQuaternion(_))
        ));
        m.pose.pose.orientation = Quaternion::default();
        m.twist.twist.linear.y = f64::NAN;
        assert_eq!(
            state_from_odometry(&m),
            Err(MessageError::NonFinite("twist.linear.y"))
        );
        m.twist.twist.linear.y = 0.0;
        m.pose.pose.orientation.x = f64::INFINITY;
        assert_eq!(
            state_from_odometry(&m),
            Err(MessageError::NonFinite("pose.orientation.x"))
        );
        // Within tolerance is accepted (and normalised).
        m.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0 + 5e-7,
        };
        assert!(state_from_odometry(&m).is_ok());
    }

    #[test]
    fn wrench_mapping_follows_spec() {
        let u = [4.6, 0.01, -0.02, 0.003];
        let m = wrench_from_input(&u, Time::default());
        assert_eq!(m.wrench.force.z, 4.6);
        assert_eq!(m.wrench.torque.x, -0.02); // u3, roll
        assert_eq!(m.wrench.torque.y, 0.01); // u2, pitch
        assert_eq!(m.wrench.torque.z, 0.003); // u4, yaw
        assert_eq!(input_from_wrench(&m), u);
    }

    #[test]
    fn ph_messages_are_checked() {
        let m = ph_state_message(&[1e-3, 2e-4, 3e-4], 6.9, Time::default());
        assert_eq!(
            ph_state_from_message(&m).unwrap(),
            ([1e-3, 2e-4, 3e-4], 6.9)
        );
        let mut bad = m.clone();
        bad.base = -1e-6;
        assert_eq!(
            ph_state_from_message(&bad),
            Err(MessageError::Negative("base"))
        );
        bad = m.clone();
        bad.ph = 15.0;
        assert_eq!(
            ph_state_from_message(&bad),
            Err(MessageError::PhOutOfRange(15.0))
        );
        bad = m;
        bad.acid = f64::NAN;
        assert_eq!(
            ph_state_from_message(&bad),
            Err(MessageError::NonFinite("acid"))
        );
        assert!(reference_from_float(&Float64 {
            data: f64::INFINITY
        })
        .is_err());
    }

    #[test]
    fn linear_messages_round_trip_and_are_checked() {
        let m = linear_state_message(&[1.0, -2.0, 3.0], &[4.0], Time::from_nanos(5));
        assert_eq!(m.header.frame_id, "plant");
        assert_eq!(
            linear_state_from_message(&m, 3, 1).unwrap(),
            (vec![1.0, -2.0, 3.0], vec![4.0])
        );
        assert_eq!(
            linear_state_from_message(&m, 4, 1),
            Err(MessageError::Length {
                field: "x",
                expected: 4,
                got: 3
            })
        );
        let mut bad = m;
        bad.y[0] = f64::NAN;
        assert_eq!(
            linear_state_from_message(&bad, 3, 1),
            Err(MessageError::NonFinite("y"))
        );
        let r = reference_vector(&[0.0, 10.0], Time::default());
        assert_eq!(reference_from_vector(&r, 2).unwrap(), vec![0.0, 10.0]);
        let e = reference_from_vector(&r, 3).unwrap_err().to_string();
        assert_eq!(e, "field values has 2 entries, the model has 3");
        assert_eq!(input_vector(&[1.5], Time::default()).u, vec![1.5]);
    }

    #[test]
    fn pose_reference_round_trips() {
        let m = pose_reference([0.5, -1.0, 2.0], 0.3, Time::default());
        let r = reference_from_pose(&m).unwrap();
        assert_eq!(&r[..3], &[0.5, -1.0, 2.0]);
        assert_eq!((r[3], r[4]), (0.0, 0.0));
        assert!((r[5] - 0.3).abs() < 1e-15);
    }
}
