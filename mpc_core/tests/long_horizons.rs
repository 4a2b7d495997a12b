//! The condensed Hessian at long horizons (issue 13 §3): formed in the basis of absolute moves
//! (H_U = 2 Mᵀ Q̄ M + 2 T⁻ᵀ R̄ T⁻¹, M = L T⁻¹ from the plant's Markov parameters) instead of
//! differencing the huge Lᵀ Q̄ L of the velocity form, it stays ⪰ its R_Δu part; designs that
//! are numerically singular in f64 are refused naming that cause; and the shipped designs are
//! unchanged in the precision the board runs (f32).

use mpc_core::design::condense::{condense, CondensingForm};
use mpc_core::design::predict::move_difference_matrix;
use mpc_core::design::quadrotor::paper_problem;
use mpc_core::design::{ControllerSpec, Design, DesignError, Preconditioner, Problem};
use mpc_core::plant::quadrotor::QuadrotorParams;
use nalgebra::{DMatrix, DVector};

fn quadrotor(np: usize, nc: usize) -> Problem {
    Problem {
        prediction_horizon: np,
        control_horizon: nc,
        ..paper_problem(&QuadrotorParams::default())
    }
}

/// The textbook formula of method §2.4 as the design computed it before: H_U = T⁻ᵀ · 2 (Lᵀ Q̄ L
/// + R̄) · T⁻¹, F_Δx = T⁻ᵀ 2 Lᵀ Q̄ K_Δx, G = −T⁻ᵀ 2 Lᵀ Q̄ (1 ⊗ I), with dense Q̄ and R̄.
fn textbook(d: &Design) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let p = &d.problem;
    let (nx, nu, ny) = (p.model.nx(), p.model.nu(), p.model.ny());
    let (np, nc) = (p.prediction_horizon, p.control_horizon);
    let q_bar = DMatrix::from_fn(np * ny, np * ny, |i, j| {
        if i / ny == j / ny {
            p.output_weight[(i % ny, j % ny)]
        } else {
            0.0
        }
    });
    let r_bar = DMatrix::from_fn(nc * nu, nc * nu, |i, j| {
        if i / nu == j / nu {
            p.input_rate_weight[(i % nu, j % nu)]
        } else {
            0.0
        }
    });
    let t_inv = move_difference_matrix(nu, nc);
    let lt_q = d.l.transpose() * &q_bar * 2.0;
    let h = t_inv.transpose() * (&lt_q * &d.l + &r_bar * 2.0) * &t_inv;
    let h = (&h + h.transpose()) * 0.5;
    let f = t_inv.transpose() * &lt_q * d.k.columns(0, nx);
    let ones = DMatrix::from_fn(np * ny, ny, |i, j| if i % ny == j { 1.0 } else { 0.0 });
    let g = -(t_inv.transpose() * &lt_q * ones);
    (h, f, g)
}

/// 2 T⁻ᵀ R̄ T⁻¹, the Hessian's R_Δu part.
fn rate_part(p: &Problem) -> DMatrix<f64> {
    let (nu, nc) = (p.model.nu(), p.control_horizon);
    let t_inv = move_difference_matrix(nu, nc);
    let r_bar = DMatrix::from_fn(nc * nu, nc * nu, |i, j| {
        if i / nu == j / nu {
            p.input_rate_weight[(i % nu, j % nu)]
        } else {
            0.0
        }
    });
    t_inv.transpose() * r_bar * t_inv * 2.0
}

fn relative(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max() / b.abs().max()
}

