//! Offline design of the fuzzy multi-model MPC (paper Section VI, method §3.3): fuzzy c-means
//! centres, local linearisations, triangular memberships, one condensed QP per local model
//! split into its tracking and move-penalty parts, and the plain runtime data
//! ([`FuzzyBuffers`] → [`crate::fuzzy::FuzzyData`]).
//!
//! **The pH design (method §3.2–3.3).**
//! - *Operating data*: the steady-state titration curve over the whole input range
//!   `0 ≤ qB ≤ 0.5`, in the plane (qB, pH) normalised to the unit square and resampled at equal
//!   arc length ([`ph_operating_data`]). Uniform samples in qB would give the steep part of the
//!   curve (pH 4.2 → 6.4 within 0.05 L/min) a handful of points and no centre; equal arc length
//!   weighs every part of the curve by how much it moves the operating point.
//! - *Centres*: [`fuzzy_c_means`] with fuzzifier 2 and a deterministic start (data points at
//!   evenly spaced indices); the centres' qB coordinates are the operating points.
//! - *Local models*: the Jacobians of eqs 42–45 at each centre's steady state, discretised by ZOH
//!   at Ts = 0.5 min (the ODE's time unit is the minute). In the velocity form (method §2.1) the
//!   operating point's offsets cancel, so every local model takes the same measured Δx and y.
//! - *Scheduling variable*: the pH, taken as `φ = (1 − α)·pH(k) + α·pHʳ` with α = ½, the
//!   midpoint of the move about to be made. The plant's nonlinearity sits almost entirely in the
//!   output map (the state matrix is `−(qA+qB)/V·I` everywhere), so the pH is what tells which
//!   linearisation is valid. Scheduling on the measured pH alone (α = 0, the classical choice)
//!   uses the gain where the move starts, which for a move into the steep part is far too low:
//!   7.3 → 5.5 then overshoots by 68 % of the step; at α = ½ the overshoot is 34 %, at α = 1 7 %
//!   but with twice the IAE on the large steps (measured with [`crate::sim::closed_loop`]).
//! - *Memberships*: triangles peaking at each centre's steady-state pH, feet at the neighbouring
//!   peaks, shoulders beyond the outer ones: a partition of unity (eq 39), normalised anyway.
//! - *Move weight (eqs 46–47)*: `λʲ = ωʲ · gainⱼ²` exactly as method §3.3, `gainⱼ = Cⱼ(I − Aⱼ)⁻¹Bⱼ`.
//!   The paper gives no output weight; only its ratio to λ matters, and we use Q_y = 10 (with
//!   Q_y = 1 both the fuzzy and a single linear MPC are so cautious that the plant's
//!   nonlinearity hardly shows). [`FuzzyConfig::rate_weight_scale`] ρ (λ = ωʲ ρ gainⱼ², default
//!   1) stays available for tuning; Q_y = 10, ρ = 1 has the same minimiser as Q_y = 1, ρ = 0.1.
//!
//! One file per job, everything re-exported here: `cmeans.rs` (fuzzy c-means,
//! [`fuzzy_c_means`]), `membership.rs` (triangular memberships, [`Memberships`]), `design.rs`
//! (the local QPs: [`FuzzyDesign`], [`FuzzyConfig`], [`local_gain`]), `buffers.rs` (their
//! runtime data, [`FuzzyBuffers`]), `ph.rs` (the pH plant's operating data, local models and
//! designs: [`ph_fuzzy_design`], [`ph_linear_design`]) and `error.rs` ([`FuzzyDesignError`]).
//! The runtime owner on the host is the generic [`crate::law::Runner`] ([`HostFuzzy`]).

mod buffers;
mod cmeans;
mod design;
mod error;
mod membership;
mod ph;

pub use super::host::HostFuzzy;
pub use buffers::FuzzyBuffers;
pub use cmeans::{fuzzy_c_means, ClusterResult};
pub use design::{local_gain, FuzzyConfig, FuzzyDesign, LocalDesign, LocalModels};
pub use error::FuzzyDesignError;
pub use membership::Memberships;
pub use ph::{
    ph_centres, ph_fuzzy_design, ph_linear_design, ph_local_model, ph_operating_data,
    ph_reference_envelope, PH_CLUSTER_MAX_ITERATIONS, PH_CLUSTER_POINTS,
};
