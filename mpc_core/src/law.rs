//! The control law: measured state `x(k)`, output `y(k)` and reference `yʳ` in, applied input
//! `u(k)` out, one sample at a time. One trait for both runtimes — the linear MPC
//! ([`crate::controller::LinearMpc`], method §2) and the Takagi–Sugeno multi-model MPC
//! ([`crate::fuzzy::FuzzyMpc`], method §3.3) — and one owner ([`Runner`]) that the offline closed
//! loop, the ROS node's in-process backend and the firmware all use.
//!
//! A law splits what it needs into three parts, each owned by the caller so that nothing
//! allocates:
//!
//! - [`ControlLaw::Data`]: the design (condensed QP, gains, bounds), constant, borrowed; on the
//!   board it lives in flash.
//! - [`ControlLaw::State`]: the few numbers a law carries from one sample to the next
//!   (previous input, previous plant state, warm starts, validities), over a storage `B`.
//! - [`ControlLaw::Workspace`]: scratch vectors of one step, over a storage `B`.
//!
//! The law itself (`self`) holds only its run-time tuning ([`crate::controller::Settings`]:
//! iteration budget, tolerance, warm start, finish rounds), which may change between samples
//! without a redesign.
//!
//! The storage `B` is anything that is a slice of the law's scalars ([`Buffer`]): a fixed array
//! on the board, a `Vec` on the host, a borrowed `&mut [R]` anywhere.
//!
//! The design is Clarabel.rs's split of a solver into problem data, variables and work (its
//! `core/traits.rs`), and quartiq idsp's `process(&self, state: &mut S, x)`: the law is
//! immutable, every mutable byte is an argument.

use crate::fgm::SetupError;
use crate::qp::mpc::MpcReport;
use crate::real::Real;
use crate::status::Status;

/// Storage for a state or workspace: a fixed array, `&mut [R]`, or `Vec<R>`.
pub trait Buffer<R>: AsRef<[R]> + AsMut<[R]> {}

impl<R, B: AsRef<[R]> + AsMut<[R]>> Buffer<R> for B {}

/// Dimensions of a law's design.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    /// Plant states NX (the length of `x`).
    pub nx: usize,
    /// Inputs NU (the length of `u`).
    pub nu: usize,
    /// Outputs NY (the length of `y` and of the reference).
    pub ny: usize,
    /// Local models (1 for the linear MPC).
    pub models: usize,
}

/// What one [`ControlLaw::step`] did. The applied input (in the state) is always feasible.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report<R> {
    /// How the step ended.
    pub status: Status,
    /// FGM iterations performed (summed over the local models solved).
    pub iterations: u32,
    /// Active-set finish rounds (0 if off or not run).
    pub polish_rounds: u32,
    /// Whether the active-set finish verified the KKT conditions: the input is the exact QP
    /// optimum (to round-off). `false` when the finish was off, skipped or ran out of rounds,
    /// whatever the status says (an FGM early exit is `Converged` too).
    pub proved_optimal: bool,
    /// Local models solved: 1 for a solved linear step, those with `ωʲ > 0` for the fuzzy MPC,
    /// 0 when the input was held.
    pub models_solved: u32,
    /// Gradient-map norm of the last FGM iteration (scaled variables; 0 for the fuzzy MPC
    /// and the constrained solve).
    pub gradient_map_norm: R,
    /// With input-rate bounds or output limits (method §2.4.3): the constrained solve's status,
    /// active-set iterations, cost and largest violations at the applied plan; `None` for the
    /// box-only FGM.
    pub constraints: Option<MpcReport<R>>,
}

impl<R: Real> Report<R> {
    /// The report of a step that held `u(k−1)` for `status`: nothing was solved.
    pub fn held(status: Status) -> Self {
        Self {
            status,
            iterations: 0,
            polish_rounds: 0,
            proved_optimal: false,
            models_solved: 0,
            gradient_map_norm: R::ZERO,
            constraints: None,
        }
    }
}

