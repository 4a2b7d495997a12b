//! Nonlinear quadrotor of the paper's Section V (eqs 18–29, as corrected in method §3.1).
//!
//! State (eqs 28–29), SI units: `x = [x, ẋ, y, ẏ, z, ż, θ, θ̇, φ, φ̇, ψ, ψ̇]` with positions in m,
//! velocities in m/s, angles in rad and angle rates in rad/s; θ is pitch (about body y), φ roll
//! (about x), ψ yaw (about z). Input `u = [u1, u2, u3, u4]`: total thrust u1 in N and the pitch,
//! roll and yaw torques u2, u3, u4 in N·m. Outputs `y = [x, y, z, θ, φ, ψ]`.
//!
//! Dynamics (eqs 18–23):
//!
//! ```text
//! ẍ = (−u1 sin θ − β ẋ)/m
//! ÿ = ( u1 cos θ sin φ − β ẏ)/m
//! z̈ = −g + (u1 cos θ cos φ − β ż)/m
//! θ̈ = u2/Iyy,  φ̈ = u3/Ixx,  ψ̈ = u4/Izz
//! ```
//!
//! Time is in seconds throughout this module.
//!
//! Non-finite numbers are not checked here: a NaN in `x` or `u` propagates into the result of
//! [`QuadrotorParams::rhs`] and the Jacobians (these are pure formulas; the simulator in
//! `sim` and the controller reject non-finite data before calling them).

/// Number of states (eqs 28–29).
pub const NX: usize = 12;
/// Number of inputs `[u1, u2, u3, u4]`.
pub const NU: usize = 4;
/// Number of outputs `[x, y, z, θ, φ, ψ]`.
pub const NY: usize = 6;

/// Index of x (m) in the state vector.
pub const X: usize = 0;
/// Index of ẋ (m/s).
pub const X_RATE: usize = 1;
/// Index of y (m).
pub const Y: usize = 2;
/// Index of ẏ (m/s).
pub const Y_RATE: usize = 3;
/// Index of z (m).
pub const Z: usize = 4;
/// Index of ż (m/s).
pub const Z_RATE: usize = 5;
/// Index of θ, pitch (rad).
pub const THETA: usize = 6;
/// Index of θ̇ (rad/s).
pub const THETA_RATE: usize = 7;
/// Index of φ, roll (rad).
pub const PHI: usize = 8;
/// Index of φ̇ (rad/s).
pub const PHI_RATE: usize = 9;
/// Index of ψ, yaw (rad).
pub const PSI: usize = 10;
/// Index of ψ̇ (rad/s).
pub const PSI_RATE: usize = 11;

/// State indices of the outputs `y = [x, y, z, θ, φ, ψ]`, in output order.
pub const OUTPUT_STATES: [usize; NY] = [X, Y, Z, THETA, PHI, PSI];

/// Hover altitude of the equilibrium (eq 26), m.
pub const HOVER_ALTITUDE: f64 = 1.0;

/// Sample time of the quadrotor controller (method §3.1), s.
pub const SAMPLE_TIME_S: f64 = 0.05;

/// Physical parameters of the quadrotor (method §3.1; Luukkonen 2011).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadrotorParams {
    /// Mass m, kg.
    pub mass: f64,
    /// Gravity acceleration g, m/s².
    pub gravity: f64,
    /// Distance l from each rotor to the centre of gravity, m.
    pub arm_length: f64,
    /// Moment of inertia about the body x axis (roll), kg·m².
    pub ixx: f64,
    /// Moment of inertia about the body y axis (pitch), kg·m².
    pub iyy: f64,
    /// Moment of inertia about the body z axis (yaw), kg·m².
    pub izz: f64,
    /// Linear damping factor β, kg/s.
    pub drag: f64,
    /// Rotor drag/thrust coefficient ratio c = b/k, m (yaw torque per newton of thrust).
    pub drag_thrust_ratio: f64,
}

impl Default for QuadrotorParams {
    /// The method §3.1 values; c is the exact ratio 1.140e-7 / 2.980e-6 (not rounded).
    fn default() -> Self {
        Self {
            mass: 0.468,
            gravity: 9.81,
            arm_length: 0.225,
            ixx: 4.856e-3,
            iyy: 4.856e-3,
            izz: 8.801e-3,
            drag: 0.25,
            drag_thrust_ratio: 1.140e-7 / 2.980e-6,
        }
    }
}

impl QuadrotorParams {
    /// Hover thrust m·g, N (eq 27).
    pub fn hover_thrust(&self) -> f64 {
        self.mass * self.gravity
    }

    /// Hover input `[m g, 0, 0, 0]` (eq 27).
    pub fn hover_input(&self) -> [f64; NU] {
        [self.hover_thrust(), 0.0, 0.0, 0.0]
    }

