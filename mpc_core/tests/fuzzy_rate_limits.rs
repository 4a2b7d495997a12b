//! Hard input-rate bounds in the six-model fuzzy pH MPC (method §2.4.3 and §3.3): every local QP
//! the runtime solves — `H(λ)` factorised online, box and rate rows, the dual active-set method
//! — against Clarabel on the same QP built independently from the local design's own cost
//! (`LocalDesign::full_cost`, a quadratic in U read off by polarisation), and the Fig. 9
//! closed loop with |ΔqB| ≤ 0.02 L/min per sample.
//!
//! `cargo test -p mpc_core --features oracle --test fuzzy_rate_limits -- --nocapture`
//! (`PROPTEST_CASES` to scale the random part).

use mpc_core::controller::Settings;
use mpc_core::design::fuzzy::{ph_fuzzy_design, FuzzyConfig, FuzzyDesign, HostFuzzy};
use mpc_core::design::{PhFuzzyConfig, Preconditioner};
use mpc_core::oracle::general_qp;
use mpc_core::plant::PhParams;
use mpc_core::qp::QpStatus;
use mpc_core::sim::closed_loop::{ph_fig9, PhController, Trajectory, PH_PROGRAMME};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::sync::OnceLock;

const RATE: f64 = 0.02;

fn design_with(rate: Option<f64>) -> FuzzyDesign {
    let config = FuzzyConfig {
        input_rate_max: rate.map(|d| vec![d]),
        ..FuzzyConfig::default()
    };
    ph_fuzzy_design(&PhParams::default(), config, Preconditioner::Jacobi).unwrap()
}

/// The rate-limited design is the default one plus δ: one design per test binary.
fn base_design() -> &'static FuzzyDesign {
    static D: OnceLock<FuzzyDesign> = OnceLock::new();
    D.get_or_init(|| design_with(None))
}

/// Model j's QP at validity ω in absolute moves U, read off its full cost: J(U) = ½UᵀHU + fᵀU + c
/// (exact for a quadratic; the cost comes from the nominal design's predictor, not from the
/// runtime's split H₀ + λM).
fn local_qp(
    design: &FuzzyDesign,
    j: usize,
    omega: f64,
    dx: &DVector<f64>,
    y: f64,
    reference: f64,
    u_prev: f64,
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let local = &design.locals[j];
    let n = design.n();
    let (y, r, up) = (
        DVector::from_element(1, y),
        DVector::from_element(1, reference),
        DVector::from_element(1, u_prev),
    );
    let cost = |u: &DVector<f64>| local.full_cost(omega, dx, &y, &r, &up, u);
    let c = cost(&DVector::zeros(n));
    let unit = |i: usize| DVector::from_fn(n, |k, _| if k == i { 1.0 } else { 0.0 });
    let single: Vec<f64> = (0..n).map(|i| cost(&unit(i))).collect();
    let mut h = DMatrix::zeros(n, n);
    for i in 0..n {
        for k in i..n {
            let v = if i == k {
                // J(e) + J(−e) − 2c = H_ii.
                single[i] + cost(&(-unit(i))) - 2.0 * c
            } else {
                cost(&(unit(i) + unit(k))) - single[i] - single[k] + c
            };
            h[(i, k)] = v;
            h[(k, i)] = v;
        }
    }
    let f = DVector::from_fn(n, |i, _| single[i] - c - 0.5 * h[(i, i)]);
    (h, f, c)
}

/// The hard rows as A U ≤ b: the box of every move, |U₀ − u(k−1)| ≤ δ, |U_i − U_{i−1}| ≤ δ.
fn hard_rows(n: usize, u_prev: f64, delta: f64) -> (DMatrix<f64>, DVector<f64>) {
    let p = PhParams::default();
    let (lo, hi) = (p.base_flow_min, p.base_flow_max);
    let rows = 2 * n + 2 * n;
    let mut a = DMatrix::zeros(rows, n);
    let mut b = DVector::zeros(rows);
    for i in 0..n {
        a[(2 * i, i)] = 1.0;
        b[2 * i] = hi;
        a[(2 * i + 1, i)] = -1.0;
        b[2 * i + 1] = -lo;
        let r = 2 * n + 2 * i;
        a[(r, i)] = 1.0;
        a[(r + 1, i)] = -1.0;
        if i == 0 {
            b[r] = delta + u_prev;
            b[r + 1] = delta - u_prev;
        } else {
            a[(r, i - 1)] = -1.0;
            a[(r + 1, i - 1)] = 1.0;
            b[r] = delta;
            b[r + 1] = delta;
        }
    }
    (a, b)
}

