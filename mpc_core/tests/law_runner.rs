//! The one control-law owner: `law::Runner` gives the same bits whatever its storage (fixed
//! arrays as on the board, borrowed slices, `Vec`s as on the host), for both laws, and its
//! steps never fail: bad measurements hold the input with a status from the one table.

use mpc_core::controller::{state_len, workspace_len, LinearMpc, Settings};
use mpc_core::design::fuzzy::{ph_fuzzy_design, FuzzyConfig};
use mpc_core::design::quadrotor::{paper_problem, paper_scenario};
use mpc_core::design::{Design, HostController, HostFuzzy, Preconditioner};
use mpc_core::fuzzy::{fuzzy_state_len, fuzzy_workspace_len, FuzzyMpc};
use mpc_core::law::{ControlLaw, Report, Runner};
use mpc_core::plant::{PhParams, QuadrotorParams};
use mpc_core::status::Status;

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn linear_mpc_runs_the_same_on_arrays_slices_and_vecs() {
    const N: usize = 12;
    const S: usize = state_len(12, 4, N);
    const W: usize = workspace_len(12, 6, N);
    let params = QuadrotorParams::default();
    let s = paper_scenario(&params);
    let design = Design::new(paper_problem(&params), Preconditioner::Jacobi).unwrap();
    let buffers = design.buffers::<f32>();
    let settings = Settings::<f32>::plain(30);
    let u0: Vec<f32> = s.u_prev.iter().map(|v| *v as f32).collect();
    let law = LinearMpc::new(settings);
    let data = buffers.data().unwrap();
    assert_eq!(
        (
            LinearMpc::<f32>::state_len(&data),
            LinearMpc::<f32>::workspace_len(&data)
        ),
        (S, W)
    );
    let mut on_heap = HostController::new(&buffers, settings, &u0).unwrap();
    let mut arrays = Runner::with_storage(law, data, [0f32; S], [0f32; W], &u0).unwrap();
    let (mut sb, mut wb) = (vec![0f32; S], vec![0f32; W]);
    let mut slices = Runner::with_storage(law, data, &mut sb[..], &mut wb[..], &u0).unwrap();
    let reference: Vec<f32> = s.reference.iter().map(|v| *v as f32).collect();
    let mut x: Vec<f32> = s.x0.iter().map(|v| *v as f32).collect();
    for k in 0..5 {
        let y: Vec<f32> = QuadrotorParams::output(&s.x0)
            .iter()
            .map(|v| *v as f32)
            .collect();
        let a = on_heap.step(&x, &y, &reference);
        let b = arrays.step(&x, &y, &reference);
        let c = slices.step(&x, &y, &reference);
        assert!(a.status.solved(), "k = {k}: {a:?}");
        assert_eq!((a, a), (b, c), "k = {k}");
        assert_eq!(bits(on_heap.input()), bits(arrays.input()));
        assert_eq!(bits(on_heap.input()), bits(slices.input()));
        assert!(on_heap.model_weights().is_empty());
        x[0] += 0.01;
    }
}

#[test]
fn fuzzy_mpc_runs_the_same_on_arrays_and_vecs() {
    const N: usize = 10;
    const S: usize = fuzzy_state_len(3, 1, 6, N);
    const W: usize = fuzzy_workspace_len(3, 1, 1, N);
    let p = PhParams::default();
    let design = ph_fuzzy_design(&p, FuzzyConfig::default(), Preconditioner::Jacobi).unwrap();
    let buffers = design.buffers::<f32>();
    let settings = Settings::<f32>::plain(50);
    let data = buffers.data().unwrap();
    assert_eq!(
        (
            FuzzyMpc::<f32>::state_len(&data),
            FuzzyMpc::<f32>::workspace_len(&data)
        ),
        (S, W)
    );
    let mut on_heap = HostFuzzy::new(&buffers, settings, &[0.3]).unwrap();
    let mut arrays =
        Runner::with_storage(FuzzyMpc::new(settings), data, [0f32; S], [0f32; W], &[0.3]).unwrap();
    let x: Vec<f32> = p
        .steady_state(0.3)
        .unwrap()
        .iter()
        .map(|v| *v as f32)
        .collect();
    let y = [p.ph(&p.steady_state(0.3).unwrap()).unwrap() as f32];
    for r in [4.5f32, 6.0, 7.3] {
        let a = on_heap.step(&x, &y, &[r]);
        let b = arrays.step(&x, &y, &[r]);
        assert!(a.status.solved() && a.models_solved >= 1, "{a:?}");
        assert_eq!(a, b);
        assert_eq!(bits(on_heap.input()), bits(arrays.input()));
        assert_eq!(bits(on_heap.model_weights()), bits(arrays.model_weights()));
        let sum: f32 = arrays.model_weights().iter().sum();
        assert!((sum - 1.0).abs() < 1e-6, "{sum}");
    }
    // A restart with a new input gives the same next step as a fresh owner.
    on_heap.restart();
    on_heap.set_input(&[0.2]);
    let mut fresh = HostFuzzy::new(&buffers, settings, &[0.2]).unwrap();
    assert_eq!(on_heap.step(&x, &y, &[5.0]), fresh.step(&x, &y, &[5.0]));
    assert_eq!(bits(on_heap.input()), bits(fresh.input()));
}

#[test]
fn bad_measurements_hold_the_input_with_a_status_from_the_one_table() {
    let params = QuadrotorParams::default();
    let s = paper_scenario(&params);
    let design = Design::new(paper_problem(&params), Preconditioner::Jacobi).unwrap();
    let buffers = design.buffers::<f64>();
    let mut c = HostController::new(&buffers, Settings::plain(30), &s.u_prev).unwrap();
    let y = QuadrotorParams::output(&s.x0);
    let held = |status| Report::<f64>::held(status);
    let mut nan = s.x0.to_vec();
    nan[3] = f64::NAN;
    let far = [0.0, 0.0, 1e9, 0.0, 0.0, 0.0];
    for (x, y, r, status) in [
        (&s.x0[..11], &y[..], &s.reference[..], Status::InvalidState),
        (&s.x0[..], &y[..5], &s.reference[..], Status::InvalidState),
        (
            &s.x0[..],
            &y[..],
            &s.reference[..5],
            Status::InvalidReference,
        ),
        (&nan[..], &y[..], &s.reference[..], Status::NonFiniteInput),
        (&s.x0[..], &y[..], &far[..], Status::InvalidReference),
    ] {
        assert_eq!(c.step(x, y, r), held(status));
        assert_eq!(c.input(), &s.u_prev[..], "{status:?}: u(k−1) is held");
    }
    assert!(c.step(&s.x0, &y, &s.reference).status.solved());
}