    /// Hover state (eq 26): all zero except z = [`HOVER_ALTITUDE`].
    pub fn hover_state(&self) -> [f64; NX] {
        let mut x = [0.0; NX];
        x[Z] = HOVER_ALTITUDE;
        x
    }

    /// Lower input bounds (method §3.1): `[0.5 m g, −l m g/8, −l m g/8, −c m g/4]`.
    ///
    /// Together with [`Self::input_upper`] this is the largest box that keeps every rotor force
    /// of eqs 24–25 inside `[0, m g/2]`.
    pub fn input_lower(&self) -> [f64; NU] {
        let u = self.input_upper();
        [0.5 * self.hover_thrust(), -u[1], -u[2], -u[3]]
    }

    /// Upper input bounds (method §3.1): `[1.5 m g, l m g/8, l m g/8, c m g/4]`.
    pub fn input_upper(&self) -> [f64; NU] {
        let mg = self.hover_thrust();
        [
            1.5 * mg,
            self.arm_length * mg / 8.0,
            self.arm_length * mg / 8.0,
            self.drag_thrust_ratio * mg / 4.0,
        ]
    }

    /// Clamps `u` into the input box, component by component.
    ///
    /// A NaN component is returned unchanged (comparisons with NaN are false): callers that can
    /// receive NaN must test for it first.
    pub fn clamp_input(&self, u: &[f64; NU]) -> [f64; NU] {
        let lo = self.input_lower();
        let hi = self.input_upper();
        let mut out = *u;
        for i in 0..NU {
            if out[i] < lo[i] {
                out[i] = lo[i];
            } else if out[i] > hi[i] {
                out[i] = hi[i];
            }
        }
        out
    }

    /// Inputs from the four rotor forces `f = [f1, f2, f3, f4]` in N (eqs 24–25 as corrected in
    /// method §3.1): `u1 = Σ fi`, `u2 = (f2 − f4) l`, `u3 = (f3 − f1) l`,
    /// `u4 = c (−f1 + f2 − f3 + f4)`.
    pub fn inputs_from_rotor_forces(&self, f: &[f64; 4]) -> [f64; NU] {
        let l = self.arm_length;
        [
            f[0] + f[1] + f[2] + f[3],
            (f[1] - f[3]) * l,
            (f[2] - f[0]) * l,
            self.drag_thrust_ratio * (-f[0] + f[1] - f[2] + f[3]),
        ]
    }

    /// Rotor forces `[f1, f2, f3, f4]` in N that produce the input `u`: the inverse of
    /// [`Self::inputs_from_rotor_forces`] (eqs 24–25).
    pub fn rotor_forces_from_inputs(&self, u: &[f64; NU]) -> [f64; 4] {
        // f2 + f4 = (u1 + u4/c)/2 and f1 + f3 = (u1 − u4/c)/2; u2 and u3 split each pair.
        let even = 0.5 * (u[0] + u[3] / self.drag_thrust_ratio);
        let odd = 0.5 * (u[0] - u[3] / self.drag_thrust_ratio);
        let pitch = u[1] / self.arm_length;
        let roll = u[2] / self.arm_length;
        [
            0.5 * (odd - roll),
            0.5 * (even + pitch),
            0.5 * (odd + roll),
            0.5 * (even - pitch),
        ]
    }

    /// Continuous-time right-hand side `ẋ = f(x, u)` (eqs 18–23), per second.
    pub fn rhs(&self, x: &[f64; NX], u: &[f64; NU]) -> [f64; NX] {
        let m = self.mass;
        let beta = self.drag;
        let (s_theta, c_theta) = (libm::sin(x[THETA]), libm::cos(x[THETA]));
        let (s_phi, c_phi) = (libm::sin(x[PHI]), libm::cos(x[PHI]));
        let mut dx = [0.0; NX];
        dx[X] = x[X_RATE];
        dx[X_RATE] = (-u[0] * s_theta - beta * x[X_RATE]) / m;
        dx[Y] = x[Y_RATE];
        dx[Y_RATE] = (u[0] * c_theta * s_phi - beta * x[Y_RATE]) / m;
        dx[Z] = x[Z_RATE];
        dx[Z_RATE] = -self.gravity + (u[0] * c_theta * c_phi - beta * x[Z_RATE]) / m;
        dx[THETA] = x[THETA_RATE];
        dx[THETA_RATE] = u[1] / self.iyy;
        dx[PHI] = x[PHI_RATE];
        dx[PHI_RATE] = u[2] / self.ixx;
        dx[PSI] = x[PSI_RATE];
        dx[PSI_RATE] = u[3] / self.izz;
        dx
    }

