//! The pH closed loop of paper Fig. 9 (method §3.3): fuzzy multi-model MPC against a single linear
//! MPC designed at pH 7, on the exact plant. Deterministic (no noise), so the tolerances are
//! about the controller, not about luck.

use mpc_core::controller::Settings;
use mpc_core::design::fuzzy::{ph_fuzzy_design, FuzzyConfig};
use mpc_core::design::Preconditioner;
use mpc_core::plant::PhParams;
use mpc_core::sim::closed_loop::{ph_fig9, PhController, StepMetrics, Trajectory, PH_PROGRAMME};

/// The paper's method: cold start, fixed budget (50 iterations per local model).
fn settings() -> Settings<f64> {
    Settings::plain(50)
}

fn run(controller: PhController) -> Trajectory {
    ph_fig9(
        controller,
        FuzzyConfig::default(),
        Preconditioner::Jacobi,
        settings(),
        false,
    )
    .unwrap()
}

fn print(name: &str, m: &[StepMetrics]) {
    for s in m {
        eprintln!(
            "{name}: pH {:.1} → {:.1}: rise {:?} s, overshoot {:.1} %, IAE {:.3} pH·min, final error {:.1e}",
            s.from_reference,
            s.to_reference,
            s.rise_time_s,
            s.overshoot_percent,
            s.iae / 60.0,
            s.final_error
        );
    }
}

#[test]
fn fuzzy_tracks_offset_free_and_beats_the_single_model_far_from_ph_7() {
    let fuzzy = run(PhController::Fuzzy);
    let linear = run(PhController::Linear(7.0));
    let minutes: f64 = PH_PROGRAMME.iter().map(|p| p.1).sum();
    assert_eq!(fuzzy.samples.len(), (minutes * 2.0) as usize);
    let p = PhParams::default();
    for t in [&fuzzy, &linear] {
        // 0 ≤ qB ≤ 0.5 at every sample, exactly (the blend is a convex combination).
        assert!(t.inputs_within(&[p.base_flow_min], &[p.base_flow_max]));
        assert!(t.samples.iter().all(|s| s.control.status.solved()));
    }
    for s in &fuzzy.samples {
        let sum: f64 = s.control.validities.iter().sum();
        assert!((sum - 1.0).abs() < 1e-12, "Σω = {sum} at t = {}", s.time_s);
    }
    let (mf, ml) = (fuzzy.step_metrics(0), linear.step_metrics(0));
    print("fuzzy", &mf);
    print("linear@7", &ml);
    assert_eq!(mf.len(), 4);
    for m in &mf {
        // Offset-free: 40 min after each step the error is at round-off level (the loop has
        // settled for ~70 residence times); 1e-6 pH leaves room for f64 FGM round-off.
        assert!(m.final_error.abs() < 1e-6, "{m:?}");
        assert!(m.rise_time_s.is_some_and(|r| r <= 120.0), "{m:?}");
        // Measured 12.9 / 1.6 / 0.7 / 33.8 %; the bound leaves a margin for retuning noise.
        assert!(m.overshoot_percent < 40.0, "{m:?}");
    }
    // Far from pH 7 (the steep part, local gain 5–15× pH 7's) the single model limit-cycles:
    // its IAE is several times the fuzzy one (measured 4.6 vs 31.4 and 2.5 vs 44.5 pH·min).
    for k in [0, 3] {
        assert!(
            ml[k].iae > 4.0 * mf[k].iae,
            "step {k}: {:?} vs {:?}",
            ml[k],
            mf[k]
        );
        assert!(
            ml[k].final_error.abs() > 0.1,
            "the baseline was expected to oscillate"
        );
    }
    // Near pH 7 the two are alike (within 50 %).
    assert!(mf[2].iae < 1.5 * ml[2].iae);
}

#[test]
fn f32_runtime_follows_f64() {
    let design = ph_fuzzy_design(
        &PhParams::default(),
        FuzzyConfig::default(),
        Preconditioner::Jacobi,
    )
    .unwrap();
    let (b64, b32) = (design.buffers::<f64>(), design.buffers::<f32>());
    let q0 = 0.3;
    let mut c64 = mpc_core::design::fuzzy::HostFuzzy::new(&b64, settings(), &[q0]).unwrap();
    let mut c32 =
        mpc_core::design::fuzzy::HostFuzzy::new(&b32, Settings::plain(50), &[q0 as f32]).unwrap();
    let p = PhParams::default();
    let x = p.steady_state(0.25).unwrap();
    let y = p.ph(&x).unwrap();
    for r in [4.5, 6.0, 7.3] {
        c64.step(&x, &[y], &[r]);
        let x32: Vec<f32> = x.iter().map(|v| *v as f32).collect();
        c32.step(&x32, &[y as f32], &[r as f32]);
        // f32 data and arithmetic (ε ≈ 6e-8) on QPs with κ ≈ 100: 1e-4 L/min of 0.5.
        assert!((c64.input()[0] - c32.input()[0] as f64).abs() < 1e-4);
    }
}
