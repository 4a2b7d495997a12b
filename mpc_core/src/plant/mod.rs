//! Plant models of the paper's two examples, the single source of truth for the simulator, the
//! controller design and the firmware's code generation.
//!
//! - [`quadrotor`]: the nonlinear quadrotor of Section V (eqs 18–29, SPEC 3.1), time in seconds.
//! - [`ph`]: the pH neutralisation CSTR of Section VI (eqs 41–45, SPEC 3.2), time in minutes.
//!
//! Everything here is `no_std`, allocation-free f64 (transcendentals from `libm`): continuous-time
//! right-hand sides, analytic Jacobians, equilibria and the pH output equation. Integration over a
//! sample lives in `sim` (feature `std`).

pub mod ph;
pub mod quadrotor;

pub use ph::PhParams;
pub use quadrotor::QuadrotorParams;
