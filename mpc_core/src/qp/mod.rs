//! Constrained QPs beyond the input box (method §2.4.3): a dual active-set solver with hard and
//! exactly penalised soft rows ([`dual`]), and the MPC's rows — input box, input-rate bounds and
//! soft output limits — with their right-hand sides formed from the measurement ([`mpc`]).
//!
//! no_std, no allocation, generic over [`crate::real::Real`]; the constant data is computed
//! offline in f64 (`design::constraints`, feature `design`) and borrowed as plain slices. The
//! box-only path ([`crate::fgm`], [`crate::controller`]) does not use this module.

pub mod dual;
pub mod mpc;

pub use dual::{
    evaluate, solve, DualQp, DualQpParts, Evaluation, QpReport, QpSettings, QpStatus, QpWork,
};
pub use mpc::{MpcConstraintParts, MpcConstraints, MpcMeasurement, MpcReport, MpcWork};
