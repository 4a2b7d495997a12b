//! The six-model fuzzy pH MPC (method §3.3) over the generated constants: the core's
//! [`FuzzyMpc`] in a [`Runner`] with fixed-size storage, adapted to the link.
//!
//! The pH is not a state: it is the root of the charge balance (method §3.2), which the plant's
//! sensor measures. So this law's Measurement carries the measured state and output together,
//! `state = [x1, x2, x3, pH]` (`n_state = NX + NY = 4`), and the reference is the target pH.
//!
//! Built from a generated file with input-rate bounds (`RATE_LIMITED`, `cfg(fgmpc_ph_rate_limited)`
//! set by `build.rs`), the law is the core's rate-limited fuzzy step: the data gets
//! `with_input_rate_max(RATE_MAX)`, every valid local QP is solved by the dual active-set method
//! with the generated options (`CONSTRAINT_ITERATIONS`, `CONSTRAINT_TOLERANCE`), and the
//! workspace is [`fuzzy_rate_workspace_len`] long.

use crate::app::{LawInfo, LinkLaw, StepSummary};
use crate::generated::ph as g;
use mpc_core::controller::Settings;
use mpc_core::fgm::{FgmSettings, SetupError};
#[cfg(fgmpc_ph_rate_limited)]
use mpc_core::fuzzy::fuzzy_rate_workspace_len;
#[cfg(not(fgmpc_ph_rate_limited))]
use mpc_core::fuzzy::fuzzy_workspace_len;
use mpc_core::fuzzy::{fuzzy_state_len, FuzzyData, FuzzyMpc, FuzzyParts};
use mpc_core::law::Runner;
use mpc_core::link::ConstraintSummary;

const STATE_LEN: usize = fuzzy_state_len(g::NX, g::NU, g::MODELS, g::N);
#[cfg(not(fgmpc_ph_rate_limited))]
const WORK_LEN: usize = fuzzy_workspace_len(g::NX, g::NU, g::NY, g::N);
#[cfg(fgmpc_ph_rate_limited)]
const WORK_LEN: usize = fuzzy_rate_workspace_len(g::NX, g::NU, g::NY, g::N);
#[cfg(fgmpc_ph_rate_limited)]
const _: () = assert!(g::CONSTRAINT_HARD_ROWS == g::N + (g::NC - 1) * g::NU);
const _: () = assert!(g::N == g::NC * g::NU);

/// Measurement length of this law: the plant state followed by the measured output.
pub const MEASURED: usize = g::NX + g::NY;

/// The generated parts with the given memberships (the generated ones, or a bench's).
fn parts(
    left: &'static [f32],
    peak: &'static [f32],
    right: &'static [f32],
) -> FuzzyParts<'static, f32> {
    FuzzyParts {
        nx: g::NX,
        nu: g::NU,
        ny: g::NY,
        nc: g::NC,
        models: g::MODELS,
        schedule_output: g::SCHEDULE_OUTPUT,
        schedule_reference_weight: g::SCHEDULE_REFERENCE_WEIGHT,
        membership_left: left,
        membership_peak: peak,
        membership_right: right,
        hessian_base: &g::HESSIAN_BASE,
        hessian_rate: &g::HESSIAN_RATE,
        lipschitz_base: &g::LIPSCHITZ_BASE,
        lipschitz_rate: &g::LIPSCHITZ_RATE,
        convexity_base: &g::CONVEXITY_BASE,
        convexity_rate: &g::CONVEXITY_RATE,
        rate_weight: &g::RATE_WEIGHT,
        state_gain: &g::STATE_GAIN,
        error_gain: &g::ERROR_GAIN,
        input_gain_base: &g::INPUT_GAIN_BASE,
        input_gain_rate: &g::INPUT_GAIN_RATE,
        scaling: &g::SCALING,
        lower: &g::LOWER,
        upper: &g::UPPER,
        u_min: &g::U_MIN,
        u_max: &g::U_MAX,
        reference_min: &g::REFERENCE_MIN,
        reference_max: &g::REFERENCE_MAX,
    }
}

/// The generated data with its input-rate bounds, if the file has them.
fn with_rate_bounds(data: FuzzyData<'static, f32>) -> Result<FuzzyData<'static, f32>, SetupError> {
    #[cfg(fgmpc_ph_rate_limited)]
    let data = data.with_input_rate_max(&g::RATE_MAX)?;
    Ok(data)
}

/// The generated fuzzy pH data as checked runtime data (with the generated input-rate bounds
/// when the file has them).
///
/// # Errors
/// [`SetupError`] if the generated slices do not fit each other (a generator bug).
pub fn ph_data() -> Result<FuzzyData<'static, f32>, SetupError> {
    FuzzyData::new(parts(
        &g::MEMBERSHIP_LEFT,
        &g::MEMBERSHIP_PEAK,
        &g::MEMBERSHIP_RIGHT,
    ))
    .and_then(with_rate_bounds)
}

