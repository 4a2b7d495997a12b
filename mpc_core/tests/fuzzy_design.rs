//! The fuzzy design's contracts: memberships are a partition of unity everywhere, bad
//! configurations get errors that name the field or the model, and non-finite measurements
//! never reach the memberships or the solver.

use mpc_core::controller::{Settings, Status};
use mpc_core::design::fuzzy::{
    ph_fuzzy_design, FuzzyConfig, FuzzyDesign, FuzzyDesignError, HostFuzzy, LocalModels,
    Memberships,
};
use mpc_core::design::model::DiscreteModel;
use mpc_core::design::Preconditioner;
use mpc_core::plant::PhParams;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn design() -> FuzzyDesign {
    ph_fuzzy_design(
        &PhParams::default(),
        FuzzyConfig::default(),
        Preconditioner::Jacobi,
    )
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The designed pH memberships on the whole pH axis (and beyond it): Σ ω = 1, 0 ≤ ω ≤ 1.
    #[test]
    fn designed_memberships_sum_to_one(phi in -1.0f64..15.0) {
        let w = design_memberships().validities(phi);
        let sum: f64 = w.iter().sum();
        prop_assert!((sum - 1.0).abs() <= 1e-12, "Σω = {}", sum);
        prop_assert!(w.iter().all(|v| (0.0..=1.0).contains(v)));
        prop_assert!(w.iter().filter(|v| **v > 0.0).count() <= 2);
    }

    /// Any partition built from increasing peaks, in f32 as on the board.
    #[test]
    fn any_partition_sums_to_one(
        gaps in prop::collection::vec(0.01f64..3.0, 1..8),
        start in -5.0f64..5.0,
        t in 0.0f64..1.0,
    ) {
        let mut peaks = vec![start];
        for g in &gaps {
            peaks.push(peaks.last().unwrap() + g);
        }
        let m = Memberships::partition(&peaks).unwrap();
        let phi = start - 1.0 + t * (peaks.last().unwrap() - start + 2.0);
        let sum: f64 = m.validities(phi).iter().sum();
        prop_assert!((sum - 1.0).abs() <= 1e-12);
        let (l, p, r): (Vec<f32>, Vec<f32>, Vec<f32>) = (
            m.left.iter().map(|v| *v as f32).collect(),
            m.peak.iter().map(|v| *v as f32).collect(),
            m.right.iter().map(|v| *v as f32).collect(),
        );
        let mut w = vec![0.0f32; peaks.len()];
        mpc_core::fuzzy::validities(phi as f32, &l, &p, &r, &mut w);
        // f32: a handful of ulps (ε = 1.2e-7).
        prop_assert!((w.iter().sum::<f32>() - 1.0).abs() <= 1e-6);
    }
}

fn design_memberships() -> Memberships {
    use std::sync::OnceLock;
    static M: OnceLock<Memberships> = OnceLock::new();
    M.get_or_init(|| design().memberships).clone()
}

#[test]
fn centres_outside_the_input_range_are_refused() {
    let config = FuzzyConfig {
        centres: Some(vec![0.05, 0.15, 0.25, 0.3, 0.4, 0.7]),
        ..FuzzyConfig::default()
    };
    let e = ph_fuzzy_design(&PhParams::default(), config, Preconditioner::Jacobi).unwrap_err();
    assert_eq!(
        e,
        FuzzyDesignError::CentreOutOfRange {
            index: 5,
            value: 0.7,
            min: 0.0,
            max: 0.5
        }
    );
    assert!(e.to_string().contains("centres[5]"), "{e}");
    let config = FuzzyConfig {
        centres: Some(vec![0.1, f64::NAN, 0.2, 0.3, 0.4, 0.45]),
        ..FuzzyConfig::default()
    };
    assert!(matches!(
        ph_fuzzy_design(&PhParams::default(), config, Preconditioner::Jacobi),
        Err(FuzzyDesignError::CentreOutOfRange { index: 1, .. })
    ));
    let config = FuzzyConfig {
        centres: Some(vec![0.1, 0.2]),
        ..FuzzyConfig::default()
    };
    assert!(matches!(
        ph_fuzzy_design(&PhParams::default(), config, Preconditioner::Jacobi),
        Err(FuzzyDesignError::CentreCount {
            expected: 6,
            got: 2
        })
    ));
}

