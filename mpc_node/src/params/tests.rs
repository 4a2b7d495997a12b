use super::*;
use crate::backend::in_process;
use crate::safety::StateFault;
use mpc_core::design::quadrotor::paper_scenario;
use mpc_core::plant::{PlantKind, QuadrotorParams};
use mpc_ros::msg::Time;

fn quadrotor() -> NodeOptions {
    NodeOptions::defaults(mpc_ros::convert::PlantKind::Quadrotor)
}

fn set(name: &str, v: ParameterValue) -> Vec<(String, ParameterValue)> {
    vec![(name.to_string(), v)]
}

#[test]
fn the_table_has_the_start_up_parameters_read_only_and_the_controller_settable() {
    let o = quadrotor();
    let b = o.supervisor().unwrap();
    let t = declarations(&o, &**b.backend());
    for name in [
        "plant",
        "config",
        "use_sim_time",
        "initial_input",
        "safe_input",
        "reference",
        "stale_periods",
        "report_solve_time",
        "backend",
        "controller.sample_time",
    ] {
        let d = t.declaration(name).unwrap_or_else(|| panic!("{name}"));
        assert!(d.read_only.is_some(), "{name} read-only");
    }
    for name in [
        "controller.output_weights",
        "controller.input_rate_weights",
        "controller.input_min",
        "controller.input_max",
        "controller.prediction_horizon",
        "controller.solver.iterations",
        "controller.solver.warm_start",
    ] {
        let d = t.declaration(name).unwrap_or_else(|| panic!("{name}"));
        assert!(d.read_only.is_none(), "{name} settable");
    }
    assert_eq!(
        t.get("controller.output_weights"),
        Some(&ParameterValue::DoubleArray(vec![
            10.0, 10.0, 10.0, 1.0, 1.0, 3.0
        ]))
    );
    // The plant's box, as the controller uses it.
    let (lo, _) = b.backend().input_bounds();
    assert_eq!(
        t.get("controller.input_min"),
        Some(&ParameterValue::DoubleArray(lo))
    );
    assert_eq!(
        t.get("reference"),
        Some(&ParameterValue::DoubleArray(vec![0.0, 0.0, 1.0, 0.0]))
    );
    assert_eq!(t.get("config"), Some(&ParameterValue::NotSet));
    // No rate bounds in this configuration: they cannot be added.
    let rate = t.declaration("controller.input_rate_max").unwrap();
    assert!(rate
        .read_only
        .as_deref()
        .unwrap()
        .contains("mpc/constraints"));
    // A board backend: every controller parameter is read-only, saying why.
    let e = t.check(
        "controller.output_weights",
        &ParameterValue::DoubleArray(vec![1.0; 6]),
    );
    assert!(e.is_ok());
    let mut board = o.clone();
    board.backend = "qemu".into();
    let t = declarations(&board, &**b.backend());
    let e = t
        .check(
            "controller.output_weights",
            &ParameterValue::DoubleArray(vec![1.0; 6]),
        )
        .unwrap_err();
    assert!(e.contains("runs on the board (backend qemu)"), "{e}");
}

#[test]
fn apply_names_the_field_of_a_bad_value() {
    let spec = quadrotor().controller;
    let ok = apply(
        &spec,
        &set(
            "controller.output_weights",
            ParameterValue::DoubleArray(vec![10.0, 10.0, 40.0, 1.0, 1.0, 3.0]),
        ),
    )
    .unwrap();
    let ControllerSpec::Linear(c) = &ok else {
        panic!()
    };
    assert_eq!(c.output_weights[2], 40.0);
    let e = apply(
        &spec,
        &set(
            "controller.output_weights",
            ParameterValue::DoubleArray(vec![10.0, 10.0, -1.0, 1.0, 1.0, 3.0]),
        ),
    )
    .unwrap_err();
    assert_eq!(
        e,
        "controller.output_weights[2]: must be finite and ≥ 0, got -1"
    );
    let e = apply(
        &spec,
        &set(
            "controller.input_rate_weights",
            ParameterValue::DoubleArray(vec![1.0, 1.0]),
        ),
    )
    .unwrap_err();
    assert!(
        e.starts_with("controller.input_rate_weights: must have 4 entries"),
        "{e}"
    );
    let e = apply(
        &spec,
        &set("controller.control_horizon", ParameterValue::Integer(30)),
    )
    .unwrap_err();
    assert!(
        e.starts_with("controller.prediction_horizon: must be ≥ control_horizon (30)"),
        "{e}"
    );
    let e = apply(
        &spec,
        &set("controller.solver.iterations", ParameterValue::Double(3.0)),
    )
    .unwrap_err();
    assert_eq!(
        e,
        "parameter 'controller.solver.iterations' has type integer, got double"
    );
    let e = apply(&spec, &set("controller.models", ParameterValue::Integer(3))).unwrap_err();
    assert!(e.contains("not a parameter of this controller"), "{e}");
    let e = apply(
        &spec,
        &set(
            "controller.input_min",
            ParameterValue::DoubleArray(vec![3.0, 0.2, -0.1291, -0.0439]),
        ),
    )
    .unwrap_err();
    assert!(e.starts_with("controller.input_"), "{e}");
}

