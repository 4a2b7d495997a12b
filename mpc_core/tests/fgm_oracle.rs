//! Property tests of the FGM against an independent oracle (Clarabel) on random strongly convex
//! box-constrained QPs.

use mpc_core::oracle;

use mpc_core::fgm::{self, BoxQp, FgmSettings, FgmWork, PolishOutcome, PolishWork};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// A random QP: H = Mᵀ M + δ I (κ up to ~1e3), f, and a box that is finite or one-sided.
#[derive(Debug, Clone)]
struct RandomQp {
    h: DMatrix<f64>,
    f: DVector<f64>,
    lb: DVector<f64>,
    ub: DVector<f64>,
}

fn random_qp() -> impl Strategy<Value = RandomQp> {
    (1usize..=12).prop_flat_map(|n| {
        (
            prop::collection::vec(-1.0f64..1.0, n * n),
            prop::collection::vec(-5.0f64..5.0, n),
            prop::collection::vec((-2.0f64..0.5, 0.1f64..3.0, 0u8..6), n),
            1e-3f64..1.0,
        )
            .prop_map(move |(m, f, boxes, delta)| {
                let m = DMatrix::from_row_slice(n, n, &m);
                let h = m.transpose() * &m + DMatrix::identity(n, n) * delta;
                let h = (&h + h.transpose()) * 0.5;
                let lb = DVector::from_fn(n, |i, _| {
                    if boxes[i].2 == 0 {
                        f64::NEG_INFINITY
                    } else {
                        boxes[i].0
                    }
                });
                let ub = DVector::from_fn(n, |i, _| {
                    if boxes[i].2 == 1 {
                        f64::INFINITY
                    } else {
                        boxes[i].0 + boxes[i].1
                    }
                });
                RandomQp {
                    h,
                    f: DVector::from_vec(f),
                    lb,
                    ub,
                }
            })
    })
}

fn constants(h: &DMatrix<f64>) -> (f64, f64) {
    let (mu, l) = mpc_core::design::bounds::spectrum(h);
    (1.0 / l, (l.sqrt() - mu.sqrt()) / (l.sqrt() + mu.sqrt()))
}

fn cost(q: &RandomQp, z: &DVector<f64>) -> f64 {
    0.5 * z.dot(&(&q.h * z)) + q.f.dot(z)
}

/// Runs the FGM from the origin projected, `iterations` steps, optionally polished.
fn run(q: &RandomQp, iterations: u32, polish: u32) -> (DVector<f64>, Option<PolishOutcome>) {
    let n = q.f.len();
    let (step, c) = constants(&q.h);
    let h: Vec<f64> = q.h.transpose().as_slice().to_vec(); // row-major (symmetric anyway)
    let inv: Vec<f64> =
        q.h.clone()
            .cholesky()
            .unwrap()
            .inverse()
            .transpose()
            .as_slice()
            .to_vec();
    let qp = BoxQp::new(n, &h, step, c)
        .unwrap()
        .with_inverse(&inv)
        .unwrap();
    let (mut z, mut w, mut g) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let settings = FgmSettings {
        max_iterations: iterations,
        tolerance: 1e-13,
    };
    fgm::solve(
        &qp,
        q.f.as_slice(),
        q.lb.as_slice(),
        q.ub.as_slice(),
        &mut z,
        &mut FgmWork {
            w: &mut w,
            gradient: &mut g,
        },
        &settings,
    );
    let mut outcome = None;
    if polish > 0 {
        let mut buf = vec![0.0; PolishWork::<f64>::len(n)];
        let (factor, rest) = buf.split_at_mut(n * n);
        let (unconstrained, rest) = rest.split_at_mut(n);
        let (candidate, rest) = rest.split_at_mut(n);
        let (multipliers, start) = rest.split_at_mut(n);
        let stats = fgm::polish(
            &qp,
            q.f.as_slice(),
            q.lb.as_slice(),
            q.ub.as_slice(),
            &mut z,
            &mut PolishWork {
                factor,
                unconstrained,
                candidate,
                multipliers,
                start,
            },
            polish,
        );
        outcome = Some(stats.outcome);
    }
    (DVector::from_vec(z), outcome)
}

