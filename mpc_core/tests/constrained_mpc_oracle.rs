//! The constrained MPC QP of one sample (method §2.4.3) through the whole chain — configuration,
//! condensed rows, right-hand sides from the measurement, dual active-set solve, first-move
//! clamp — against Clarabel on the exact slack formulation, built independently in unscaled U
//! (`common`). Random small plants, stable and unstable, with input boxes, rate bounds, soft
//! output limits on the outputs or on extra rows over the state, random windows and penalties,
//! and u(k−1) sometimes outside the box by more than the rate bound allows to recover in one or
//! several moves.

mod common;

use common::{
    first_move_is_hard_feasible, kkt_residual, oracle_solve, reference_qp, solve_runtime,
    solve_sequence, Sample,
};
use mpc_core::design::config::{ModelConfig, OutputLimitsConfig, TimeDomain};
use mpc_core::design::{ControllerConfig, SolverConfig};
use mpc_core::oracle::OracleError;
use mpc_core::qp::{QpSettings, QpStatus};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Case {
    config: ControllerConfig,
    sample: Sample,
}

fn matrix_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

fn case() -> impl Strategy<Value = Case> {
    (1usize..=4, 1usize..=2, 1usize..=2, 2usize..=10, 1usize..=4).prop_flat_map(
        |(nx, nu, ny, np, nc)| {
            let nc = nc.min(np);
            let nyc_extra = 2usize;
            (
                (
                    prop::collection::vec(-1.0f64..1.0, nx * nx),
                    0.3f64..1.3,
                    prop::collection::vec(-1.0f64..1.0, nx * nu),
                    prop::collection::vec(-1.0f64..1.0, ny * nx),
                    prop::collection::vec(0.1f64..10.0, ny),
                    prop::collection::vec(0.01f64..1.0, nu),
                ),
                (
                    prop::collection::vec((0.1f64..2.0, 0.1f64..2.0, 0u8..6), nu),
                    prop::collection::vec((0.05f64..1.0, 0u8..6), nu),
                    0u8..4,
                    prop::collection::vec((-1.0f64..1.0, 0.0f64..1.5, 0u8..4), ny.max(nyc_extra)),
                    prop::collection::vec(-1.0f64..1.0, nyc_extra * nx),
                    (1usize..=10, 0usize..10, 0.5f64..1e3, 0u8..3),
                ),
                (
                    prop::collection::vec(-0.3f64..0.3, nx),
                    prop::collection::vec(-1.0f64..1.0, nx),
                    prop::collection::vec(-1.0f64..1.0, ny),
                    prop::collection::vec(-1.0f64..1.0, ny),
                    prop::collection::vec((-1.0f64..1.0, 0u8..4, 0.0f64..4.0), nu),
                ),
            )
                .prop_map(move |(plant, limits, meas)| {
                    let (a, radius, b, c, q, r) = plant;
                    let (boxes, rates, rate_kind, outs, cc, (first, span, rho, out_kind)) = limits;
                    let (dx, x, y, reference, up) = meas;
                    let mut a = DMatrix::from_row_slice(nx, nx, &a);
                    let rho_a = spectral_radius(&a);
                    if rho_a > 1e-9 {
                        a *= radius / rho_a;
                    }
                    let b = DMatrix::from_row_slice(nx, nu, &b);
                    let c = DMatrix::from_row_slice(ny, nx, &c);
                    let mut config = ControllerConfig::quadrotor(SolverConfig::default());
                    config.model = ModelConfig::Linear {
                        a: matrix_rows(&a),
                        b: matrix_rows(&b),
                        c: matrix_rows(&c),
                        time: TimeDomain::Discrete,
                    };
                    config.sample_time = 0.1;
                    config.prediction_horizon = np;
                    config.control_horizon = nc;
                    config.output_weights = q;
                    config.input_rate_weights = r;
                    config.input_min = Some(
                        boxes
                            .iter()
                            .map(|&(l, _, k)| if k == 0 { f64::NEG_INFINITY } else { -l })
                            .collect(),
                    );
                    config.input_max = Some(
                        boxes
                            .iter()
                            .map(|&(_, h, k)| if k == 1 { f64::INFINITY } else { h })
                            .collect(),
                    );
                    // Rate bounds: none, or per input (one in six unbounded).
                    config.input_rate_max = (rate_kind != 0).then(|| {
                        rates
                            .iter()
                            .map(|&(d, k)| if k == 0 { f64::INFINITY } else { d })
                            .collect()
                    });
                    // Output limits: none, on the outputs, or on two extra rows over the state.
                    let nyc = if out_kind == 2 { nyc_extra } else { ny };
                    let bound = |i: usize| {
                        let (centre, half, k) = outs[i];
                        let lo = (k != 1).then_some(centre - half);
                        let hi = (k != 2).then_some(centre + half);
                        (lo, hi)
                    };
                    let first = first.min(np);
                    let last = (first + span).min(np);
                    config.output_limits = (out_kind != 0).then(|| {
                        Box::new(OutputLimitsConfig {
                            constrained_outputs: (out_kind == 2)
                                .then(|| matrix_rows(&DMatrix::from_row_slice(nyc_extra, nx, &cc))),
                            min: Some((0..nyc).map(|i| bound(i).0).collect()),
                            max: Some((0..nyc).map(|i| bound(i).1).collect()),
                            window: Some([first, last]),
                            penalty: Some(rho),
                        })
                    });
                    // u(k−1): inside the box, or out by up to 4 rate bounds.
                    let u_prev = DVector::from_fn(nu, |i, _| {
                        let (t, k, out) = up[i];
                        let (lo, hi) = (-boxes[i].0, boxes[i].1);
                        let (lo_open, hi_open) = (boxes[i].2 == 0, boxes[i].2 == 1);
                        let d = rates[i].0;
                        match k {
                            0 => lo + (hi - lo) * 0.5 * (t + 1.0),
                            1 if !hi_open => hi + out * d,
                            2 if !lo_open => lo - out * d,
                            _ => t,
                        }
                    });
                    let x = DVector::from_vec(x);
                    Case {
                        config,
                        sample: Sample {
                            dx: DVector::from_vec(dx),
                            // A measured y off C x (a disturbance absorbed in y).
                            y: &c * &x + DVector::from_vec(y) * 0.2,
                            x,
                            reference: DVector::from_vec(reference),
                            u_prev,
                        },
                    }
                })
                .prop_filter("not only the input box", |c| {
                    c.config.input_rate_max.is_some() || c.config.output_limits.is_some()
                })
        },
    )
}