    /// Analytic state Jacobian `∂f/∂x` of eqs 18–23 at `(x, u)`, row i = ∂ẋᵢ/∂x.
    ///
    /// At hover it gives the linearisation of method §3.1: `ẍ = −g θ − (β/m) ẋ`,
    /// `ÿ = +g φ − (β/m) ẏ`, `z̈ = −(β/m) ż`.
    pub fn jacobian_state(&self, x: &[f64; NX], u: &[f64; NU]) -> [[f64; NX]; NX] {
        let m = self.mass;
        let damping = -self.drag / m;
        let (s_theta, c_theta) = (libm::sin(x[THETA]), libm::cos(x[THETA]));
        let (s_phi, c_phi) = (libm::sin(x[PHI]), libm::cos(x[PHI]));
        let thrust = u[0] / m;
        let mut a = [[0.0; NX]; NX];
        for (position, rate) in [
            (X, X_RATE),
            (Y, Y_RATE),
            (Z, Z_RATE),
            (THETA, THETA_RATE),
            (PHI, PHI_RATE),
            (PSI, PSI_RATE),
        ] {
            a[position][rate] = 1.0;
        }
        a[X_RATE][X_RATE] = damping;
        a[X_RATE][THETA] = -thrust * c_theta;
        a[Y_RATE][Y_RATE] = damping;
        a[Y_RATE][THETA] = -thrust * s_theta * s_phi;
        a[Y_RATE][PHI] = thrust * c_theta * c_phi;
        a[Z_RATE][Z_RATE] = damping;
        a[Z_RATE][THETA] = -thrust * s_theta * c_phi;
        a[Z_RATE][PHI] = -thrust * c_theta * s_phi;
        a
    }

    /// Analytic input Jacobian `∂f/∂u` of eqs 18–23 at `x` (it does not depend on `u`), row i =
    /// ∂ẋᵢ/∂u.
    pub fn jacobian_input(&self, x: &[f64; NX]) -> [[f64; NU]; NX] {
        let m = self.mass;
        let (s_theta, c_theta) = (libm::sin(x[THETA]), libm::cos(x[THETA]));
        let (s_phi, c_phi) = (libm::sin(x[PHI]), libm::cos(x[PHI]));
        let mut b = [[0.0; NU]; NX];
        b[X_RATE][0] = -s_theta / m;
        b[Y_RATE][0] = c_theta * s_phi / m;
        b[Z_RATE][0] = c_theta * c_phi / m;
        b[THETA_RATE][1] = 1.0 / self.iyy;
        b[PHI_RATE][2] = 1.0 / self.ixx;
        b[PSI_RATE][3] = 1.0 / self.izz;
        b
    }

    /// Output `y = [x, y, z, θ, φ, ψ]` of state `x` (eqs 28–29).
    pub fn output(x: &[f64; NX]) -> [f64; NY] {
        let mut y = [0.0; NY];
        for (yi, &s) in y.iter_mut().zip(OUTPUT_STATES.iter()) {
            *yi = x[s];
        }
        y
    }

