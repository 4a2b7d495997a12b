//! fgmpc core: condensed linear MPC with integral action, solved online by Nesterov's fast
//! gradient method (FGM), after Novak & Chalupa, "Implementation Aspects of Embedded MPC with
//! Fast Gradient Method". The method, with its corrections to the paper, is `docs/method.md`
//! in the repository (cited here as "method §x.y").
//!
//! # The problem
//!
//! A discrete plant x(k+1) = A x(k) + B u(k), y(k) = C x(k) with NX states, NU inputs and NY
//! outputs is controlled in velocity form: the augmented state x̃(k) = [Δx(k); y(k)] adds
//! integral action, so the loop tracks a constant reference yʳ offset-free (method §2.1). Over a
//! prediction horizon of NP samples with NC ≤ NP free moves Δu(k), …, Δu(k+NC−1) (held at zero
//! after NC), the cost
//!
//! ```text
//! J = Σ_{j=1..NP} ‖y(k+j) − yʳ‖²_Q  +  Σ_{j=0..NC−1} ‖Δu(k+j)‖²_R
//! ```
//!
//! is condensed into a QP in the n = NC·NU *absolute* moves U = [u(k); …; u(k+NC−1)]
//! (method §2.3–2.4), whose only constraints are the input box:
//!
//! ```text
//! minimise  ½ Uᵀ H U + fᵀ U + c      subject to  1⊗u_min ≤ U ≤ 1⊗u_max
//! f = F_Δx Δx(k) + G (yʳ − y(k)) + P u(k−1)
//! ```
//!
//! H, F_Δx, G and P depend only on the model and the weights: they are computed once, offline,
//! in f64 ([`design`], feature `design`), optionally scaled by a diagonal (Jacobi)
//! preconditioner D (U = D z), and handed to the runtime as plain data. Online, each sample
//! costs one matrix-vector product for f and the FGM iterations ([`fgm::solve`]):
//!
//! ```text
//! z_new = clamp(w − (H w + f)/Lh, lb, ub)
//! w     = z_new + c (z_new − z_old),   z_old = z_new,   c = (√Lh − √μ)/(√Lh + √μ)
//! ```
//!
//! with Lh = λ_max(H) and μ = λ_min(H) (method §2.5). Every iterate is inside the box, so the
//! input is usable after any number of iterations; [`fgm::polish`] optionally finishes exactly
//! on the active set the iterations found (method §2.7.2).
//!
//! | symbol | meaning |
//! |---|---|
//! | NX, NU, NY | plant states, inputs, outputs |
//! | NP, NC | prediction and control horizons (NC ≤ NP) |
//! | n = NC·NU | QP variables |
//! | Lh, μ | largest and smallest eigenvalue of H |
//! | c | FGM momentum |
//! | D | diagonal preconditioner (identity for the paper's plain FGM) |
//!
//! # Layers and features
//!
//! Without features the crate is `no_std` and allocates nothing: the FGM ([`fgm`]), the
//! control laws ([`law`]: one trait and one owner; the linear MPC in [`controller`], the fuzzy
//! MPC in [`fuzzy`]) with their status numbering ([`status`]), the Kalman filter ([`kalman`]), the plant
//! models ([`plant`]) and the board link ([`link`]) are what the firmware links. Feature `design`
//! (std + nalgebra) adds the offline design, configuration files and code generation; `sim` the
//! integrators, disturbances and closed loops; `oracle` an independent QP solver (Clarabel) for
//! tests and reports.
//!
//! # Examples
//!
//! A box QP solved by the FGM (no_std API: the caller owns every buffer):
//!
//! ```
//! use mpc_core::fgm::{self, BoxQp, FgmSettings, FgmWork};
//!
//! // minimise ½ zᵀ H z + fᵀ z  subject to  0 ≤ z ≤ 1, H = [[2, 0], [0, 4]], f = [−4, 2]
//! let hessian = [2.0, 0.0, 0.0, 4.0];
//! let (lh, mu) = (4.0_f64, 2.0_f64);
//! let momentum = (lh.sqrt() - mu.sqrt()) / (lh.sqrt() + mu.sqrt());
//! let qp = BoxQp::new(2, &hessian, 1.0 / lh, momentum).unwrap();
//! let (f, lb, ub) = ([-4.0, 2.0], [0.0, 0.0], [1.0, 1.0]);
//! let (mut z, mut w, mut gradient) = ([0.5; 2], [0.0; 2], [0.0; 2]);
//! let mut work = FgmWork { w: &mut w, gradient: &mut gradient };
//! let settings = FgmSettings { max_iterations: 100, tolerance: 1e-12 };
//! let stats = fgm::solve(&qp, &f, &lb, &ub, &mut z, &mut work, &settings);
//! // The unconstrained minimiser is (2, −½); the box clips it to (1, 0).
//! assert!(stats.converged);
//! assert!((z[0] - 1.0).abs() < 1e-9 && z[1].abs() < 1e-9);
//! ```
//!
//! A controller designed from its configuration and stepped once (feature `design`): the
//! paper's quadrotor at its k = 0 scenario, whose bounded optimum has J* = 8.4927705
//! (method §7).
//!
//! ```
//! # #[cfg(feature = "design")] {
//! use mpc_core::design::quadrotor::paper_scenario;
//! use mpc_core::design::{ControllerConfig, HostController, SolverConfig};
//! use mpc_core::plant::QuadrotorParams;
//!
//! let config = ControllerConfig::quadrotor(SolverConfig::default());
//! let design = config.design().unwrap();
//! let buffers = design.buffers::<f64>();
//! let params = QuadrotorParams::default();
//! let s = paper_scenario(&params);
//! let mut controller = HostController::new(&buffers, config.settings(), &s.u_prev).unwrap();
//! let report = controller.step(&s.x0, &QuadrotorParams::output(&s.x0), &s.reference);
//! assert!(report.status.solved());
//! // The applied input u(k) is always inside the input box.
//! let u = controller.input();
//! let (lo, hi) = (buffers.data().unwrap().u_min().to_vec(), buffers.data().unwrap().u_max().to_vec());
//! assert!(u.iter().zip(lo.iter().zip(&hi)).all(|(u, (l, h))| l <= u && u <= h));
//! # }
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

pub mod box_blocks;
pub mod controller;
pub mod decimal;
#[cfg(feature = "design")]
pub mod design;
pub mod fgm;
pub mod fuzzy;
pub mod kalman;
#[cfg(feature = "design")]
pub mod kalman_design;
pub mod law;
pub mod link;
#[cfg(feature = "oracle")]
pub mod oracle;
pub mod plant;
pub mod qp;
pub mod real;
#[cfg(feature = "sim")]
pub mod sim;
pub mod status;
