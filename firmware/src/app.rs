//! The link application: Measurement frames in, Command frames out.
//!
//! Bad frames are counted by the decoder and never reach the control law. A Measurement with a
//! NaN or infinity, or with dimensions the law does not expect, is answered with a [`Fault`]
//! and the last safe command stays in force ([`App::last_input`]).

use crate::counter::Counter;
use mpc_core::link::{
    encode, Command, ConstraintSummary, Decoder, Endpoint, Fault, FaultCode, FrameError, Hello,
    LinkCounters, Measurement, Message, MessageType, Stats, Vector, MAX_ENCODED, MAX_INPUT,
};
use mpc_core::status::Status;

/// Dimensions and identity of a control law, as announced in a Hello.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LawInfo {
    /// Plant state dimension of a Measurement.
    pub n_state: u8,
    /// Reference dimension.
    pub n_reference: u8,
    /// Input dimension.
    pub n_input: u8,
    /// Local models (1 for plain MPC).
    pub n_models: u8,
    /// Iteration limit per step.
    pub max_iterations: u16,
    /// Sample period in microseconds.
    pub sample_period_us: u32,
    /// Hash of the controller data.
    pub controller_hash: u32,
}

/// Outcome of one control step, as a Command carries it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepSummary {
    /// How the step ended (the Command's status byte).
    pub status: Status,
    /// Iterations run.
    pub iterations: u16,
    /// Cost J of the returned solution.
    pub cost: f32,
    /// The constrained QP's report (`Report::constraints` of a law with constraints beyond the
    /// input box), sent with the Command; `None` for a box-only law.
    pub constraints: Option<ConstraintSummary>,
}

/// What the link application needs of a controller: its identity for the Hello, one step from a
/// Measurement's layout (`state`, `reference`) to an input, a restart, and the host's choice
/// among several laws.
///
/// The control itself is the core's [`mpc_core::law::ControlLaw`] in a
/// [`mpc_core::law::Runner`]; the firmware's laws ([`crate::control::LinearLaw`],
/// [`crate::ph::PhFuzzyMpc`]) only adapt it to the Measurement layout and the generated
/// constants.
pub trait LinkLaw {
    /// Dimensions and identity.
    fn info(&self) -> LawInfo;

    /// Computes `input` (length `n_input`) from `state` (length `n_state`) and `reference`
    /// (length `n_reference`). Returns `None` if the law cannot run (no controller built in).
    fn step(&mut self, state: &[f32], reference: &[f32], input: &mut [f32]) -> Option<StepSummary>;

    /// Cost of the last step's solution, computed after the step so that it is not timed;
    /// `None` to report the summary's `cost`.
    fn cost(&self) -> Option<f32> {
        None
    }

    /// Forgets the Δx history and warm start (the next step is a k = 0 step) and takes `input`
    /// (length `n_input`, clamped into the bounds) as u(k−1). Returns `false` if it could not
    /// (wrong length, or a law without state).
    fn restart(&mut self, _input: &[f32]) -> bool {
        false
    }

    /// The host's Hello names the controller it wants (its dimensions and data hash): a law
    /// that holds several switches to the matching one. The default ignores it.
    fn select(&mut self, _wanted: &Hello) {}
}

/// The law of a firmware built without controller data: every Measurement is answered with a
/// `NotConfigured` fault.
#[derive(Clone, Copy, Debug, Default)]
pub struct NotConfigured;

impl LinkLaw for NotConfigured {
    fn info(&self) -> LawInfo {
        LawInfo {
            n_state: 0,
            n_reference: 0,
            n_input: 0,
            n_models: 0,
            max_iterations: 0,
            sample_period_us: 0,
            controller_hash: 0,
        }
    }

    fn step(&mut self, _: &[f32], _: &[f32], _: &mut [f32]) -> Option<StepSummary> {
        None
    }
}

/// The board side of the link.
///
/// # Memory
/// About 350 bytes plus the law: a [`Decoder`] and one encoded output frame.
pub struct App<L, K> {
    endpoint: Endpoint,
    law: L,
    counter: K,
    decoder: Decoder,
    last_input: Vector<MAX_INPUT>,
    commands: u32,
    faults: u32,
    out: [u8; MAX_ENCODED],
}

impl<L: LinkLaw, K: Counter> App<L, K> {
    /// An application that runs `law`, timed with `counter`, announcing itself as `endpoint`.
    pub fn new(endpoint: Endpoint, law: L, counter: K) -> Self {
        Self {
            endpoint,
            law,
            counter,
            decoder: Decoder::new(),
            last_input: Vector::new(),
            commands: 0,
            faults: 0,
            out: [0; MAX_ENCODED],
        }
    }