fn violation(a: &DMatrix<f64>, b: &DVector<f64>, u: &DVector<f64>) -> f64 {
    (a * u - b).max().max(0.0)
}

/// One random sample: a plant state on the steady-state curve, perturbed, a reference in the
/// envelope, u(k−1) anywhere in the box (also at a bound), δ from tight to loose.
#[derive(Clone, Debug)]
struct Sample {
    qb_state: f64,
    perturb: [f64; 3],
    dx: [f64; 3],
    reference: f64,
    u_prev: f64,
    delta: f64,
}

fn sample() -> impl Strategy<Value = Sample> {
    (
        0.02f64..0.48,
        prop::array::uniform3(-2e-4f64..2e-4),
        prop::array::uniform3(-2e-4f64..2e-4),
        3.0f64..7.6,
        (0.0f64..1.0, 0u8..6),
        (0.002f64..0.1),
    )
        .prop_map(
            |(qb_state, perturb, dx, reference, (u, edge), delta)| Sample {
                qb_state,
                perturb,
                dx,
                reference,
                u_prev: match edge {
                    0 => 0.0,
                    1 => 0.5,
                    _ => 0.5 * u,
                },
                delta,
            },
        )
}

#[derive(Default)]
struct Worst {
    cost: f64,
    violation: f64,
    iterations: u32,
    models: usize,
    active_rates: usize,
}

/// Runs the runtime (f64) on one sample and compares every solved local QP with Clarabel.
fn check_sample(s: &Sample, worst: &mut Worst) -> Result<(), TestCaseError> {
    let p = PhParams::default();
    let mut design = base_design().clone();
    design.config.input_rate_max = Some(vec![s.delta]);
    let buffers = design.buffers::<f64>();
    let mut c = HostFuzzy::new(&buffers, Settings::plain(50), &[s.u_prev]).unwrap();
    let x0 = p.steady_state(s.qb_state).unwrap();
    let x: [f64; 3] = core::array::from_fn(|i| x0[i] + s.perturb[i]);
    let x_prev: [f64; 3] = core::array::from_fn(|i| x[i] - s.dx[i]);
    let y = p.ph(&x).unwrap();
    // A first step from x(k−1) at the same u(k−1) gives the second one its Δx; then put
    // u(k−1) back (set_input keeps Δx history).
    c.step(&x_prev, &[p.ph(&x_prev).unwrap()], &[s.reference]);
    c.set_input(&[s.u_prev]);
    let report = c.step(&x, &[y], &[s.reference]);
    prop_assert!(report.status.solved(), "{report:?}");
    let summary = report.constraints.expect("a constrained report");
    prop_assert_eq!(summary.qp.status, QpStatus::Converged);
    let applied = c.input()[0];
    prop_assert!(
        (applied - s.u_prev).abs() <= s.delta,
        "{applied} vs {}",
        s.u_prev
    );
    prop_assert!((0.0..=0.5).contains(&applied));
    let dx = DVector::from_column_slice(&s.dx);
    let n = design.n();
    let (a, b) = hard_rows(n, s.u_prev, s.delta);
    let weights = c.validities().to_vec();
    let mut solved = 0;
    for (j, &omega) in weights.iter().enumerate() {
        if omega <= 0.0 {
            continue;
        }
        solved += 1;
        let (h, f, constant) = local_qp(&design, j, omega, &dx, y, s.reference, s.u_prev);
        let reference = general_qp(&h, &f, &DMatrix::zeros(0, n), &DVector::zeros(0), &a, &b)
            .map_err(|e| TestCaseError::fail(format!("clarabel: {e}")))?;
        let d = &buffers.scaling[j * n..(j + 1) * n];
        let u = DVector::from_fn(n, |i, _| d[i] * c.state.solution(j)[i]);
        let cost = |u: &DVector<f64>| 0.5 * u.dot(&(&h * u)) + f.dot(u) + constant;
        let (jr, jo) = (cost(&u), cost(&reference));
        let relative = (jr - jo).abs() / jo.abs().max(1.0);
        let v = violation(&a, &b, &u);
        worst.cost = worst.cost.max(relative);
        worst.violation = worst.violation.max(v);
        if (0..n).any(|i| (u[i] - if i == 0 { s.u_prev } else { u[i - 1] }).abs() > s.delta - 1e-9)
        {
            worst.active_rates += 1;
        }
        prop_assert!(
            relative <= 1e-6,
            "model {j} (ω = {omega}): J = {jr} vs Clarabel {jo} ({relative:e})"
        );
        // The violation of Clarabel's point itself is ≤ 1e-7 scaled (the oracle checks).
        prop_assert!(v <= 1e-6, "model {j}: hard rows violated by {v:e}");
    }
    worst.models += solved;
    worst.iterations = worst.iterations.max(summary.qp.iterations);
    prop_assert!(summary.qp.hard_violation <= 1e-9, "{summary:?}");
    // f32 on the same sample: the applied input keeps |u − u(k−1)| ≤ δ exactly in f32.
    let b32 = design.buffers::<f32>();
    let mut c32 = HostFuzzy::new(&b32, Settings::plain(50), &[s.u_prev as f32]).unwrap();
    let to32 = |v: &[f64]| v.iter().map(|x| *x as f32).collect::<Vec<f32>>();
    c32.step(
        &to32(&x_prev),
        &[p.ph(&x_prev).unwrap() as f32],
        &[s.reference as f32],
    );
    c32.set_input(&[s.u_prev as f32]);
    let up32 = c32.input()[0];
    let r32 = c32.step(&to32(&x), &[y as f32], &[s.reference as f32]);
    prop_assert!(r32.status.solved());
    let u32_ = c32.input()[0];
    prop_assert!(
        (f64::from(u32_) - f64::from(up32)).abs() <= f64::from(s.delta as f32),
        "f32: {u32_} from {up32}"
    );
    prop_assert!((0.0..=0.5).contains(&u32_));
    // f32 data (ε ≈ 6e-8) on QPs with κ ≈ 100: the move agrees with f64 to 1e-4 L/min.
    prop_assert!(
        (f64::from(u32_) - applied).abs() < 1e-4,
        "{u32_} vs {applied}"
    );
    Ok(())
}