/// The same local models with memberships that overlap everywhere (left feet at the first peak,
/// right feet at the last), so that inside the range every model has ωʲ > 0 and all six are
/// solved: the paper's cost of a fuzzy step, for the benchmark. Not a controller design.
///
/// # Errors
/// As [`ph_data`].
pub fn ph_data_all_models_valid() -> Result<FuzzyData<'static, f32>, SetupError> {
    static LEFT: [f32; g::MODELS] = [g::MEMBERSHIP_PEAK[0]; g::MODELS];
    static RIGHT: [f32; g::MODELS] = [g::MEMBERSHIP_PEAK[g::MODELS - 1]; g::MODELS];
    FuzzyData::new(parts(&LEFT, &g::MEMBERSHIP_PEAK, &RIGHT)).and_then(with_rate_bounds)
}

/// The generated solver settings (FGM iterations per local model, tolerance, warm start; the
/// fuzzy runtime has no active-set finish).
pub fn ph_settings() -> Settings<f32> {
    Settings {
        fgm: FgmSettings {
            max_iterations: g::ITERATIONS,
            tolerance: g::TOLERANCE,
        },
        warm_start: g::WARM_START,
        polish_rounds: 0,
    }
}

/// The pH law's workspace: an array in the law (on the stack) box-only; with input-rate bounds
/// (623 f32 for Nc = 10) static in `.bss`, one pH law at a time, as the linear law's
/// ([`crate::control`]): the link application's frames hold the law several times, and on the
/// stack the larger workspace took the high-water mark from 8.4 to 15.5 KB of the 16 KB
/// reserve.
#[cfg(not(fgmpc_ph_rate_limited))]
pub type WorkBuffer = [f32; WORK_LEN];
/// The pH law's workspace (see the box-only alias): static, in `.bss`.
#[cfg(fgmpc_ph_rate_limited)]
pub type WorkBuffer = &'static mut [f32; WORK_LEN];

/// The pH law, its data, state and workspace: flash constants, f32 arrays in RAM.
pub type PhRunner = Runner<'static, FuzzyMpc<f32>, [f32; STATE_LEN], WorkBuffer>;

/// The runner of the box-only law: state and workspace in it.
#[cfg(not(fgmpc_ph_rate_limited))]
fn runner(law: FuzzyMpc<f32>, data: FuzzyData<'static, f32>) -> Result<PhRunner, SetupError> {
    Runner::with_storage(law, data, [0.0; STATE_LEN], [0.0; WORK_LEN], &g::U_INITIAL)
}

/// The runner of the rate-limited law over the static workspace.
#[cfg(fgmpc_ph_rate_limited)]
fn runner(law: FuzzyMpc<f32>, data: FuzzyData<'static, f32>) -> Result<PhRunner, SetupError> {
    let work = storage::take_workspace().ok_or(SetupError::Dimension(
        "the pH law's static workspace is in use (one rate-limited pH law at a time)",
    ))?;
    let runner = Runner::with_storage(law, data, [0.0; STATE_LEN], work, &g::U_INITIAL);
    if runner.is_err() {
        storage::release();
    }
    runner
}

#[cfg(fgmpc_ph_rate_limited)]
mod storage {
    use super::{WorkBuffer, WORK_LEN};
    use core::cell::UnsafeCell;
    use core::sync::atomic::{AtomicBool, Ordering};

    /// The workspace of the one rate-limited pH law alive at a time, in `.bss`.
    pub(super) struct Storage {
        work: UnsafeCell<[f32; WORK_LEN]>,
        pub(super) taken: AtomicBool,
    }

    // SAFETY: the buffer is handed out only through `take_workspace`, to one owner at a time
    // (the flag), who gives it back when it is dropped.
    unsafe impl Sync for Storage {}

    pub(super) static STORAGE: Storage = Storage {
        work: UnsafeCell::new([0.0; WORK_LEN]),
        taken: AtomicBool::new(false),
    };

