//! Benchmark: the k = 0 quadrotor QP of method §3.1 (12 variables, box constraints) solved by the
//! FGM variants (f64 and f32, one whole control step each) and, in the same run, by OSQP and
//! Clarabel to a relative cost gap of 1e-6. Prints the median time of each and the ratios.
//!
//! Run: `cargo bench -p mpc_node --bench qp_solvers`. Every solver starts cold (method §7: at k = 0
//! every solver starts cold); OSQP is set up once and re-solved from a cold start each time
//! (warm_start off), with its termination checked every iteration.

use fgmpc::report::{self, Variant, VARIANTS};
use mpc_core::controller::Settings;
use mpc_core::design::{Design, Preconditioner, QpInstance};
use mpc_core::real::Real;
use nalgebra::DVector;
use std::hint::black_box;

/// Smallest FGM iteration count (of a variant, precision R) whose k = 0 plan reaches `gap`.
fn iterations_for<R: Real>(
    design: &Design,
    scenario: &mpc_core::design::quadrotor::Scenario,
    v: Variant,
    j_star: f64,
    gap: f64,
) -> Option<u32> {
    let reaches = |i: u32| {
        (report::solve_k0::<R>(design, scenario, v.settings(i)).cost - j_star) / j_star <= gap
    };
    let mut hi = 1;
    while !reaches(hi) {
        hi *= 2;
        if hi > 1 << 16 {
            return None;
        }
    }
    let mut lo = 0;
    // Gaps are not monotone in the iteration count (method §2.7); report the first count in the
    // last doubling interval that reaches the goal.
    while lo + 1 < hi {
        let mid = (lo + hi) / 2;
        if reaches(mid) {
            hi = mid
        } else {
            lo = mid
        }
    }
    Some(hi)
}

/// Bench-grade timing of one whole control step: 41 batches of 2000 steps.
fn time_fgm<R: Real>(
    design: &Design,
    scenario: &mpc_core::design::quadrotor::Scenario,
    settings: Settings<R>,
) -> f64 {
    report::time_k0(design, scenario, settings, 41, 2000)
}

fn osqp_problem(qp: &QpInstance, eps: f64) -> osqp::Problem {
    let n = qp.hessian.nrows();
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|i| qp.hessian.row(i).iter().copied().collect())
        .collect();
    let p = osqp::CscMatrix::from(&rows).into_upper_tri();
    let eye: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    let a = osqp::CscMatrix::from(&eye);
    let settings = osqp::Settings::default()
        .eps_abs(eps)
        .eps_rel(eps)
        .verbose(false)
        .warm_start(false)
        .polish(true)
        .check_termination(Some(1))
        .max_iter(100_000);
    osqp::Problem::new(
        p,
        qp.linear.as_slice(),
        a,
        qp.lower.as_slice(),
        qp.upper.as_slice(),
        &settings,
    )
    .expect("osqp setup")
}

fn osqp_solve(prob: &mut osqp::Problem) -> DVector<f64> {
    match prob.solve() {
        osqp::Status::Solved(s) | osqp::Status::SolvedInaccurate(s) => {
            DVector::from_row_slice(s.x())
        }
        _ => panic!("osqp did not solve the quadrotor QP"),
    }
}