fn shipped() -> Vec<(String, Design)> {
    let mut out = vec![];
    for pre in [Preconditioner::Jacobi, Preconditioner::None] {
        let d = Design::new(quadrotor(20, 3), pre).unwrap();
        out.push((format!("quadrotor {pre:?}"), d));
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    for name in ["afti16.yaml", "quadrotor_limited.yaml"] {
        let text = std::fs::read_to_string(root.join(name)).unwrap();
        let ControllerSpec::Linear(c) = ControllerSpec::from_yaml(&text, name).unwrap() else {
            panic!("{name} is a linear controller");
        };
        out.push((name.to_string(), c.design().unwrap()));
    }
    out
}

#[test]
fn shipped_designs_keep_the_textbook_formula_and_the_moves_form_agrees_with_it() {
    for (name, d) in shipped() {
        // Bit-identical to the designs before the long-horizon form existed.
        assert_eq!(d.condensing(), CondensingForm::Textbook, "{name}");
        let (h, f, g) = textbook(&d);
        assert_eq!(d.hessian_u, h, "{name}");
        assert_eq!(d.state_gain_u, f, "{name}");
        assert_eq!(d.error_gain_u, g, "{name}");
        // The form in moves gives the same QP up to rounding, and the board's (f32) data from it
        // would be the same numbers.
        let (h_m, f_m, g_m) = condense(&d.problem, &d.k, &d.l, CondensingForm::Moves);
        assert!(relative(&h_m, &h) < 1e-14, "{name}");
        assert!(relative(&f_m, &f) < 1e-14, "{name}");
        assert!(relative(&g_m, &g) < 1e-14, "{name}");
        let (h, f, g) = (h_m, f_m, g_m);
        // Rounding only: the two forms sum the same Markov parameters in another order.
        assert!(relative(&d.hessian_u, &h) < 1e-14, "{name}");
        assert!(relative(&d.state_gain_u, &f) < 1e-14, "{name}");
        assert!(relative(&d.error_gain_u, &g) < 1e-14, "{name}");
        let scaling = match d.preconditioner {
            Preconditioner::None => DVector::from_element(d.n(), 1.0),
            Preconditioner::Jacobi => h.diagonal().map(|x| 1.0 / x.sqrt()),
        };
        let n = d.n();
        let nu = d.problem.model.nu();
        let scaled = DMatrix::from_fn(n, n, |i, j| scaling[i] * h[(i, j)] * scaling[j]);
        let ones = DMatrix::from_fn(n, nu, |i, j| if i % nu == j { 1.0 } else { 0.0 });
        let p_gain = -(&h * ones);
        // Bit patterns: −0.0 and 0.0 render differently in the generated firmware sources.
        let f32s = |m: &DMatrix<f64>, rows: bool| -> Vec<u32> {
            let mut v = vec![];
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    let s = if rows { scaling[i] } else { 1.0 };
                    v.push(((s * m[(i, j)]) as f32).to_bits());
                }
            }
            v
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let b = d.buffers::<f32>();
        assert_eq!(bits(&b.hessian), f32s(&scaled, false), "{name}: H");
        assert_eq!(bits(&b.state_gain), f32s(&f, true), "{name}: F");
        assert_eq!(bits(&b.error_gain), f32s(&g, true), "{name}: G");
        assert_eq!(bits(&b.input_gain), f32s(&p_gain, true), "{name}: P");
        assert_eq!(
            bits(&b.scaling),
            scaling
                .iter()
                .map(|&x| (x as f32).to_bits())
                .collect::<Vec<_>>(),
            "{name}: D"
        );
        let (mu, lh) = mpc_core::design::bounds::spectrum(&scaled);
        assert_eq!(
            b.inv_lipschitz,
            (1.0 / lh * (1.0 - 4.0 * f32::EPSILON as f64)) as f32
        );
        let momentum = (lh.sqrt() - mu.sqrt()) / (lh.sqrt() + mu.sqrt());
        assert_eq!(b.momentum, momentum as f32, "{name}: momentum");
        let inv = scaled.cholesky().unwrap().inverse();
        let inv = (&inv + inv.transpose()) * 0.5;
        assert_eq!(bits(&b.hessian_inverse), f32s(&inv, false), "{name}: H⁻¹");
    }
}

/// Unoptimised, three eigensolvers on 800 × 800 take minutes: run with `--release`.
#[test]
#[cfg_attr(debug_assertions, ignore = "n = 800: run with cargo test --release")]
fn a_long_horizon_hessian_keeps_its_rate_part() {
    // Np = Nc = 200 (n = 800): Lᵀ Q̄ L reaches 1.5·10¹⁴ there, and differencing it left an
    // error of 4.5·10⁻² in H_U against λ_min(H_U) = 0.081. Formed in U, H_U − 2 T⁻ᵀ R̄ T⁻¹ =
    // 2 Mᵀ Q̄ M is positive semidefinite up to rounding relative to the columns' norms.
    let d = Design::new(quadrotor(200, 200), Preconditioner::Jacobi).unwrap();
    assert_eq!(d.condensing(), CondensingForm::Moves);
    let rate = rate_part(&d.problem);
    let scale = d.scaling.clone();
    let n = d.n();
    // In the design's scaling, where the Gram part's rounding is about ε per entry.
    let gram = DMatrix::from_fn(n, n, |i, j| {
        scale[i] * (d.hessian_u[(i, j)] - rate[(i, j)]) * scale[j]
    });
    let (gram_min, gram_max) = mpc_core::design::bounds::spectrum(&gram);
    assert!(gram_min >= -1e-12 * gram_max, "{gram_min:e} {gram_max:e}");
    // And the whole H_U ⪰ its rate part's λ_min (Weyl), to ε·λ_max(H_U).
    let (h_min, h_max) = mpc_core::design::bounds::spectrum(&d.hessian_u);
    let (r_min, _) = mpc_core::design::bounds::spectrum(&rate);
    assert!(
        h_min >= r_min - f64::EPSILON * h_max,
        "{h_min:e} {r_min:e} {h_max:e}"
    );
    assert!(d.convexity > 0.0 && d.condition_number() < 1.0 / f64::EPSILON);
}

