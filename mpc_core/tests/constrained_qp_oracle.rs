//! The dual active-set solver (`mpc_core::qp`) against Clarabel on the exact slack formulation
//! (method §2.4.3): random strictly convex QPs with random hard and soft rows (dependent and
//! zero rows, more rows than variables, infeasible hard rows, unreachable soft limits), then
//! random small MPC problems (stable and unstable plants) with input boxes, rate bounds and
//! output limits, u(k−1) sometimes so far outside the box that the rate bound makes it
//! unreachable.

use mpc_core::design::constraints::DualQpDesign;
use mpc_core::oracle::{self, OracleError};
use mpc_core::qp::{self, QpSettings, QpStatus, QpWork};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// A random QP with `hard` hard rows first, then soft ones.
#[derive(Debug, Clone)]
struct RandomQp {
    h: DMatrix<f64>,
    f: DVector<f64>,
    a: DMatrix<f64>,
    lo: DVector<f64>,
    hi: DVector<f64>,
    hard: usize,
    penalty: DVector<f64>,
}

/// Row kinds: 0 random, 1 a copy of an earlier row (dependent), 2 a unit row (a bound),
/// 3 zero (only meaningful when its bounds contain 0, or soft).
fn random_qp() -> impl Strategy<Value = RandomQp> {
    (1usize..=8, 0usize..=16, 0usize..=16).prop_flat_map(|(n, hard, soft)| {
        let m = hard + soft;
        (
            prop::collection::vec(-1.0f64..1.0, n * n),
            1e-3f64..1.0,
            prop::collection::vec(-5.0f64..5.0, n),
            prop::collection::vec(-1.0f64..1.0, m * n),
            prop::collection::vec((0u8..8, 0usize..64, 0usize..8), m),
            prop::collection::vec(-1.5f64..1.5, n),
            prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0u8..8, -2.0f64..2.0), m),
            prop::collection::vec(0.05f64..50.0, soft),
            0u8..10,
        )
            .prop_map(
                move |(hm, delta, f, rows, kinds, z0, widths, penalty, infeasible)| {
                    let hm = DMatrix::from_row_slice(n, n, &hm);
                    let h = hm.transpose() * &hm + DMatrix::identity(n, n) * delta;
                    let h = (&h + h.transpose()) * 0.5;
                    let mut a = DMatrix::from_row_slice(m, n, &rows);
                    for r in 0..m {
                        let (kind, earlier, unit) = kinds[r];
                        match kind {
                            1 if r > 0 => {
                                let src = earlier % r;
                                let scale = if earlier % 2 == 0 { 1.0 } else { -2.0 };
                                let copy = a.row(src) * scale;
                                a.row_mut(r).copy_from(&copy);
                            }
                            2 => {
                                a.row_mut(r).fill(0.0);
                                a[(r, unit % n)] = 1.0;
                            }
                            3 if r >= hard => a.row_mut(r).fill(0.0),
                            _ => {}
                        }
                    }
                    // Hard rows contain the point z0, so they are feasible unless broken below;
                    // soft rows get bounds around a random offset (often violated at the optimum).
                    let z0 = DVector::from_vec(z0);
                    let az = &a * &z0;
                    let mut lo = DVector::zeros(m);
                    let mut hi = DVector::zeros(m);
                    for r in 0..m {
                        let (wl, wh, open, offset) = widths[r];
                        let centre = if r < hard { az[r] } else { az[r] + offset };
                        lo[r] = if open == 0 {
                            f64::NEG_INFINITY
                        } else {
                            centre - wl
                        };
                        hi[r] = if open == 1 {
                            f64::INFINITY
                        } else {
                            centre + wh
                        };
                    }
                    // One case in ten: a hard row duplicated with a disjoint interval.
                    let mut hard_rows = hard;
                    if infeasible == 0 && hard >= 1 {
                        let copy = a.row(0).into_owned();
                        a = a.insert_row(hard, 0.0);
                        a.row_mut(hard).copy_from(&copy);
                        let (l0, h0) = (lo[0], hi[0]);
                        let gap = if h0.is_finite() { h0 + 0.5 } else { l0 - 1.5 };
                        lo = lo.insert_row(
                            hard,
                            if h0.is_finite() {
                                gap
                            } else {
                                f64::NEG_INFINITY
                            },
                        );
                        hi = hi.insert_row(hard, if h0.is_finite() { f64::INFINITY } else { gap });
                        hard_rows += 1;
                    }
                    RandomQp {
                        h,
                        f: DVector::from_vec(f),
                        a,
                        lo,
                        hi,
                        hard: hard_rows,
                        penalty: DVector::from_vec(penalty),
                    }
                },
            )
    })
}