fn main() {
    let (plain, scenario) = report::quadrotor(Preconditioner::None);
    let (jacobi, _) = report::quadrotor(Preconditioner::Jacobi);
    let qp = report::k0_qp(&plain, &scenario);
    let (_, j_star) = report::exact_k0(&plain, &scenario).expect("oracle");
    let goal = 1e-6;
    let gap = |z: &DVector<f64>| (qp.cost(z) - j_star) / j_star;
    println!("k = 0 quadrotor QP (method §3.1), n = 12, J* = {j_star:.12}; goal: relative cost gap ≤ {goal:e}");
    println!("times: median µs per solve on this machine, one process, cold start\n");
    println!("{:<52} {:>7} {:>11} {:>10}", "solver", "iter", "gap", "µs");

    let mut rows: Vec<(String, f64)> = vec![];
    let mut fgm_best = (String::new(), f64::INFINITY);
    for v in VARIANTS {
        let design = if v.preconditioner == Preconditioner::None {
            &plain
        } else {
            &jacobi
        };
        for precision in ["f64", "f32"] {
            let iters = if precision == "f64" {
                iterations_for::<f64>(design, &scenario, v, j_star, goal)
            } else {
                iterations_for::<f32>(design, &scenario, v, j_star, goal)
            };
            let Some(i) = iters else {
                println!(
                    "{:<52} {:>7} {:>11} {:>10}",
                    format!("{} ({precision})", v.name),
                    "-",
                    "not reached",
                    "-"
                );
                continue;
            };
            let (g, t) = if precision == "f64" {
                (
                    report::solve_k0::<f64>(design, &scenario, v.settings(i)).cost,
                    time_fgm::<f64>(design, &scenario, v.settings(i)),
                )
            } else {
                (
                    report::solve_k0::<f32>(design, &scenario, v.settings(i)).cost,
                    time_fgm::<f32>(design, &scenario, v.settings(i)),
                )
            };
            let name = format!("{} ({precision})", v.name);
            println!(
                "{:<52} {:>7} {:>11.2e} {:>10.3}",
                name,
                i,
                (g - j_star) / j_star,
                t
            );
            if t < fgm_best.1 {
                fgm_best = (name, t);
            }
        }
    }
    // With the finish, fewer FGM iterations mean more active-set rounds: scan for the fastest.
    println!("\nFGM + Jacobi + active-set finish by FGM iteration count (whole control step;");
    println!(" 0 iterations = the active-set finish alone from U = 1⊗u(k−1), not counted as FGM):");
    println!(
        "{:<52} {:>7} {:>7} {:>11} {:>10}",
        "", "iter", "rounds", "gap", "µs"
    );
    let polished = VARIANTS[2];
    for precision in ["f64", "f32"] {
        for i in [0u32, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30, 60] {
            let (solve, t) = if precision == "f64" {
                (
                    report::solve_k0::<f64>(&jacobi, &scenario, polished.settings(i)),
                    time_fgm::<f64>(&jacobi, &scenario, polished.settings(i)),
                )
            } else {
                (
                    report::solve_k0::<f32>(&jacobi, &scenario, polished.settings(i)),
                    time_fgm::<f32>(&jacobi, &scenario, polished.settings(i)),
                )
            };
            let g = (solve.cost - j_star) / j_star;
            let name = format!("{} ({precision})", polished.name);
            println!(
                "{:<52} {:>7} {:>7} {:>11.2e} {:>10.3}",
                name, i, solve.polish_rounds, g, t
            );
            // Zero iterations is the active-set finish alone: shown, but not an FGM result.
            if i > 0 && g <= goal && t < fgm_best.1 {
                fgm_best = (format!("{name}, {i} iterations"), t);
            }
        }
    }

    // OSQP: tighten eps until the solution reaches the goal.
    let mut eps = 1e-4;
    let (mut prob, mut z) = loop {
        let mut prob = osqp_problem(&qp, eps);
        let z = osqp_solve(&mut prob);
        if gap(&z) <= goal || eps < 1e-12 {
            break (prob, z);
        }
        eps /= 10.0;
    };
    let t_osqp = report::median_us(41, 200, || {
        z = osqp_solve(&mut prob);
    });
    println!(
        "\n{:<52} {:>7} {:>11.2e} {:>10.3}",
        format!("OSQP 0.6 (eps {eps:e}, polish, check every iter)"),
        "-",
        gap(&z),
        t_osqp
    );
    let t_osqp_setup = report::median_us(21, 50, || {
        let mut p = osqp_problem(&qp, eps);
        black_box(osqp_solve(&mut p));
    });
    println!(
        "{:<52} {:>7} {:>11} {:>10.3}",
        "OSQP 0.6 setup + solve", "-", "", t_osqp_setup
    );
    rows.push(("OSQP".into(), t_osqp));

    let mut zc = DVector::zeros(12);
    let t_clarabel = report::median_us(21, 50, || {
        zc = mpc_core::oracle::box_qp(&qp.hessian, &qp.linear, &qp.lower, &qp.upper)
            .expect("clarabel");
    });
    println!(
        "{:<52} {:>7} {:>11.2e} {:>10.3}",
        "Clarabel 0.11 (setup + solve, tol 1e-12)",
        "-",
        gap(&zc),
        t_clarabel
    );
    rows.push(("Clarabel".into(), t_clarabel));

    println!(
        "\nfastest FGM (≥ 1 iteration) reaching {goal:e}: {} at {:.3} µs",
        fgm_best.0, fgm_best.1
    );
    for (name, t) in rows {
        println!("  speed-up over {name}: {:.1}×", t / fgm_best.1);
    }
    println!("goals: ≥ 10× over OSQP, ≥ 100× over Clarabel");
}