fn scale(q: &common::ReferenceQp) -> f64 {
    1.0 + q
        .lo
        .iter()
        .chain(q.hi.iter())
        .filter(|x| x.is_finite())
        .fold(0.0f64, |a, x| a.max(x.abs()))
}

proptest! {
    // Cases a configuration refuses (a window no move can influence, an infinite box side
    // where the validation asks for a finite one) are skipped, not counted as failures.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(300),
        max_global_rejects: u32::MAX,
        ..ProptestConfig::default()
    })]

    #[test]
    fn constrained_mpc_matches_clarabel(c in case()) {
        let Ok(design) = c.config.design() else {
            // A window in which a constrained row over the state cannot be influenced.
            prop_assume!(false);
            unreachable!()
        };
        let Ok(Some(cons)) = c.config.constraints(&design) else {
            // A window in which a constrained row over the state cannot be influenced.
            prop_assume!(false);
            unreachable!()
        };
        let q = reference_qp(&design, &cons, &c.sample);
        let settings = QpSettings { max_iterations: 500, ..QpSettings::<f64>::default() };
        let mine = solve_runtime(&design, &cons, &c.sample, &settings);
        first_move_is_hard_feasible(&mine).map_err(TestCaseError::fail)?;
        let r = mine.report.qp;
        match oracle_solve(&q) {
            // The relaxation rule keeps the hard rows feasible.
            Err(OracleError::Infeasible) => prop_assert!(false, "hard rows infeasible"),
            // Clarabel fails on a few degenerate instances (implicit equalities from the
            // relaxation rule); the solution is then certified by its KKT conditions.
            Err(e) => {
                eprintln!("oracle: {e}; checking KKT instead");
                prop_assert_eq!(r.status, QpStatus::Converged, "{:?}", r);
                let kkt = kkt_residual(&design, &cons, &c.sample, &mine);
                prop_assert!(kkt <= 1e-9, "KKT residual {kkt:e}");
            }
            Ok(o) => {
                prop_assert_eq!(r.status, QpStatus::Converged, "{:?}", r);
                let total = o.cost + q.constant;
                let rel = (r.cost - o.cost).abs() / total.abs().max(1.0);
                prop_assert!(rel <= 1e-6, "cost {} vs {} (rel {rel:e})", r.cost + q.constant, total);
                let s = scale(&q);
                prop_assert!(r.hard_violation <= 1e-6 * s, "hard {:e}", r.hard_violation);
                prop_assert!((r.soft_violation - o.soft_violation).abs() <= 1e-6 * s,
                    "soft {:e} vs {:e}", r.soft_violation, o.soft_violation);
                let du = (&mine.u - &o.z).amax() / (1.0 + o.z.amax());
                // Clarabel's point is only as accurate as its cost: ‖ΔU‖ ≲ √(2 ΔJ / λ_min(H)).
                // Where the two differ by more than 1e-4, ours must be the certified optimum
                // instead: its KKT residual at most 1e-9, its objective (evaluated here on the
                // independently built QP) no higher than Clarabel's point's, and Clarabel's point
                // within the strong convexity bound of it, ‖z − U*‖ ≤ √(2 (J(z) − J(U*)) / λ_min(H))
                // (the penalised objective is λ_min(H)-strongly convex), its hard rows met to 1e-9.
                if du > 1e-4 {
                    let kkt = kkt_residual(&design, &cons, &c.sample, &mine);
                    prop_assert!(kkt <= 1e-9, "U differs by {du:e}, KKT residual {kkt:e}");
                    let (j_ours, _, _) = q.evaluate(&mine.u);
                    let (j_clarabel, clarabel_hard, _) = q.evaluate(&o.z);
                    let slack = 1e-12 * (1.0 + j_clarabel.abs());
                    prop_assert!(j_ours <= j_clarabel + slack,
                        "U differs by {du:e}; objective {j_ours} against Clarabel's {j_clarabel}");
                    prop_assert!(clarabel_hard <= 1e-9, "U differs by {du:e}; Clarabel's hard rows off by {clarabel_hard:e}");
                    let lambda_min = q.h.clone().symmetric_eigen().eigenvalues.min();
                    let bound = (2.0 * (j_clarabel - j_ours + slack) / lambda_min).sqrt();
                    let distance = (&mine.u - &o.z).norm();
                    prop_assert!(distance <= bound,
                        "U differs by {du:e}: ‖ΔU‖ = {distance:e} beyond the strong convexity bound {bound:e}");
                }
            }
        }
    }

    #[test]
    fn f32_solves_the_same_qp(c in case()) {
        let Ok(design) = c.config.design() else {
            // A window in which a constrained row over the state cannot be influenced.
            prop_assume!(false);
            unreachable!()
        };
        let Ok(Some(cons)) = c.config.constraints(&design) else {
            prop_assume!(false);
            unreachable!()
        };
        let q = reference_qp(&design, &cons, &c.sample);
        let settings = QpSettings { max_iterations: 500, ..QpSettings::<f32>::default() };
        let mine = solve_runtime(&design, &cons, &c.sample, &settings);
        // Exact in f32 too.
        first_move_is_hard_feasible(&mine).map_err(TestCaseError::fail)?;
        // The reference cost: Clarabel's, or where Clarabel fails the f64 solve's, certified by
        // its KKT conditions.
        let o_cost = match oracle_solve(&q) {
            Ok(o) => o.cost,
            Err(OracleError::Infeasible) => return Err(TestCaseError::fail("hard rows infeasible")),
            Err(e) => {
                eprintln!("oracle: {e}; checking the f64 solve's KKT instead");
                let r64 = solve_runtime(&design, &cons, &c.sample, &QpSettings { max_iterations: 500, ..QpSettings::<f64>::default() });
                let kkt = kkt_residual(&design, &cons, &c.sample, &r64);
                prop_assert!(kkt <= 1e-9, "KKT residual {kkt:e}");
                q.evaluate(&r64.u).0
            }
        };
        let r = mine.report.qp;
        prop_assert!(r.status == QpStatus::Converged || r.status == QpStatus::IterationLimit, "{:?}", r);
        if r.status == QpStatus::Converged {
            // The f32 plan, evaluated in f64: optimal up to the f32 rounding of the data, i.e.
            // relative to the size of the objective's terms and of the penalty's.
            let (cost, _, _) = q.evaluate(&mine.u);
            let rho: f64 = q.penalty.iter().sum();
            let tolerance = 1e-4 * (1.0 + o_cost.abs() + q.constant.abs()) + 1e-5 * rho * scale(&q);
            prop_assert!((cost - o_cost).abs() <= tolerance, "cost {} vs {}", cost + q.constant, o_cost + q.constant);
        }
    }

    #[test]
    fn warm_starts_reach_the_cold_optimum(c in case(), step in prop::collection::vec(-0.2f64..0.2, 8)) {
        let Ok(design) = c.config.design() else {
            prop_assume!(false);
            unreachable!()
        };
        let Ok(Some(cons)) = c.config.constraints(&design) else {
            prop_assume!(false);
            unreachable!()
        };
        // The next sample: the state moved, u(k−1) is the first move just applied.
        let first = solve_runtime(&design, &cons, &c.sample, &QpSettings::<f64>::default());
        let mut next = c.sample.clone();
        next.dx = next.dx.map_with_location(|i, _, v| v + step[i % step.len()]);
        next.y = next.y.map_with_location(|i, _, v| v + step[(i + 3) % step.len()]);
        next.u_prev = DVector::from_vec(first.first_move.clone());
        let samples = [c.sample.clone(), next];
        let cold = QpSettings { max_iterations: 500, ..QpSettings::<f64>::default() };
        let warm = QpSettings { warm_start: true, ..cold };
        let a = solve_sequence(&design, &cons, &samples, &cold);
        let b = solve_sequence(&design, &cons, &samples, &warm);
        let (a, b) = (&a[1].report.qp, &b[1].report.qp);
        prop_assert_eq!(a.status, QpStatus::Converged);
        prop_assert_eq!(b.status, QpStatus::Converged);
        let scale = 1.0 + a.cost.abs() + a.objective.abs();
        prop_assert!((a.cost - b.cost).abs() <= 1e-8 * scale, "cold {} warm {}", a.cost, b.cost);
    }

    #[test]
    fn a_capped_solve_still_returns_a_hard_feasible_first_move(c in case(), cap in 0u32..4) {
        let Ok(design) = c.config.design() else {
            // A window in which a constrained row over the state cannot be influenced.
            prop_assume!(false);
            unreachable!()
        };
        let Ok(Some(cons)) = c.config.constraints(&design) else {
            prop_assume!(false);
            unreachable!()
        };
        for mine in [
            solve_runtime(&design, &cons, &c.sample, &QpSettings { max_iterations: cap, ..QpSettings::<f64>::default() }),
            solve_runtime(&design, &cons, &c.sample, &QpSettings { max_iterations: cap, ..QpSettings::<f32>::default() }),
        ] {
            prop_assert!(mine.report.qp.iterations <= cap);
            first_move_is_hard_feasible(&mine).map_err(TestCaseError::fail)?;
        }
    }
}