    /// The static workspace, zeroed, or `None` while another pH law holds it.
    pub(super) fn take_workspace() -> Option<WorkBuffer> {
        if STORAGE.taken.swap(true, Ordering::Acquire) {
            return None;
        }
        // SAFETY: the flag was clear, so no other reference to the buffer exists (the previous
        // owner's died with it, see `Drop for PhFuzzyMpc`) until this owner clears it again.
        let work = unsafe { &mut *STORAGE.work.get() };
        work.fill(0.0);
        Some(work)
    }

    /// Gives the workspace back.
    pub(super) fn release() {
        STORAGE.taken.store(false, Ordering::Release);
    }
}

/// The fuzzy pH MPC with its generated f32 data, for the link.
///
/// # Memory
/// Constants in flash (`generated::ph`: 6 models × 298 + 8 f32, 7.2 KB); in RAM
/// `STATE_LEN + WORK_LEN` f32 (70 + 144 for Nc = 10: 856 bytes, in the law; with input-rate
/// bounds 70 in the law + 623 in `.bss`: 2 772 bytes) plus slice headers.
pub struct PhFuzzyMpc {
    runner: PhRunner,
    models_solved: u32,
}

#[cfg(fgmpc_ph_rate_limited)]
impl Drop for PhFuzzyMpc {
    fn drop(&mut self) {
        storage::release();
    }
}

impl PhFuzzyMpc {
    /// The controller over `data` with `settings`, starting from the generated initial input.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks, or [`SetupError::Dimension`] with input-rate bounds
    /// while another pH law is alive (it holds the static workspace).
    pub fn with_data(
        data: FuzzyData<'static, f32>,
        settings: Settings<f32>,
    ) -> Result<Self, SetupError> {
        #[cfg(not(fgmpc_ph_rate_limited))]
        let law = FuzzyMpc::new(settings);
        // The local dual active-set solves' options (cold-started: H(λ) changes every sample).
        #[cfg(fgmpc_ph_rate_limited)]
        let law = FuzzyMpc::new(settings).with_constrained(mpc_core::qp::QpSettings {
            max_iterations: g::CONSTRAINT_ITERATIONS,
            tolerance: g::CONSTRAINT_TOLERANCE,
            warm_start: false,
        });
        Ok(Self {
            runner: runner(law, data)?,
            models_solved: 0,
        })
    }

    /// The generated controller with `settings`.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks.
    pub fn new(settings: Settings<f32>) -> Result<Self, SetupError> {
        Self::with_data(ph_data()?, settings)
    }

    /// Forgets Δx history and warm starts and takes `input` (clamped) as the previous input;
    /// returns `false` and changes nothing unless `input` has NU finite entries.
    pub fn reset_to(&mut self, input: &[f32]) -> bool {
        if input.len() != g::NU || !input.iter().all(|u| u.is_finite()) {
            return false;
        }
        self.runner.restart();
        self.runner.set_input(input);
        true
    }

    /// The law, its data, state and workspace.
    pub fn runner(&self) -> &PhRunner {
        &self.runner
    }

    /// Local models solved in the last step.
    pub fn models_solved(&self) -> u32 {
        self.models_solved
    }

    /// Validities ωʲ of the last step.
    pub fn validities(&self) -> &[f32] {
        self.runner.model_weights()
    }
}

impl LinkLaw for PhFuzzyMpc {
    fn info(&self) -> LawInfo {
        LawInfo {
            n_state: MEASURED as u8,
            n_reference: g::NY as u8,
            n_input: g::NU as u8,
            n_models: g::MODELS as u8,
            max_iterations: self.runner.law.settings.fgm.max_iterations.min(65_535) as u16,
            sample_period_us: g::SAMPLE_PERIOD_US,
            controller_hash: g::CONTROLLER_HASH,
        }
    }

    fn step(&mut self, state: &[f32], reference: &[f32], input: &mut [f32]) -> Option<StepSummary> {
        let (x, y) = state.split_at(g::NX.min(state.len()));
        let report = self.runner.step(x, y, reference);
        self.models_solved = report.models_solved;
        for (u, v) in input.iter_mut().zip(self.runner.input()) {
            *u = *v;
        }
        Some(StepSummary {
            status: report.status,
            iterations: report.iterations.min(65_535) as u16,
            // The blended move solves no single QP, so there is no objective to report.
            cost: 0.0,
            // With input-rate bounds: the blend's summary of the local constrained solves.
            constraints: report
                .constraints
                .as_ref()
                .map(ConstraintSummary::from_report),
        })
    }

    fn restart(&mut self, input: &[f32]) -> bool {
        self.reset_to(input)
    }
}