/// Np = Nc = 400 (n = 1600): refused before with "the condensed Hessian is not positive definite
/// (λ_min = −7.4e-11); give R_Δu > 0". It designs now; its Jacobi-scaled λ_min (1.91·10⁻¹²,
/// κ ≈ 1.7·10¹⁴) agrees with the SVD of the Gram factor [Q̄^½ M; R̄^½ T⁻¹] D. Unoptimised, the
/// eigensolvers on 1600 × 1600 take minutes: run with `--release`.
#[test]
#[cfg_attr(debug_assertions, ignore = "n = 1600: run with cargo test --release")]
fn the_quadrotor_designs_at_np_nc_400() {
    let problem = quadrotor(400, 400);
    let d = Design::new(problem.clone(), Preconditioner::Jacobi).unwrap();
    let (nu, ny, np, nc) = (4, 6, 400, 400);
    let m = mpc_core::design::predict::paper_input_matrix(&problem.model, np, nc);
    let t_inv = move_difference_matrix(nu, nc);
    let mut factor = DMatrix::zeros(np * ny + nc * nu, nc * nu);
    for i in 0..np * ny {
        let q = problem.output_weight[(i % ny, i % ny)].sqrt();
        for j in 0..nc * nu {
            factor[(i, j)] = q * m[(i, j)] * d.scaling[j];
        }
    }
    for i in 0..nc * nu {
        for j in 0..nc * nu {
            factor[(np * ny + i, j)] = t_inv[(i, j)] * d.scaling[j];
        }
    }
    let sv = factor.svd(false, false).singular_values;
    let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
    let lambda_min = 2.0 * smin * smin;
    assert!(
        (d.convexity - lambda_min).abs() <= 0.01 * lambda_min,
        "{:e} {lambda_min:e}",
        d.convexity
    );
    let rate = rate_part(&problem);
    let (r_min, _) = mpc_core::design::bounds::spectrum(&rate);
    let (h_min, h_max) = mpc_core::design::bounds::spectrum(&d.hessian_u);
    assert!(h_min >= r_min - f64::EPSILON * h_max);
}

fn refusal(problem: Problem) -> DesignError {
    // Unscaled: the Jacobi scaling would lift the moves only R_Δu holds to a unit diagonal.
    match Design::new(problem, Preconditioner::None) {
        Ok(d) => panic!(
            "designed: λ_min = {:e}, λ_max = {:e}",
            d.convexity, d.lipschitz
        ),
        Err(e) => e,
    }
}

#[test]
fn a_numerically_singular_design_is_refused_naming_the_cause() {
    // Only x weighted: over Np = Nc = 5 the outputs see 5 directions of the 20 moves; the rest
    // is held up by R_Δu = 10⁻²⁰ I alone. Positive definite, κ far beyond 1/ε.
    let mut problem = quadrotor(5, 5);
    problem.output_weight =
        DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    problem.input_rate_weight = DMatrix::identity(4, 4) * 1e-20;
    let e = refusal(problem.clone());
    assert!(
        matches!(
            e,
            DesignError::IllConditioned {
                prediction_horizon: 5,
                control_horizon: 5,
                ..
            }
        ),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.starts_with(
            "the condensed QP is too ill-conditioned for double precision at Np = 5, Nc = 5: \
             R_Δu > 0 (λ_min(R_Δu) = 1e-20) makes its Hessian positive definite"
        ),
        "{text}"
    );
    assert!(text.contains("numerically singular in f64"), "{text}");
    assert!(!text.contains("give R_Δu > 0"), "{text}");
    // With R_Δu = 0 the Hessian is singular and the weights are to blame.
    problem.input_rate_weight = DMatrix::zeros(4, 4);
    let e = refusal(problem);
    assert!(matches!(e, DesignError::NotStronglyConvex { .. }), "{e:?}");
    let text = e.to_string();
    assert!(
        text.starts_with("the condensed Hessian is not positive definite (λ_min = "),
        "{text}"
    );
    assert!(
        text.ends_with("(λ_min(R_Δu) = 0e0); give R_Δu > 0"),
        "{text}"
    );
}

/// The configuration budget (what a bag's YAML may ask for) admits the quadrotor at Nc = Np =
/// 100 and still refuses Np = Nc = 400 by its size count before anything is allocated (the
/// design itself, eigensolver and H⁻¹ on 1600 × 1600, takes about 4 s in a release build): a
/// replayed bag must not be able to make the host spend that.
#[test]
fn the_budget_admits_nc_100_and_refuses_400_by_size() {
    use mpc_core::design::config::budget::DesignSize;
    let size = |np, nc| DesignSize {
        nx: 12,
        nu: 4,
        ny: 6,
        np,
        nc,
        continuous: false,
    };
    assert_eq!(size(100, 100).check("model", 1), Ok(()));
    // First limit hit: Q̄ = I_Np ⊗ Q_y counted dense (2400² entries; the textbook form forms it).
    let (field, message) = size(400, 400).check("model", 1).unwrap_err();
    assert_eq!(field, "prediction_horizon");
    assert!(message.contains("5760000 entries"), "{message}");
    assert!(message.contains("MAX_MATRIX_ENTRIES"), "{message}");
}