#[test]
fn non_monotone_memberships_are_refused() {
    // Centres out of order give peaks that do not increase.
    let config = FuzzyConfig {
        centres: Some(vec![0.05, 0.15, 0.3, 0.25, 0.4, 0.45]),
        ..FuzzyConfig::default()
    };
    let e = ph_fuzzy_design(&PhParams::default(), config, Preconditioner::Jacobi).unwrap_err();
    assert!(matches!(e, FuzzyDesignError::Membership(_)), "{e:?}");
    // Model 2 (qB = 0.3, pH 6.40) peaks above its right neighbour (qB = 0.25, pH 4.22).
    assert!(e.to_string().contains("model 2"), "{e}");
    // A hand-made table with a gap between models 0 and 1.
    let m = Memberships {
        left: vec![1.0, 2.5],
        peak: vec![1.0, 3.0],
        right: vec![2.0, 3.0],
    };
    let e = m.check().unwrap_err();
    assert!(e.to_string().contains("model 1"), "{e}");
}

fn integrator_models() -> LocalModels {
    let stable = DiscreteModel {
        a: DMatrix::from_element(1, 1, 0.5),
        b: DMatrix::from_element(1, 1, 1.0),
        c: DMatrix::from_element(1, 1, 1.0),
    };
    // Model 1 is a pure integrator: I − A = 0, eq 47 has no gain.
    let integrator = DiscreteModel {
        a: DMatrix::from_element(1, 1, 1.0),
        ..stable.clone()
    };
    LocalModels {
        models: vec![(stable, 0.0), (integrator, 1.0)],
        memberships: Memberships::partition(&[0.0, 1.0]).unwrap(),
        schedule_output: 0,
        u_min: DVector::from_element(1, -1.0),
        u_max: DVector::from_element(1, 1.0),
        reference_min: DVector::from_element(1, -10.0),
        reference_max: DVector::from_element(1, 10.0),
    }
}

#[test]
fn singular_gain_is_refused_naming_the_model() {
    let config = FuzzyConfig {
        models: 2,
        ..FuzzyConfig::default()
    };
    let e = FuzzyDesign::new(integrator_models(), config, Preconditioner::Jacobi).unwrap_err();
    assert!(
        matches!(e, FuzzyDesignError::SingularGain { model: 1, .. }),
        "{e:?}"
    );
    assert!(e.to_string().contains("model 1"), "{e}");
}

#[test]
fn nan_measurements_never_reach_the_solver() {
    let d = design();
    let buffers = d.buffers::<f64>();
    let mut c = HostFuzzy::new(&buffers, Settings::plain(50), &[0.3]).unwrap();
    let p = PhParams::default();
    let x = p.steady_state(0.3).unwrap();
    let y = p.ph(&x).unwrap();
    let good = c.step(&x, &[y], &[6.0]);
    assert!(good.status.solved() && good.models_solved >= 1);
    let (u, w) = (c.input().to_vec(), c.validities().to_vec());
    for (xb, yb, rb) in [
        ([f64::NAN, x[1], x[2]], y, 6.0),
        (x, f64::NAN, 6.0),
        (x, f64::INFINITY, 6.0),
        (x, y, f64::NAN),
    ] {
        let r = c.step(&xb, &[yb], &[rb]);
        assert_eq!(r.status, Status::NonFiniteInput);
        // Nothing was solved and nothing changed: input held, validities untouched.
        assert_eq!((r.iterations, r.models_solved), (0, 0));
        assert_eq!(c.input(), &u[..]);
        assert_eq!(c.validities(), &w[..]);
    }
    // Out-of-envelope reference and wrong lengths hold as well.
    assert_eq!(c.step(&x, &[y], &[9.0]).status, Status::InvalidReference);
    assert_eq!(c.step(&x[..2], &[y], &[6.0]).status, Status::InvalidState);
    assert_eq!(
        c.step(&x, &[y], &[6.0, 6.0]).status,
        Status::InvalidReference
    );
    let again = c.step(&x, &[y], &[6.0]);
    assert!(again.status.solved());
    assert!(c.input().iter().all(|u| (0.0..=0.5).contains(u)));
}