/// Two to four random QPs side by side: a QP whose Hessian and rows decouple into blocks,
/// its variables shuffled and its rows interleaved (hard ones first, as the solver wants), so
/// that the design finds the blocks and the runtime solves them one by one.
fn decoupled_qp() -> impl Strategy<Value = (RandomQp, usize)> {
    (prop::collection::vec(random_qp(), 2..=4), any::<u64>()).prop_map(|(parts, seed)| {
        let n: usize = parts.iter().map(|q| q.h.nrows()).sum();
        let mut next = seed | 1;
        let mut rand = move |k: usize| {
            next ^= next << 13;
            next ^= next >> 7;
            next ^= next << 17;
            (next % k as u64) as usize
        };
        // A random permutation of the variables.
        let mut place: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            place.swap(i, rand(i + 1));
        }
        let mut rows: Vec<(bool, usize, usize)> = vec![]; // (soft, part, row)
        for (p, q) in parts.iter().enumerate() {
            for r in 0..q.a.nrows() {
                rows.push((r >= q.hard, p, r));
            }
        }
        for i in (1..rows.len()).rev() {
            rows.swap(i, rand(i + 1));
        }
        rows.sort_by_key(|r| r.0); // hard first, stable: interleaved within each kind
        let m = rows.len();
        let (mut h, mut a) = (DMatrix::zeros(n, n), DMatrix::zeros(m, n));
        let mut f = DVector::zeros(n);
        let (mut lo, mut hi) = (DVector::zeros(m), DVector::zeros(m));
        let mut offset = vec![0; parts.len()];
        for p in 1..parts.len() {
            offset[p] = offset[p - 1] + parts[p - 1].h.nrows();
        }
        for (p, q) in parts.iter().enumerate() {
            for i in 0..q.h.nrows() {
                f[place[offset[p] + i]] = q.f[i];
                for j in 0..q.h.nrows() {
                    h[(place[offset[p] + i], place[offset[p] + j])] = q.h[(i, j)];
                }
            }
        }
        let mut penalty = vec![];
        for (g, &(soft, p, r)) in rows.iter().enumerate() {
            let q = &parts[p];
            for j in 0..q.h.nrows() {
                a[(g, place[offset[p] + j])] = q.a[(r, j)];
            }
            lo[g] = q.lo[r];
            hi[g] = q.hi[r];
            if soft {
                penalty.push(q.penalty[r - q.hard]);
            }
        }
        let hard = rows.iter().filter(|r| !r.0).count();
        let qp = RandomQp {
            h,
            f,
            a,
            lo,
            hi,
            hard,
            penalty: DVector::from_vec(penalty),
        };
        (qp, parts.len())
    })
}

struct Solved {
    z: DVector<f64>,
    multipliers: DVector<f64>,
    report: qp::QpReport<f64>,
}

fn solve(q: &RandomQp, settings: &QpSettings<f64>) -> Solved {
    let design = DualQpDesign::new(&q.h, &q.a, q.hard, &q.penalty).unwrap();
    solve_buffers(q, &design.buffers::<f64>(), settings)
}

fn solve_buffers(
    q: &RandomQp,
    buffers: &mpc_core::design::constraints::DualQpBuffers<f64>,
    settings: &QpSettings<f64>,
) -> Solved {
    let data = buffers.data().unwrap();
    let (n, m) = (q.h.nrows(), q.a.nrows());
    let mut floats = vec![0.0; QpWork::<f64>::floats_len(n)];
    let mut indices = vec![0u16; QpWork::<f64>::indices_len(n, m)];
    let mut work = QpWork::new(&mut floats, &mut indices);
    let mut z = vec![0.0; n];
    let report = qp::solve(
        &data,
        q.f.as_slice(),
        q.lo.as_slice(),
        q.hi.as_slice(),
        &mut z,
        &mut work,
        settings,
    );
    let mut multipliers = vec![0.0; m];
    work.multipliers(&data, &mut multipliers);
    Solved {
        z: DVector::from_vec(z),
        multipliers: DVector::from_vec(multipliers),
        report,
    }
}