/// A control law (see the module docs): `self` is the tuning, `Data` the constant design,
/// `State` and `Workspace` the mutable parts over the caller's storage.
pub trait ControlLaw {
    /// The scalar (f32 on the board, f32 or f64 on the host).
    type Real: Real;
    /// The checked constant data of one design, borrowing its slices for `'d` (flash).
    type Data<'d>: Copy;
    /// The mutable state over storage `B`: what the law carries from one sample to the next
    /// ([`Self::state_len`] floats: 28 for the quadrotor MPC, 70 for the six-model pH MPC).
    type State<B>;
    /// The scratch vectors of one step over storage `B` ([`Self::workspace_len`] floats: 246
    /// for the quadrotor MPC, 144 for the six-model pH MPC).
    type Workspace<B>;

    /// Dimensions of `data`.
    fn dims(data: &Self::Data<'_>) -> Dims;
    /// Input bounds `(u_min, u_max)`, NU each.
    fn input_bounds<'d>(data: &Self::Data<'d>) -> (&'d [Self::Real], &'d [Self::Real]);
    /// The safe reference envelope `(min, max)`, NY each.
    fn reference_bounds<'d>(data: &Self::Data<'d>) -> (&'d [Self::Real], &'d [Self::Real]);
    /// Scalars the state of `data` needs.
    fn state_len(data: &Self::Data<'_>) -> usize;
    /// Scalars the workspace of `data` needs.
    fn workspace_len(data: &Self::Data<'_>) -> usize;

    /// Takes `buffer` (at least [`Self::state_len`] scalars) as the state, with the previous
    /// input `u_initial` clamped into the bounds and no history (the next step is a k = 0 step).
    ///
    /// # Errors
    /// [`SetupError::Dimension`] for a short buffer or a wrong-length `u_initial`,
    /// [`SetupError::Value`] for a non-finite `u_initial`.
    fn new_state<B: Buffer<Self::Real>>(
        data: &Self::Data<'_>,
        buffer: B,
        u_initial: &[Self::Real],
    ) -> Result<Self::State<B>, SetupError>;

    /// Takes `buffer` (at least [`Self::workspace_len`] scalars) as the workspace.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] for a short buffer.
    fn new_workspace<B: Buffer<Self::Real>>(
        data: &Self::Data<'_>,
        buffer: B,
    ) -> Result<Self::Workspace<B>, SetupError>;

    /// One control step from the measured plant state `x(k)`, the measured output `y(k)` and
    /// the reference `yʳ` (constant over the horizon). On return [`Self::input`] is `u(k)`.
    ///
    /// Never fails, never panics, never allocates: wrong lengths, non-finite data or a
    /// reference outside the envelope leave `u(k−1)` applied and say why in the status; the
    /// applied input is inside the input bounds whatever happens.
    fn step<S: Buffer<Self::Real>, W: Buffer<Self::Real>>(
        &self,
        data: &Self::Data<'_>,
        state: &mut Self::State<S>,
        work: &mut Self::Workspace<W>,
        x: &[Self::Real],
        y: &[Self::Real],
        reference: &[Self::Real],
    ) -> Report<Self::Real>;

    /// Forgets the previous plant state and the warm starts (the next step uses the k = 0 rest
    /// convention, Δx = 0); keeps the previous input.
    fn restart<S>(&self, state: &mut Self::State<S>);

    /// Replaces the previous input `u(k−1)` (e.g. after a hold decided outside the law),
    /// clamped into the bounds; ignored unless it has NU finite entries.
    fn set_input<S: Buffer<Self::Real>>(
        &self,
        data: &Self::Data<'_>,
        state: &mut Self::State<S>,
        u: &[Self::Real],
    );

    /// The input applied last: `u(k−1)` before a step, `u(k)` after it.
    fn input<'s, S: Buffer<Self::Real>>(&self, state: &'s Self::State<S>) -> &'s [Self::Real];

    /// The model validities `ωʲ` of the last step (empty for a single linear model).
    fn model_weights<'s, S: Buffer<Self::Real>>(
        &self,
        state: &'s Self::State<S>,
    ) -> &'s [Self::Real];
}