#[test]
fn rate_bounds_can_change_but_not_appear_or_vanish() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/quadrotor_limited.yaml"
    ))
    .unwrap();
    let spec = ControllerSpec::from_yaml(&text, "quadrotor_limited.yaml").unwrap();
    let ControllerSpec::Linear(c) = &spec else {
        panic!()
    };
    let nu = c.input_rate_weights.len();
    let changed = apply(
        &spec,
        &set(
            "controller.input_rate_max",
            ParameterValue::DoubleArray(vec![0.5; nu]),
        ),
    )
    .unwrap();
    assert!(backend::has_constraints(&changed));
    let e = apply(
        &spec,
        &set(
            "controller.input_rate_max",
            ParameterValue::DoubleArray(vec![-0.5; nu]),
        ),
    )
    .unwrap_err();
    assert!(e.starts_with("controller.input_rate_max"), "{e}");
    let e = apply(
        &spec,
        &set(
            "controller.output_limits.penalty",
            ParameterValue::Double(0.0),
        ),
    )
    .unwrap_err();
    assert!(e.starts_with("controller.output_limits.penalty"), "{e}");
    // The fuzzy pH controller: its own fields.
    let ph = ControllerSpec::default_for(PlantKind::Ph);
    let ok = apply(
        &ph,
        &set("controller.rate_weight_scale", ParameterValue::Double(2.0)),
    )
    .unwrap();
    let ControllerSpec::PhFuzzy(f) = ok else {
        panic!()
    };
    assert_eq!(f.fuzzy.rate_weight_scale, 2.0);
    let e = apply(
        &ph,
        &set(
            "controller.input_rate_max",
            ParameterValue::DoubleArray(vec![0.02]),
        ),
    )
    .unwrap_err();
    assert!(e.contains("not a parameter of this controller"), "{e}");
}

/// A moving quadrotor state at sample k (near hover, decaying: no input at its bound).
fn state(k: u32) -> (Vec<f64>, Vec<f64>) {
    let s = paper_scenario(&QuadrotorParams::default());
    let mut x: Vec<f64> =
        s.x0.iter()
            .map(|v| 0.1 * v * 0.9f64.powi(k as i32))
            .collect();
    x[mpc_core::plant::quadrotor::Z] += 0.9;
    let mut arr = [0.0; mpc_core::plant::quadrotor::NX];
    arr.copy_from_slice(&x);
    (x, QuadrotorParams::output(&arr).to_vec())
}

fn measurement(k: u32) -> Result<(Vec<f64>, Vec<f64>), StateFault> {
    Ok(state(k))
}

fn t(k: u32) -> Time {
    Time::from_nanos(i64::from(k) * 50_000_000)
}

fn spec_with_z_weight(w: f64) -> ControllerSpec {
    apply(
        &quadrotor().controller,
        &set(
            "controller.output_weights",
            ParameterValue::DoubleArray(vec![10.0, 10.0, w, 1.0, 1.0, 3.0]),
        ),
    )
    .unwrap()
}