    /// Decoder counters.
    pub fn counters(&self) -> &LinkCounters {
        self.decoder.counters()
    }

    /// The last input computed from a good Measurement (empty before the first): the command
    /// that stays in force when a frame is bad.
    pub fn last_input(&self) -> &[f32] {
        self.last_input.as_slice()
    }

    /// The control law.
    pub fn law(&self) -> &L {
        &self.law
    }

    /// Commands and faults sent so far.
    pub fn sent(&self) -> (u32, u32) {
        (self.commands, self.faults)
    }

    /// The Hello this application sends.
    pub fn hello(&self) -> Message {
        let i = self.law.info();
        Message::Hello(Hello {
            endpoint: self.endpoint,
            n_state: i.n_state,
            n_reference: i.n_reference,
            n_input: i.n_input,
            n_models: i.n_models,
            max_iterations: i.max_iterations,
            sample_period_us: i.sample_period_us,
            controller_hash: i.controller_hash,
        })
    }

    /// Sends `msg` through `tx` as one frame.
    pub fn send(&mut self, msg: &Message, tx: &mut impl FnMut(&[u8])) {
        match msg {
            Message::Command(_) => self.commands = self.commands.wrapping_add(1),
            Message::Fault(_) => self.faults = self.faults.wrapping_add(1),
            _ => {}
        }
        // MAX_ENCODED holds every frame, so encoding cannot fail.
        if let Ok(n) = encode(msg, &mut self.out) {
            tx(&self.out[..n]);
        }
    }

    /// Takes one received byte; replies, if any, go out through `tx`.
    pub fn on_byte(&mut self, byte: u8, tx: &mut impl FnMut(&[u8])) {
        let reply = match self.decoder.push(byte) {
            None => None,
            Some(Ok(msg)) => self.handle(msg),
            Some(Err(FrameError::NonFinite {
                message_type: MessageType::Measurement,
                seq,
            })) => Some(Message::Fault(Fault {
                code: FaultCode::NonFiniteMeasurement,
                seq,
                detail: 0,
            })),
            // Other bad frames are counted by the decoder and reported through Stats.
            Some(Err(_)) => None,
        };
        if let Some(msg) = reply {
            self.send(&msg, tx);
        }
    }

    fn handle(&mut self, msg: Message) -> Option<Message> {
        match msg {
            Message::Hello(h) => {
                self.law.select(&h);
                Some(self.hello())
            }
            Message::Restart(input) => {
                let n_input = usize::from(self.law.info().n_input);
                if input.len() == n_input && self.law.restart(input.as_slice()) {
                    None
                } else {
                    Some(Message::Fault(Fault {
                        code: if n_input == 0 {
                            FaultCode::NotConfigured
                        } else {
                            FaultCode::DimensionMismatch
                        },
                        seq: 0,
                        detail: input.len() as u32,
                    }))
                }
            }
            Message::StatsRequest => Some(Message::Stats(Stats {
                counters: *self.decoder.counters(),
                commands: self.commands,
                faults: self.faults,
            })),
            Message::Measurement(m) => Some(self.control(&m)),
            // Board-to-host messages are not for us.
            Message::Command(_) | Message::Stats(_) | Message::Fault(_) => None,
        }
    }

    fn control(&mut self, m: &Measurement) -> Message {
        let info = self.law.info();
        let n_input = usize::from(info.n_input).min(MAX_INPUT);
        if m.state.len() != usize::from(info.n_state)
            || m.reference.len() != usize::from(info.n_reference)
        {
            return Message::Fault(Fault {
                code: if info.n_input == 0 {
                    FaultCode::NotConfigured
                } else {
                    FaultCode::DimensionMismatch
                },
                seq: m.seq,
                detail: (m.state.len() as u32) << 8 | m.reference.len() as u32,
            });
        }
        let mut input = [0f32; MAX_INPUT];
        let start = self.counter.now();
        let summary = self.law.step(
            m.state.as_slice(),
            m.reference.as_slice(),
            &mut input[..n_input],
        );
        let count = self.counter.since(start);
        let Some(summary) = summary else {
            return Message::Fault(Fault {
                code: FaultCode::NotConfigured,
                seq: m.seq,
                detail: 0,
            });
        };
        let cost = self.law.cost().unwrap_or(summary.cost);
        let input = Vector::from_slice(&input[..n_input]).unwrap_or_default();
        self.last_input = input;
        Message::Command(Command {
            seq: m.seq,
            status: summary.status.code(),
            iterations: summary.iterations,
            count_kind: K::KIND,
            count,
            cost,
            input,
            constraints: summary.constraints,
        })
    }
}