/// The KKT conditions of the slack formulation at (z, λ), independently of the solver:
/// stationarity H z + f + Aᵀ λ = 0, λ_r ≥ 0 only at an upper bound (≤ 0 only at a lower one),
/// |λ_r| ≤ ρ_r on soft rows with |λ_r| = ρ_r where the row is violated, hard rows feasible.
/// Returns the largest residual, relative to the problem's scale.
fn kkt_residual(q: &RandomQp, s: &Solved) -> f64 {
    let (z, l) = (&s.z, &s.multipliers);
    let g = &q.h * z + &q.f + q.a.transpose() * l;
    let scale = 1.0 + q.f.amax() + q.h.amax() * z.amax() + (q.a.abs().transpose() * l.abs()).amax();
    let mut worst = g.amax() / scale;
    let az = &q.a * z;
    for r in 0..q.a.nrows() {
        let tol = 1e-9 * (1.0 + az[r].abs());
        let (at_hi, at_lo) = (az[r] >= q.hi[r] - tol, az[r] <= q.lo[r] + tol);
        let complementarity = if l[r] > 0.0 && !at_hi {
            l[r]
        } else if l[r] < 0.0 && !at_lo {
            -l[r]
        } else {
            0.0
        };
        worst = worst.max(complementarity / scale);
        if r < q.hard {
            let v = (az[r] - q.hi[r]).max(q.lo[r] - az[r]).max(0.0);
            worst = worst.max(v / (1.0 + q.hi[r].abs().min(q.lo[r].abs())));
        } else {
            let rho = q.penalty[r - q.hard];
            worst = worst.max((l[r].abs() - rho).max(0.0) / scale);
            let violated = az[r] > q.hi[r] + tol || az[r] < q.lo[r] - tol;
            if violated {
                worst = worst.max((rho - l[r].abs()) / scale);
            }
        }
    }
    worst
}

static ORACLE_FAILURES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn scale_of(q: &RandomQp) -> f64 {
    let finite = |v: &DVector<f64>| {
        v.iter()
            .filter(|x| x.is_finite())
            .fold(0.0f64, |a, x| a.max(x.abs()))
    };
    1.0 + finite(&q.lo).max(finite(&q.hi))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(400), max_global_rejects: 1 << 20, ..ProptestConfig::default() })]

    #[test]
    fn dual_active_set_matches_clarabel(q in random_qp()) {
        let settings = QpSettings { max_iterations: 1000, ..QpSettings::default() };
        check_against_clarabel(&q, &solve(&q, &settings))?;
    }

    /// Decoupled blocks: found by the design, solved one by one, the same optimum as Clarabel
    /// on the whole QP and as the dense solve; then warm-started on a perturbed linear term.
    #[test]
    fn decoupled_blocks_match_clarabel_and_the_dense_solve((q, parts) in decoupled_qp(), df in prop::collection::vec(-0.5f64..0.5, 32)) {
        let settings = QpSettings { max_iterations: 1000, ..QpSettings::default() };
        let design = DualQpDesign::new(&q.h, &q.a, q.hard, &q.penalty).unwrap();
        let (n, m) = (q.h.nrows(), q.a.nrows());
        // The design falls back to one dense block when the blocks' workspace would not fit
        // the dense one's (many rows on few variables): that is the other test's QP. (Were
        // blocks never found, proptest would fail on the rejections.)
        prop_assume!(design.blocks.is_some());
        let found = design.blocks.as_ref().map_or(0, Vec::len);
        prop_assert!(found >= parts, "{found} blocks in {parts} parts");
        let blocked = solve_buffers(&q, &design.buffers::<f64>(), &settings);
        check_against_clarabel(&q, &blocked).map_err(|e| TestCaseError::fail(format!("blocked, cold: {e}")))?;
        let dense = solve_buffers(&q, &design.dense_buffers::<f64>(), &settings);
        // Feasible QPs (the blocks converged, as Clarabel did): the dense solve of the whole
        // finds the same unique z. (On infeasible ones the dense solve is not compared: it may
        // stop at its cap, or — a defect of the dense method on some infeasible hard rows,
        // not of the blocks — report convergence with hard rows violated.)
        if blocked.report.status == QpStatus::Converged {
            prop_assert_ne!(dense.report.status, QpStatus::Infeasible);
            if dense.report.status == QpStatus::Converged {
                let dz = (&blocked.z - &dense.z).amax() / (1.0 + dense.z.amax());
                prop_assert!(dz <= 1e-6, "blocked and dense z differ by {dz:e}");
            }
        }
        // Warm start: the same workspace, a new linear term.
        let mut q2 = q.clone();
        for i in 0..n {
            q2.f[i] += df[i % df.len()];
        }
        let buffers = design.buffers::<f64>();
        let data = buffers.data().unwrap();
        // The width a caller may compile the solve for: the blocks' common width, if any.
        let widths: Vec<usize> = design.blocks.iter().flatten().map(|b| b.vars.len()).collect();
        let common = widths.iter().all(|&w| w == widths[0]).then_some(widths[0]);
        prop_assert_eq!(data.uniform_width(), common);
        prop_assert_eq!(design.dense_buffers::<f64>().data().unwrap().uniform_width(), Some(n));
        let mut floats = vec![0.0; QpWork::<f64>::floats_len(n)];
        let mut indices = vec![0u16; QpWork::<f64>::indices_len(n, m)];
        let mut work = QpWork::new(&mut floats, &mut indices);
        let mut z = vec![0.0; n];
        qp::solve(&data, q.f.as_slice(), q.lo.as_slice(), q.hi.as_slice(), &mut z, &mut work, &settings);
        let warm = QpSettings { warm_start: true, ..settings };
        let report = qp::solve(&data, q2.f.as_slice(), q2.lo.as_slice(), q2.hi.as_slice(), &mut z, &mut work, &warm);
        let mut multipliers = vec![0.0; m];
        work.multipliers(&data, &mut multipliers);
        let warm_solved = Solved { z: DVector::from_vec(z), multipliers: DVector::from_vec(multipliers), report };
        check_against_clarabel(&q2, &warm_solved).map_err(|e| TestCaseError::fail(format!("blocked, warm: {e}")))?;
    }
}

