//! Plant models of the paper's two examples, the single source of truth for the simulator, the
//! controller design and the firmware's code generation.
//!
//! - [`quadrotor`]: the nonlinear quadrotor of Section V (eqs 18–29, method §3.1), time in seconds.
//! - [`ph`]: the pH neutralisation CSTR of Section VI (eqs 41–45, method §3.2), time in minutes.
//!
//! Everything here is `no_std`, allocation-free f64 (transcendentals from `libm`): continuous-time
//! right-hand sides, analytic Jacobians, equilibria and the pH output equation. Integration over a
//! sample lives in `sim` (feature `std`).

pub mod ph;
pub mod quadrotor;

pub use ph::PhParams;
pub use quadrotor::QuadrotorParams;

/// Which of the built-in plants a node, a scenario or a bag is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlantKind {
    /// The quadrotor of method §3.1.
    Quadrotor,
    /// The pH reactor of method §3.2.
    Ph,
}

impl PlantKind {
    /// `quadrotor` or `ph`, or `None` for any other name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "quadrotor" => Some(Self::Quadrotor),
            "ph" => Some(Self::Ph),
            _ => None,
        }
    }

    /// Parses `quadrotor` or `ph`.
    ///
    /// # Errors
    /// Any other name, quoted in the message.
    #[cfg(feature = "std")]
    pub fn parse(name: &str) -> Result<Self, std::string::String> {
        Self::from_name(name)
            .ok_or_else(|| std::format!("unknown plant {name:?} (expected quadrotor or ph)"))
    }

    /// `quadrotor` or `ph`: also the default namespace `/quadrotor`, `/ph`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Quadrotor => "quadrotor",
            Self::Ph => "ph",
        }
    }
}