/// A law with its data, state and workspace: what runs one controller.
///
/// Generic over the storage of the state (`S`) and of the workspace (`W`): the board uses
/// fixed arrays (`[f32; N]`, sized by the laws' `const fn` lengths), the host `Vec`s
/// ([`Runner::on_heap`]).
///
/// # Memory
/// The law's settings, the data's slice headers, and [`ControlLaw::state_len`] +
/// [`ControlLaw::workspace_len`] scalars in `S` and `W`.
pub struct Runner<'d, L: ControlLaw, S, W> {
    /// The law and its tuning (settings may change between steps).
    pub law: L,
    /// The constant data.
    pub data: L::Data<'d>,
    /// The state.
    pub state: L::State<S>,
    /// The scratch vectors.
    pub work: L::Workspace<W>,
}

impl<'d, L, S, W> Runner<'d, L, S, W>
where
    L: ControlLaw,
    S: Buffer<L::Real>,
    W: Buffer<L::Real>,
{
    /// `law` over `data`, its state in `state` and its workspace in `work`, with the previous
    /// input `u_initial` (clamped into the bounds).
    ///
    /// # Errors
    /// As [`ControlLaw::new_state`] and [`ControlLaw::new_workspace`].
    pub fn with_storage(
        law: L,
        data: L::Data<'d>,
        state: S,
        work: W,
        u_initial: &[L::Real],
    ) -> Result<Self, SetupError> {
        let state = L::new_state(&data, state, u_initial)?;
        let work = L::new_workspace(&data, work)?;
        Ok(Self {
            law,
            data,
            state,
            work,
        })
    }

    /// One control step ([`ControlLaw::step`]); afterwards [`Self::input`] is `u(k)`.
    #[inline]
    pub fn step(&mut self, x: &[L::Real], y: &[L::Real], reference: &[L::Real]) -> Report<L::Real> {
        self.law
            .step(&self.data, &mut self.state, &mut self.work, x, y, reference)
    }

    /// The input applied last.
    pub fn input(&self) -> &[L::Real] {
        self.law.input(&self.state)
    }

    /// The model validities of the last step (empty for a single linear model).
    pub fn model_weights(&self) -> &[L::Real] {
        self.law.model_weights(&self.state)
    }

    /// Forgets Δx history and warm starts (the next step is a k = 0 step); keeps the input.
    pub fn restart(&mut self) {
        self.law.restart(&mut self.state);
    }

    /// Replaces the previous input (clamped; ignored unless NU finite entries).
    pub fn set_input(&mut self, u: &[L::Real]) {
        self.law.set_input(&self.data, &mut self.state, u);
    }

    /// Dimensions of the data.
    pub fn dims(&self) -> Dims {
        L::dims(&self.data)
    }

    /// Input bounds `(u_min, u_max)`.
    pub fn input_bounds(&self) -> (&'d [L::Real], &'d [L::Real]) {
        L::input_bounds(&self.data)
    }

    /// The safe reference envelope `(min, max)`.
    pub fn reference_bounds(&self) -> (&'d [L::Real], &'d [L::Real]) {
        L::reference_bounds(&self.data)
    }
}

#[cfg(feature = "std")]
impl<'d, L: ControlLaw> Runner<'d, L, Vec<L::Real>, Vec<L::Real>> {
    /// `law` over `data` with its state and workspace on the heap, sized by the law.
    ///
    /// # Errors
    /// As [`ControlLaw::new_state`].
    pub fn on_heap(law: L, data: L::Data<'d>, u_initial: &[L::Real]) -> Result<Self, SetupError> {
        use crate::real::Real as _;
        let state = vec![L::Real::ZERO; L::state_len(&data)];
        let work = vec![L::Real::ZERO; L::workspace_len(&data)];
        Self::with_storage(law, data, state, work, u_initial)
    }
}