#[test]
fn a_swap_between_steps_carries_input_and_state_over() {
    let o = quadrotor();
    let mut a = o.supervisor().unwrap();
    for k in 0..5 {
        a.on_state(t(k), t(k).to_nanos(), measurement(k));
    }
    // The same configuration designed again and swapped in: the loop continues as if nothing
    // happened (u(k−1) and Δx carried; only the warm start is lost, and the exact finish
    // makes that invisible at this precision).
    let mut twin = o.supervisor().unwrap();
    for k in 0..5 {
        twin.on_state(t(k), t(k).to_nanos(), measurement(k));
    }
    let fresh = in_process(&o.controller, &o.initial_input).unwrap();
    assert!(twin.replace_backend(fresh).is_ok());
    for k in 5..10 {
        let da = a.on_state(t(k), t(k).to_nanos(), measurement(k));
        let db = twin.on_state(t(k), t(k).to_nanos(), measurement(k));
        for (u, v) in da.input.iter().zip(&db.input) {
            assert!(
                (u - v).abs() <= 1e-9 * (1.0 + u.abs()),
                "step {k}: {u} vs {v}"
            );
        }
    }
    // Without Δx carried over (only a restart at the swap), the first command after it
    // differs on a moving plant; with it, it is the running controller's.
    let mut reference = o.supervisor().unwrap();
    let mut u_prev = Vec::new();
    for k in 0..5 {
        u_prev = reference
            .on_state(t(k), t(k).to_nanos(), measurement(k))
            .input;
    }
    let expected = reference
        .on_state(t(5), t(5).to_nanos(), measurement(5))
        .input;
    let (x, y) = state(5);
    let mut carried = in_process(&o.controller, &o.initial_input).unwrap();
    carried.restart(&u_prev);
    carried.resume(&state(4).0);
    let with = carried.step(&x, &y, &o.reference).unwrap().input;
    let mut restarted = in_process(&o.controller, &o.initial_input).unwrap();
    restarted.restart(&u_prev);
    let without = restarted.step(&x, &y, &o.reference).unwrap().input;
    let max_diff = with
        .iter()
        .zip(&without)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        max_diff > 1e-6,
        "Δx must matter on a moving plant: {max_diff}"
    );
    for (u, v) in with.iter().zip(&expected) {
        assert!((u - v).abs() <= 1e-9 * (1.0 + u.abs()), "{u} vs {v}");
    }
}

#[test]
fn a_new_weight_changes_the_commands_from_the_next_step_on() {
    let o = quadrotor();
    let mut old = o.supervisor().unwrap();
    let mut new = o.supervisor().unwrap();
    for k in 0..5 {
        let a = old.on_state(t(k), t(k).to_nanos(), measurement(k));
        let b = new.on_state(t(k), t(k).to_nanos(), measurement(k));
        assert_eq!(a.input, b.input);
    }
    let heavier = in_process(&spec_with_z_weight(100.0), &o.initial_input).unwrap();
    assert!(new.replace_backend(heavier).is_ok());
    let a = old.on_state(t(5), t(5).to_nanos(), measurement(5));
    let b = new.on_state(t(5), t(5).to_nanos(), measurement(5));
    // z is below the reference (0.9 + 0.012·0.9^k against 1.0): more weight on z, more thrust.
    assert_ne!(a.input, b.input);
    assert!(
        (b.input[0] - a.input[0]).abs() > 1e-3,
        "{:?} vs {:?}",
        a.input,
        b.input
    );
}

#[test]
fn a_refused_swap_leaves_the_running_controller_untouched() {
    let o = quadrotor();
    let mut a = o.supervisor().unwrap();
    let mut twin = o.supervisor().unwrap();
    // Track a reference the narrowed envelope excludes.
    let r = vec![0.0, 0.0, 1.5, 0.0, 0.0, 0.0];
    assert_eq!(a.on_reference(Ok(r.clone())), None);
    assert_eq!(twin.on_reference(Ok(r)), None);
    for k in 0..3 {
        a.on_state(t(k), t(k).to_nanos(), measurement(k));
        twin.on_state(t(k), t(k).to_nanos(), measurement(k));
    }
    let narrow = apply(
        &o.controller,
        &[
            (
                "controller.reference_max".to_string(),
                ParameterValue::DoubleArray(vec![1.0, 1.0, 1.2, 0.1, 0.1, 1.0]),
            ),
            (
                "controller.reference_min".to_string(),
                ParameterValue::DoubleArray(vec![-1.0, -1.0, 0.0, -0.1, -0.1, -1.0]),
            ),
        ],
    )
    .unwrap();
    let b = in_process(&narrow, &o.initial_input).unwrap();
    let Err((_, e)) = twin.replace_backend(b) else {
        panic!("the reference in use is outside the new envelope")
    };
    assert!(e.0.starts_with("controller.reference_min/max"), "{e}");
    for k in 3..8 {
        let da = a.on_state(t(k), t(k).to_nanos(), measurement(k));
        let db = twin.on_state(t(k), t(k).to_nanos(), measurement(k));
        assert_eq!(da, db, "step {k}");
    }
}