#[test]
fn local_constrained_qps_match_clarabel() {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let mut runner = TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    );
    let worst = std::cell::RefCell::new(Worst::default());
    runner
        .run(&sample(), |s| check_sample(&s, &mut worst.borrow_mut()))
        .unwrap();
    let w = worst.into_inner();
    eprintln!(
        "{cases} samples, {} local QPs ({} with an active rate row): worst relative cost {:.1e}, \
         worst hard violation {:.1e}, most active-set iterations in a step {}",
        w.models, w.active_rates, w.cost, w.violation, w.iterations
    );
    assert!(w.active_rates > 0, "no sample made a rate bound active");
}

/// The time (min) after `start` from which |pH − reference| ≤ 0.1 until the segment's end.
fn settling_minutes(t: &Trajectory, start: usize, end: usize) -> Option<f64> {
    let samples = &t.samples[start..end];
    let last_bad = samples
        .iter()
        .rposition(|s| (s.output[0] - s.reference[0]).abs() > 0.1);
    match last_bad {
        None => Some(0.0),
        Some(k) if k + 1 < samples.len() => {
            Some((samples[k + 1].time_s - samples[0].time_s) / 60.0)
        }
        Some(_) => None,
    }
}

#[test]
fn fig9_with_rate_limited_base_pump() {
    let run = |rate: Option<f64>| {
        let config = FuzzyConfig {
            input_rate_max: rate.map(|d| vec![d]),
            ..FuzzyConfig::default()
        };
        ph_fig9(
            PhController::Fuzzy,
            config,
            PhFuzzyConfig::default().preconditioner(),
            Settings::plain(50),
            true,
        )
        .unwrap()
    };
    let (free, limited) = (run(None), run(Some(RATE)));
    let iterations: Vec<u32> = limited
        .samples
        .iter()
        .map(|s| s.control.iterations)
        .collect();
    let median = |t: &Trajectory| {
        let mut v: Vec<u64> = t.timing.iter().map(|s| s.control_ns).collect();
        v.sort_unstable();
        v[v.len() / 2] as f64 / 1e3
    };
    eprintln!(
        "active-set iterations per step (summed over the valid models): mean {:.2}, max {}; \
         host median per step {:.1} µs (FGM box-only: {:.1} µs, debug or release as built)",
        f64::from(iterations.iter().sum::<u32>()) / iterations.len() as f64,
        iterations.iter().max().unwrap(),
        median(&limited),
        median(&free)
    );
    let p = PhParams::default();
    let q0 = p.base_flow_for_ph(PH_PROGRAMME[0].0).unwrap();
    let mut previous = q0;
    let mut largest = 0.0f64;
    for s in &limited.samples {
        assert!(s.control.status.solved(), "{:?} at {}", s.control, s.time_s);
        let q = s.input[0];
        // The hard bound, exactly (the runtime's clamp), up to f64 rounding of u(k−1) ± δ.
        assert!(
            (q - previous).abs() <= RATE * (1.0 + 1e-12),
            "t = {} s: |ΔqB| = {}",
            s.time_s,
            (q - previous).abs()
        );
        assert!((p.base_flow_min..=p.base_flow_max).contains(&q));
        largest = largest.max((q - previous).abs());
        previous = q;
    }
    let segments = limited.reference_segments();
    assert_eq!(segments.len(), PH_PROGRAMME.len());
    let mut free_largest = 0.0f64;
    let mut q = q0;
    for s in &free.samples {
        free_largest = free_largest.max((s.input[0] - q).abs());
        q = s.input[0];
    }
    eprintln!(
        "largest |ΔqB| per sample: {largest:.6} L/min (bound {RATE}; {free_largest:.4} without)"
    );
    assert!(
        free_largest > 2.0 * RATE,
        "the box-only loop was expected to break the bound"
    );
    eprintln!("step            qB change  samples ≥   settle (free)  settle (|ΔqB| ≤ 0.02)");
    let mut needed = vec![];
    for k in 1..segments.len() {
        let (start, end) = segments[k];
        let from = PH_PROGRAMME[k - 1].0;
        let to = PH_PROGRAMME[k].0;
        let change = (p.base_flow_for_ph(to).unwrap() - p.base_flow_for_ph(from).unwrap()).abs();
        let samples = (change / RATE).ceil() as usize;
        needed.push(samples);
        let (tf, tl) = (
            settling_minutes(&free, start, end),
            settling_minutes(&limited, start, end),
        );
        eprintln!(
            "pH {from:.1} → {to:.1}    {change:.4}     {samples:>3}        {:>6} min      {:>6} min",
            tf.map_or("never".into(), |t| format!("{t:.1}")),
            tl.map_or("never".into(), |t| format!("{t:.1}")),
        );
        let tl = tl.expect("settles within the segment");
        let tf = tf.expect("the unconstrained loop settles");
        // The pump needs `samples` samples of 0.5 min for the steady-state change alone.
        assert!(tl >= tf, "step {k}: {tl} < {tf}");
        // Offset-free at the segment's end.
        let last = &limited.samples[end - 1];
        assert!(
            (last.output[0] - last.reference[0]).abs() < 1e-3,
            "{last:?}"
        );
    }
    assert_eq!(needed, vec![6, 3, 6, 8]);
    let metrics = limited.step_metrics(0);
    for m in &metrics {
        eprintln!(
            "limited: pH {:.1} → {:.1}: rise {:?} s, overshoot {:.1} %, IAE {:.3} pH·min",
            m.from_reference,
            m.to_reference,
            m.rise_time_s,
            m.overshoot_percent,
            m.iae / 60.0
        );
    }
}