fn check_against_clarabel(q: &RandomQp, mine: &Solved) -> Result<(), TestCaseError> {
    match oracle::soft_qp(&q.h, &q.f, &q.a, &q.lo, &q.hi, q.hard, &q.penalty) {
        Err(OracleError::Infeasible) => {
            prop_assert_eq!(
                mine.report.status,
                QpStatus::Infeasible,
                "{:?}",
                mine.report
            );
        }
        Err(e) => {
            // Clarabel stalls on some degenerate instances (parallel rows with equal
            // bounds: no unique multipliers); the solution is then certified by its KKT
            // conditions instead, which are sufficient for this convex problem.
            let failures = ORACLE_FAILURES.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            eprintln!("oracle: {e} ({failures} so far); checking KKT instead");
            prop_assert_eq!(mine.report.status, QpStatus::Converged);
            let kkt = kkt_residual(q, mine);
            prop_assert!(kkt <= 1e-9, "KKT residual {kkt:e}");
        }
        Ok(o) => {
            prop_assert_eq!(
                mine.report.status,
                QpStatus::Converged,
                "{:?} vs {:?}",
                mine.report,
                o.cost
            );
            let rel = (mine.report.cost - o.cost).abs() / o.cost.abs().max(1.0);
            prop_assert!(
                rel <= 1e-6,
                "cost {} vs {} (rel {rel:e})",
                mine.report.cost,
                o.cost
            );
            let scale = scale_of(q);
            prop_assert!(
                mine.report.hard_violation <= 1e-6 * scale,
                "hard {:e}",
                mine.report.hard_violation
            );
            prop_assert!(
                (mine.report.soft_violation - o.soft_violation).abs() <= 1e-6 * scale,
                "soft {:e} vs {:e}",
                mine.report.soft_violation,
                o.soft_violation
            );
            // H ≻ 0 makes z unique.
            let dz = (&mine.z - &o.z).amax() / (1.0 + o.z.amax());
            prop_assert!(dz <= 1e-5, "z differs by {dz:e}");
            let kkt = kkt_residual(q, mine);
            prop_assert!(kkt <= 1e-9, "KKT residual {kkt:e}");
        }
    }
    Ok(())
}

/// The dense method on larger QPs (the decoupled generator's, solved as one block): it never
/// claims convergence at a point that violates a hard row. Case 845 of this deterministic
/// sequence (n = 15, m = 46: nearly parallel hard rows with incompatible bounds) used to end
/// `Converged` with a hard row violated by 0.78 and multipliers of 1e16, a dual ray the pivot
/// test had not recognised; it is `Infeasible` now, as Clarabel says.
#[test]
fn the_dense_method_never_claims_a_violated_point_optimal() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let settings = QpSettings {
        max_iterations: 1000,
        ..QpSettings::default()
    };
    let mut infeasible = 0;
    for case in 0..1000 {
        let (q, _) = decoupled_qp().new_tree(&mut runner).unwrap().current();
        let design = DualQpDesign::new(&q.h, &q.a, q.hard, &q.penalty).unwrap();
        let dense = solve_buffers(&q, &design.dense_buffers::<f64>(), &settings);
        if dense.report.status == QpStatus::Converged {
            assert!(
                dense.report.hard_violation <= 1e-6 * scale_of(&q),
                "case {case}: {:?}",
                dense.report
            );
        }
        infeasible += usize::from(dense.report.status == QpStatus::Infeasible);
    }
    assert!(infeasible > 0, "the sequence has infeasible QPs");
}