#[test]
fn start_parameters_override_the_file() {
    let (_, ros) = mpc_ros::args::RosArgs::parse([
        "--ros-args",
        "-p",
        "controller.solver.iterations:=12",
        "-p",
        "controller.output_weights:=[1, 1, 5, 1, 1, 1]",
    ])
    .unwrap();
    let p = ros.parameters("/quadrotor/mpc_node").unwrap();
    let o = NodeOptions::from_parameters(&p).unwrap();
    let ControllerSpec::Linear(c) = &o.controller else {
        panic!()
    };
    assert_eq!(c.solver.iterations, 12);
    assert_eq!(c.output_weights, vec![1.0, 1.0, 5.0, 1.0, 1.0, 1.0]);
    let (_, ros) =
        mpc_ros::args::RosArgs::parse(["--ros-args", "-p", "controller.solver.iterations:=0"])
            .unwrap();
    let e =
        NodeOptions::from_parameters(&ros.parameters("/quadrotor/mpc_node").unwrap()).unwrap_err();
    assert!(
        format!("{e:#}").contains("controller.solver.iterations: must be ≥ 1"),
        "{e:#}"
    );
}

#[test]
fn the_fuzzy_ph_controller_swaps_bumplessly_and_a_new_weight_takes_over() {
    use mpc_core::plant::PhParams;
    let o = NodeOptions::defaults(mpc_ros::convert::PlantKind::Ph);
    let params = PhParams::default();
    // A pH loop near 7, tracking 6.9 (no input at a bound): the states of a slowly decreasing
    // base flow.
    let state = |k: u32| -> Result<(Vec<f64>, Vec<f64>), StateFault> {
        let q = 0.369 - 0.0005 * f64::from(k);
        let x = params.steady_state(q).unwrap().to_vec();
        let ph = params.ph(&x.clone().try_into().unwrap()).unwrap();
        Ok((x, vec![ph]))
    };
    let ts = |k: u32| Time::from_nanos(i64::from(k) * 30_000_000_000);
    let reference = Ok(vec![6.9]);
    let mut a = o.supervisor().unwrap();
    let mut same = o.supervisor().unwrap();
    let mut heavier = o.supervisor().unwrap();
    for s in [&mut a, &mut same, &mut heavier] {
        assert_eq!(s.on_reference(reference.clone()), None);
    }
    for k in 0..4 {
        a.on_state(ts(k), ts(k).to_nanos(), state(k));
        same.on_state(ts(k), ts(k).to_nanos(), state(k));
        heavier.on_state(ts(k), ts(k).to_nanos(), state(k));
    }
    // Its local solves start cold every step (warm_start: false), so the same design swapped in
    // continues bit for bit: u(k−1) and Δx carried over.
    assert!(same
        .replace_backend(in_process(&o.controller, &o.initial_input).unwrap())
        .is_ok());
    let spec = apply(
        &o.controller,
        &set(
            "controller.output_weights",
            ParameterValue::DoubleArray(vec![40.0]),
        ),
    )
    .unwrap();
    assert!(heavier
        .replace_backend(in_process(&spec, &o.initial_input).unwrap())
        .is_ok());
    let mut changed = false;
    for k in 4..8 {
        let da = a.on_state(ts(k), ts(k).to_nanos(), state(k));
        let ds = same.on_state(ts(k), ts(k).to_nanos(), state(k));
        let dh = heavier.on_state(ts(k), ts(k).to_nanos(), state(k));
        assert_eq!(da, ds, "step {k}");
        let (lo, hi) = (0.0, 0.5);
        assert!(da.input[0] > lo && da.input[0] < hi, "{da:?}");
        changed |= (dh.input[0] - da.input[0]).abs() > 1e-6;
    }
    assert!(
        changed,
        "a four times heavier pH weight changes the flow commands"
    );
}
