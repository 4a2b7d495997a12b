//! The quadrotor MPC (method §3.1) over the generated constants: the core's
//! [`LinearMpc`] in a [`Runner`] with fixed-size storage, adapted to the link (the Measurement
//! carries x(k); the board forms y = C x).

use crate::app::{LawInfo, LinkLaw, StepSummary};
use crate::generated::quadrotor as q;
use mpc_core::controller::{state_len, workspace_len, ControllerData, ControllerParts};
use mpc_core::controller::{LinearMpc, Settings};
use mpc_core::fgm::{FgmSettings, SetupError};
use mpc_core::law::Runner;

const STATE_LEN: usize = state_len(q::NX, q::NU, q::N);
const WORK_LEN: usize = workspace_len(q::NX, q::NY, q::N);
const _: () = assert!(q::N == q::NC * q::NU);

/// The quadrotor's law, data, state and workspace: flash constants, f32 arrays in RAM.
pub type QuadrotorRunner = Runner<'static, LinearMpc<f32>, [f32; STATE_LEN], [f32; WORK_LEN]>;

/// The quadrotor MPC with its generated f32 data, for the link.
///
/// # Memory
/// Constants in flash (see `generated::quadrotor`); in RAM `STATE_LEN + WORK_LEN` f32
/// (28 + 246 for the quadrotor: 1096 bytes), the output y, plus the data's slice headers.
pub struct QuadrotorMpc {
    runner: QuadrotorRunner,
    output: [f32; q::NY],
}

/// The generated quadrotor data as checked runtime data.
///
/// # Errors
/// [`SetupError`] if the generated slices do not fit each other (a generator bug).
pub fn quadrotor_data() -> Result<ControllerData<'static, f32>, SetupError> {
    ControllerData::new(ControllerParts {
        nx: q::NX,
        nu: q::NU,
        ny: q::NY,
        nc: q::NC,
        hessian: &q::HESSIAN,
        inv_lipschitz: q::INV_LIPSCHITZ,
        momentum: q::MOMENTUM,
        state_gain: &q::STATE_GAIN,
        error_gain: &q::ERROR_GAIN,
        input_gain: &q::INPUT_GAIN,
        scaling: &q::SCALING,
        u_min: &q::U_MIN,
        u_max: &q::U_MAX,
        lower: &q::LOWER,
        upper: &q::UPPER,
        reference_min: &q::REFERENCE_MIN,
        reference_max: &q::REFERENCE_MAX,
    })
    .and_then(|d| {
        if q::HESSIAN_INVERSE.is_empty() {
            Ok(d)
        } else {
            d.with_hessian_inverse(&q::HESSIAN_INVERSE)
        }
    })
}

/// The generated solver settings (iterations, tolerance, warm start, finish rounds).
pub fn quadrotor_settings() -> Settings<f32> {
    Settings {
        fgm: FgmSettings {
            max_iterations: q::ITERATIONS,
            tolerance: q::TOLERANCE,
        },
        warm_start: q::WARM_START,
        polish_rounds: q::POLISH_ROUNDS,
    }
}

impl QuadrotorMpc {
    /// The controller with `settings`, starting from the hover input.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks.
    pub fn new(settings: Settings<f32>) -> Result<Self, SetupError> {
        Ok(Self {
            runner: Runner::with_storage(
                LinearMpc::new(settings),
                quadrotor_data()?,
                [0.0; STATE_LEN],
                [0.0; WORK_LEN],
                &q::U_INITIAL,
            )?,
            output: [0.0; q::NY],
        })
    }

    /// Forgets the previous state and warm start and sets the previous input back to hover:
    /// the next step is a k = 0 step.
    pub fn reset(&mut self) {
        self.runner.restart();
        self.runner.set_input(&q::U_INITIAL);
    }

    /// The law, its data, state and workspace.
    pub fn runner(&self) -> &QuadrotorRunner {
        &self.runner
    }

    /// QP objective `½ zᵀ H z + fᵀ z` of the last solution in scaled variables (without the
    /// measurement-dependent constant of method §2.3's full J, which the host can add).
    pub fn objective(&self) -> f32 {
        let r = &self.runner;
        r.data
            .qp()
            .cost(r.state.solution(), r.work.linear_term(q::N))
    }
}

impl LinkLaw for QuadrotorMpc {
    fn info(&self) -> LawInfo {
        LawInfo {
            n_state: q::NX as u8,
            n_reference: q::NY as u8,
            n_input: q::NU as u8,
            n_models: 1,
            max_iterations: self.runner.law.settings.fgm.max_iterations.min(65_535) as u16,
            sample_period_us: q::SAMPLE_PERIOD_US,
            controller_hash: q::CONTROLLER_HASH,
        }
    }

    fn step(&mut self, state: &[f32], reference: &[f32], input: &mut [f32]) -> Option<StepSummary> {
        // y = C x (eq. 29: positions and angles). Fixed sizes let the compiler unroll it; the
        // sum is the same (`Iterator::sum` in index order) as the host's.
        let Ok(x) = <&[f32; q::NX]>::try_from(state) else {
            return None;
        };
        for (i, y) in self.output.iter_mut().enumerate() {
            let row: &[f32; q::NX] = q::OUTPUT_MATRIX[i * q::NX..(i + 1) * q::NX]
                .try_into()
                .unwrap_or(&[0.0; q::NX]);
            *y = row.iter().zip(x).map(|(c, x)| c * x).sum();
        }
        let report = self.runner.step(state, &self.output, reference);
        for (u, v) in input.iter_mut().zip(self.runner.input()) {
            *u = *v;
        }
        Some(StepSummary {
            status: report.status,
            iterations: report.iterations.min(65_535) as u16,
            cost: 0.0,
        })
    }

    fn cost(&self) -> Option<f32> {
        Some(self.objective())
    }

    fn restart(&mut self, input: &[f32]) -> bool {
        if input.len() != q::NU || !input.iter().all(|u| u.is_finite()) {
            return false;
        }
        self.runner.restart();
        self.runner.set_input(input);
        true
    }
}