fn in_box(q: &RandomQp, z: &DVector<f64>) -> bool {
    (0..z.len()).all(|i| z[i] >= q.lb[i] && z[i] <= q.ub[i])
}

fn kkt_residual(q: &RandomQp, z: &DVector<f64>) -> f64 {
    let g = &q.h * z + &q.f;
    let mut worst: f64 = 0.0;
    for i in 0..z.len() {
        let r = if z[i] <= q.lb[i] {
            (-g[i]).max(0.0)
        } else if z[i] >= q.ub[i] {
            g[i].max(0.0)
        } else {
            g[i].abs()
        };
        worst = worst.max(r);
    }
    worst
}

proptest! {
    // A fixed seed: the cases are the same on every run, so the oracle (Clarabel at 1e-12) cannot
    // fail on a case no earlier run met (one random case once ended in InsufficientProgress).
    #![proptest_config(ProptestConfig {
        cases: 96,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_f9c0),
        ..ProptestConfig::default()
    })]

    #[test]
    fn fgm_to_convergence_matches_clarabel(q in random_qp()) {
        let oracle = oracle::box_qp(&q.h, &q.f, &q.lb, &q.ub).unwrap();
        let j_star = cost(&q, &oracle);
        let (z, _) = run(&q, 20_000, 0);
        prop_assert!(in_box(&q, &z));
        let gap = (cost(&q, &z) - j_star) / j_star.abs().max(1.0);
        // ≤ 1e-8 relative cost (the oracle acceptance bound); Clarabel itself is accurate to ~1e-10.
        prop_assert!(gap <= 1e-8, "gap {gap:e}");
        // KKT at the FGM solution: the gradient vanishes on free variables and points into the
        // box at active bounds. Scale: |H|·|z| + |f|.
        let scale = 1.0 + q.h.abs().max() * z.amax() + q.f.amax();
        prop_assert!(kkt_residual(&q, &z) <= 1e-6 * scale, "kkt {:e}", kkt_residual(&q, &z));
    }

    #[test]
    fn every_iterate_stays_in_the_box(q in random_qp(), k in 0u32..40) {
        let (z, _) = run(&q, k, 0);
        prop_assert!(in_box(&q, &z));
    }

    #[test]
    fn polish_is_exact_and_never_worse(q in random_qp(), k in 1u32..30) {
        let (z_fgm, _) = run(&q, k, 0);
        let (z, outcome) = run(&q, k, 64);
        prop_assert!(in_box(&q, &z));
        prop_assert!(cost(&q, &z) <= cost(&q, &z_fgm) + 1e-12 * cost(&q, &z_fgm).abs().max(1.0));
        // A primal active-set method on ≤ 12 bounds terminates well within 64 rounds.
        prop_assert_eq!(outcome, Some(PolishOutcome::Optimal));
        {
            let oracle = oracle::box_qp(&q.h, &q.f, &q.lb, &q.ub).unwrap();
            let j_star = cost(&q, &oracle);
            prop_assert!((cost(&q, &z) - j_star) / j_star.abs().max(1.0) <= 1e-9);
            prop_assert!(kkt_residual(&q, &z) <= 1e-9 * (1.0 + q.h.abs().max() * z.amax() + q.f.amax()));
        }
    }

    #[test]
    fn projection_is_idempotent_and_lands_in_the_box(q in random_qp(), v in prop::collection::vec(-10.0f64..10.0, 12)) {
        let n = q.f.len();
        let mut z = v[..n].to_vec();
        fgm::project(&mut z, q.lb.as_slice(), q.ub.as_slice());
        prop_assert!(in_box(&q, &DVector::from_vec(z.clone())));
        let mut again = z.clone();
        fgm::project(&mut again, q.lb.as_slice(), q.ub.as_slice());
        prop_assert_eq!(z, again);
    }
}
