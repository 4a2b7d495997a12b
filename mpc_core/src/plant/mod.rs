//! Plant models of the paper's two examples, the single source of truth for the simulator, the
//! controller design and the firmware's code generation.
//!
//! - [`quadrotor`]: the nonlinear quadrotor of Section V (eqs 18–29, method §3.1), time in seconds.
//! - [`ph`]: the pH neutralisation CSTR of Section VI (eqs 41–45, method §3.2), time in minutes.
//!
//! A user's own linear plant ([`PlantKind::Linear`]) has no module here: its model is the
//! `model:` block of the controller configuration (`design::config::ModelConfig::Linear`),
//! simulated by `sim::LinearPlant` on the discretisation the design uses.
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
    /// A linear plant given by the `model:` block of a controller configuration (no built-in
    /// model or controller: a configuration file is required).
    Linear,
}

impl PlantKind {
    /// Every kind, in the order of their names in messages.
    pub const ALL: [Self; 3] = [Self::Quadrotor, Self::Ph, Self::Linear];

    /// `quadrotor`, `ph` or `linear`, or `None` for any other name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "quadrotor" => Some(Self::Quadrotor),
            "ph" => Some(Self::Ph),
            "linear" => Some(Self::Linear),
            _ => None,
        }
    }

    /// Parses `quadrotor`, `ph` or `linear`.
    ///
    /// # Errors
    /// Any other name, quoted in the message.
    #[cfg(feature = "std")]
    pub fn parse(name: &str) -> Result<Self, std::string::String> {
        Self::from_name(name).ok_or_else(|| {
            std::format!("unknown plant {name:?} (expected quadrotor, ph or linear)")
        })
    }

    /// `quadrotor`, `ph` or `linear`: also the default namespace `/quadrotor`, `/ph`, `/linear`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Quadrotor => "quadrotor",
            Self::Ph => "ph",
            Self::Linear => "linear",
        }
    }
}