#[test]
fn without_rate_bounds_the_runtime_is_the_fgm_path_bit_for_bit() {
    // The same design with and without the field present: identical buffers and inputs.
    let plain = base_design().buffers::<f64>();
    let mut cfg = base_design().clone();
    cfg.config.input_rate_max = None;
    assert_eq!(cfg.buffers::<f64>(), plain);
    assert!(plain.rate_max.is_empty());
    let limited = design_with(Some(RATE)).buffers::<f64>();
    assert_eq!(limited.rate_max, vec![RATE]);
    let mut without = limited.clone();
    without.rate_max.clear();
    assert_eq!(without, plain);
    let mut c = HostFuzzy::new(&plain, Settings::plain(50), &[0.3]).unwrap();
    let r = c.step(
        &PhParams::default().steady_state(0.3).unwrap(),
        &[6.4],
        &[5.0],
    );
    assert!(r.constraints.is_none());
}

#[test]
fn rate_bound_errors_name_the_field() {
    use mpc_core::design::ControllerSpec;
    let text = |rate: &str| {
        format!(
            "fuzzy: {{ models: 6, prediction_horizon: 10, control_horizon: 10, output_weights: [10], \
             rate_weight_scale: 1, schedule_reference_weight: 0.5, input_rate_max: {rate} }}\n\
             solver: {{ iterations: 50, warm_start: false, preconditioner: jacobi }}\n"
        )
    };
    for (rate, expected) in [
        (
            "[0.02, 0.02]",
            "input_rate_max: must have 1 entries (one per input), got 2",
        ),
        (
            "[0]",
            "input_rate_max[0]: must be > 0 (or .inf for none), got 0",
        ),
        ("[-1]", "input_rate_max[0]: must be > 0"),
        (
            "[1e-9]",
            "input_rate_max[0]: 0.000000001 cannot be met in f32",
        ),
    ] {
        let e = ControllerSpec::from_yaml(&text(rate), "ph.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(expected), "{rate}: {e}");
        assert!(e.starts_with("config ph.yaml: fuzzy"), "{e}");
    }
    let spec = ControllerSpec::from_yaml(&text("[0.02]"), "ph.yaml").unwrap();
    let back = ControllerSpec::from_yaml(&spec.to_yaml(), "round trip").unwrap();
    assert_eq!(back, spec);
    assert!(spec.to_yaml().contains("input_rate_max"));
}

#[test]
fn the_example_file_is_this_scenario() {
    use mpc_core::design::ControllerSpec;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/ph_rate_limited.yaml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let ControllerSpec::PhFuzzy(c) = ControllerSpec::from_yaml(&text, path).unwrap() else {
        panic!("{path} is not a fuzzy pH file");
    };
    let expected = FuzzyConfig {
        input_rate_max: Some(vec![RATE]),
        ..FuzzyConfig::default()
    };
    assert_eq!(c.fuzzy, expected);
    assert_eq!(c.solver.iterations, 50);
    assert_eq!(c.preconditioner(), Preconditioner::Jacobi);
}

#[test]
fn fixed_arrays_f32_keep_the_bound_exactly_over_a_run() {
    use mpc_core::fuzzy::FuzzyMpc;
    use mpc_core::fuzzy::{fuzzy_rate_workspace_len, fuzzy_state_len, fuzzy_workspace_len};
    use mpc_core::law::{ControlLaw, Runner};
    const N: usize = 10;
    const S: usize = fuzzy_state_len(3, 1, 6, N);
    const W: usize = fuzzy_rate_workspace_len(3, 1, 1, N);
    assert_eq!(W, 623);
    let buffers = design_with(Some(RATE)).buffers::<f32>();
    let data = buffers.data().unwrap();
    assert_eq!(FuzzyMpc::<f32>::workspace_len(&data), W);
    assert_eq!(data.input_rate_max(), &[RATE as f32]);
    let settings = Settings::<f32>::plain(50);
    // The box-only workspace is too short for rate-limited data.
    assert!(Runner::with_storage(
        FuzzyMpc::new(settings),
        data,
        [0f32; S],
        [0f32; fuzzy_workspace_len(3, 1, 1, N)],
        &[0.3]
    )
    .is_err());
    let mut arrays =
        Runner::with_storage(FuzzyMpc::new(settings), data, [0f32; S], [0f32; W], &[0.3]).unwrap();
    let mut on_heap = HostFuzzy::new(&buffers, settings, &[0.3]).unwrap();
    let p = PhParams::default();
    let mut plant = p.steady_state(0.3).unwrap();
    let mut previous = 0.3f32;
    let mut at_bound = 0;
    for k in 0..80 {
        let reference = if k < 40 { 4.5f32 } else { 7.3 };
        let x: Vec<f32> = plant.iter().map(|v| *v as f32).collect();
        let y = [p.ph(&plant).unwrap() as f32];
        let a = arrays.step(&x, &y, &[reference]);
        let b = on_heap.step(&x, &y, &[reference]);
        assert_eq!(a, b);
        assert!(a.status.solved(), "{a:?}");
        let q = arrays.input()[0];
        assert_eq!(q.to_bits(), on_heap.input()[0].to_bits());
        // Exactly, in f32: the clamp into [u(k−1) − t, u(k−1) + t] with t < δ.
        assert!(
            (q - previous).abs() <= RATE as f32,
            "k = {k}: {previous} → {q}"
        );
        if (q - previous).abs() >= 0.99 * RATE as f32 {
            at_bound += 1;
        }
        previous = q;
        // The reactor over one sample at this input (quasi-steady: the state moves a tenth of
        // the way to the new steady state), enough to move the validities.
        let target = p.steady_state(f64::from(q)).unwrap();
        for (s, t) in plant.iter_mut().zip(target.iter()) {
            *s += 0.1 * (t - *s);
        }
    }
    assert!(at_bound >= 5, "only {at_bound} moves at the bound");
}