#[test]
fn design_figures_are_sane() {
    let d = design();
    assert_eq!(d.locals.len(), 6);
    let peaks: Vec<f64> = d.locals.iter().map(|l| l.operating_schedule).collect();
    assert!(peaks.windows(2).all(|w| w[1] > w[0]));
    for l in &d.locals {
        let (lh, mu) = l.bounds_at(1.0);
        let (lo, hi) = mpc_core::design::bounds::spectrum(
            &(&l.hessian_base + &l.hessian_rate * l.rate_weight),
        );
        // Weyl's bounds enclose the true spectrum at every validity.
        assert!(mu <= lo * (1.0 + 1e-12) && lh >= hi * (1.0 - 1e-12));
        assert!(l.certified_iterations(1.0, 1e-6).is_some());
    }
    // Eq 48 with m = 6, 4 bytes, Np = Nc = 10, no = ni = 1, ns = 3.
    assert_eq!(d.paper_memory_bytes(4), 6 * 4 * 10 * (10 + 3 + 10));
}

/// The blended cost of `SolverStats.cost` is built from the costs the local solves minimise:
/// each valid model's solution (run to convergence) minimises its `LocalDesign::full_cost` at
/// its validity (λʲ = ωʲ wʲ) over the box, and not the cost at the nominal λ = wʲ. The blended
/// plan starts with the applied input, and the blended cost is the validity-weighted sum.
#[test]
fn blended_cost_is_built_from_the_costs_the_local_solves_minimise() {
    let d = design();
    let buffers = d.buffers::<f64>();
    let mut c = HostFuzzy::new(&buffers, Settings::plain(5000), &[0.3]).unwrap();
    let p = PhParams::default();
    let u_prev = 0.3;
    let x = p.steady_state(u_prev).unwrap();
    let y = p.ph(&x).unwrap();
    // Schedules between two models (φ halfway to the reference).
    let reference = 5.0;
    assert!(c.step(&x, &[y], &[reference]).status.solved());
    let weights = c.validities().to_vec();
    let valid: Vec<usize> = (0..weights.len()).filter(|j| weights[*j] > 0.0).collect();
    assert_eq!(valid.len(), 2, "{weights:?}");
    assert!(valid.iter().all(|j| weights[*j] < 1.0));
    let plan = c.blended_moves();
    assert!((plan[0] - c.input()[0]).abs() <= 1e-12);
    let n = plan.len();
    let (dx, yv, rv, up) = (
        DVector::zeros(3),
        DVector::from_element(1, y),
        DVector::from_element(1, reference),
        DVector::from_element(1, u_prev),
    );
    let (lo, hi) = (d.u_min[0], d.u_max[0]);
    // Whether `u` is a minimiser of `cost` over the box to first order: no ±h step along a
    // coordinate (kept inside the box) lowers it.
    let is_box_minimum = |u: &DVector<f64>, cost: &dyn Fn(&DVector<f64>) -> f64| {
        let j0 = cost(u);
        (0..n).all(|i| {
            [-1e-4, 1e-4].iter().all(|h| {
                let mut v = u.clone();
                v[i] = (v[i] + h).clamp(lo, hi);
                cost(&v) >= j0 - 1e-12 * j0.abs().max(1.0)
            })
        })
    };
    let mut blended = 0.0;
    for &j in &valid {
        let local = &d.locals[j];
        let w = weights[j];
        let u = DVector::from_iterator(
            n,
            c.state
                .solution(j)
                .iter()
                .zip(&buffers.scaling[j * n..(j + 1) * n])
                .map(|(z, s)| z * s),
        );
        let (dx, yv, rv, up) = (&dx, &yv, &rv, &up);
        let at = |omega: f64| move |v: &DVector<f64>| local.full_cost(omega, dx, yv, rv, up, v);
        assert!(
            is_box_minimum(&u, &at(w)),
            "model {j}: its solution does not minimise its cost at ω = {w}"
        );
        assert!(
            !is_box_minimum(&u, &at(1.0)),
            "model {j}: the check does not tell λ = ω w from λ = w"
        );
        blended += w * local.full_cost(w, dx, yv, rv, up, &DVector::from_vec(plan.clone()));
    }
    let j = d.full_cost(&weights, &dx, &yv, &rv, &up, &DVector::from_vec(plan));
    assert!(j.is_finite() && j >= 0.0, "{j}");
    assert!((j - blended).abs() <= 1e-12 * j, "{j} vs {blended}");
}