    /// Output matrix C (6 × 12) selecting [`OUTPUT_STATES`], so that `y = C x`.
    pub fn output_matrix() -> [[f64; NX]; NY] {
        let mut c = [[0.0; NX]; NY];
        for (row, &s) in c.iter_mut().zip(OUTPUT_STATES.iter()) {
            row[s] = 1.0;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points() -> [([f64; NX], [f64; NU]); 4] {
        let p = QuadrotorParams::default();
        let mut general = [0.0; NX];
        for (i, v) in general.iter_mut().enumerate() {
            *v = 0.1 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 };
        }
        let mut tilted = p.hover_state();
        tilted[THETA] = 0.7;
        tilted[PHI] = -1.1;
        tilted[X_RATE] = 2.0;
        tilted[Z_RATE] = -1.5;
        [
            (p.hover_state(), p.hover_input()),
            (general, [5.0, 0.05, -0.08, 0.02]),
            (tilted, [3.0, -0.1, 0.1, -0.04]),
            (general, p.input_upper()),
        ]
    }

    /// Central differences with step 1e-6 have truncation error ~ h² |f'''| ≲ 1e-11 and rounding
    /// error ~ eps |f| / h ≲ 1e-9 for these O(10) right-hand sides; 1e-7 leaves a margin.
    const FD_TOL: f64 = 1e-7;
    const FD_STEP: f64 = 1e-6;

    #[test]
    fn jacobians_match_central_differences() {
        let p = QuadrotorParams::default();
        for (x, u) in points() {
            let a = p.jacobian_state(&x, &u);
            let b = p.jacobian_input(&x);
            for j in 0..NX {
                let (mut xp, mut xm) = (x, x);
                xp[j] += FD_STEP;
                xm[j] -= FD_STEP;
                let (fp, fm) = (p.rhs(&xp, &u), p.rhs(&xm, &u));
                for i in 0..NX {
                    let fd = (fp[i] - fm[i]) / (2.0 * FD_STEP);
                    assert!(
                        (fd - a[i][j]).abs() <= FD_TOL,
                        "A[{i}][{j}] {} vs {fd}",
                        a[i][j]
                    );
                }
            }
            for j in 0..NU {
                let (mut up, mut um) = (u, u);
                up[j] += FD_STEP;
                um[j] -= FD_STEP;
                let (fp, fm) = (p.rhs(&x, &up), p.rhs(&x, &um));
                for i in 0..NX {
                    let fd = (fp[i] - fm[i]) / (2.0 * FD_STEP);
                    // B has entries up to 1/Ixx ≈ 206: the rounding term grows with it.
                    let tol = FD_TOL * (1.0 + b[i][j].abs());
                    assert!(
                        (fd - b[i][j]).abs() <= tol,
                        "B[{i}][{j}] {} vs {fd}",
                        b[i][j]
                    );
                }
            }
        }
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let p = QuadrotorParams::default();
        let dx = p.rhs(&p.hover_state(), &p.hover_input());
        // m g / m − g in floating point: exact up to one rounding of the division.
        assert!(dx.iter().all(|v| v.abs() <= 1e-14), "{dx:?}");
    }

    #[test]
    fn hover_linearisation_has_spec_signs() {
        let p = QuadrotorParams::default();
        let a = p.jacobian_state(&p.hover_state(), &p.hover_input());
        let b = p.jacobian_input(&p.hover_state());
        let (g, m) = (p.gravity, p.mass);
        let mut a_spec = [[0.0; NX]; NX];
        let mut b_spec = [[0.0; NU]; NX];
        for k in 0..6 {
            a_spec[2 * k][2 * k + 1] = 1.0;
        }
        a_spec[X_RATE][THETA] = -g;
        a_spec[X_RATE][X_RATE] = -p.drag / m;
        a_spec[Y_RATE][PHI] = g;
        a_spec[Y_RATE][Y_RATE] = -p.drag / m;
        a_spec[Z_RATE][Z_RATE] = -p.drag / m;
        b_spec[Z_RATE][0] = 1.0 / m;
        b_spec[THETA_RATE][1] = 1.0 / p.iyy;
        b_spec[PHI_RATE][2] = 1.0 / p.ixx;
        b_spec[PSI_RATE][3] = 1.0 / p.izz;
        // (m g)/m vs g differs by at most one rounding: 2 ulp of 9.81.
        for i in 0..NX {
            for j in 0..NX {
                assert!((a[i][j] - a_spec[i][j]).abs() <= 4e-15, "A[{i}][{j}]");
            }
            for j in 0..NU {
                assert_eq!(b[i][j], b_spec[i][j], "B[{i}][{j}]");
            }
        }
    }

    #[test]
    fn rotor_mapping_round_trips_and_bounds_are_the_rotor_box() {
        let p = QuadrotorParams::default();
        let f = [1.1, 0.9, 1.3, 0.7];
        let back = p.rotor_forces_from_inputs(&p.inputs_from_rotor_forces(&f));
        for i in 0..4 {
            assert!((back[i] - f[i]).abs() <= 1e-12);
        }
        let hover_f = p.rotor_forces_from_inputs(&p.hover_input());
        let mg = p.hover_thrust();
        assert!(hover_f.iter().all(|v| (v - mg / 4.0).abs() <= 1e-15));
        // Every corner of the input box keeps each rotor in [0, m g/2] (the box's definition).
        let (lo, hi) = (p.input_lower(), p.input_upper());
        for corner in 0..16u32 {
            let u: [f64; NU] =
                core::array::from_fn(|i| if corner >> i & 1 == 1 { hi[i] } else { lo[i] });
            for fi in p.rotor_forces_from_inputs(&u) {
                assert!((-1e-12..=mg / 2.0 + 1e-12).contains(&fi), "{corner}: {fi}");
            }
        }
        // The printed, rounded values of method §3.2.
        assert!((hi[0] - 6.887).abs() < 5e-4 && (lo[0] - 2.296).abs() < 5e-4);
        assert!((hi[1] - 0.129).abs() < 5e-4 && (hi[3] - 0.0439).abs() < 5e-5);
    }

    #[test]
    fn clamp_input_lands_in_box() {
        let p = QuadrotorParams::default();
        let u = p.clamp_input(&[100.0, -1.0, 1.0, 0.0]);
        assert_eq!(
            u,
            [
                p.input_upper()[0],
                p.input_lower()[1],
                p.input_upper()[2],
                0.0
            ]
        );
    }
}
