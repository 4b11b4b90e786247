//! The live loop: the pacer wakes it, [`Daemon::tick`] reads the ports into the step's
//! input, runs the step, sends the command, hands the episode reports, telemetry and
//! fault changes to the [`outbox`] thread, and the tick to the recorder.
//! Everything is allocated in [`Daemon::start`]; a tick allocates and frees nothing
//! (tests/allocations.rs counts, on real ports).
//!
//! An IPC failure inside a tick is counted and is a fault (the arm holds), never a
//! return from the middle of a swing; only commands that cannot be sent for a whole
//! second end the loop — the backend's own timeout then holds the arm.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use rally_core::check::ConfigError;
use rally_core::estimation::EstimatorConfig;
use rally_core::movement::ProMp;
use rally_core::policy::GaussianPolicy;
use rally_ipc::iceoryx2::port::update_connections::UpdateConnections;
use rally_ipc::iceoryx2::prelude::ZeroCopySend;
use rally_ipc::messages::{BallObservation, JointCommand, JointState};
use rally_ipc::{IpcError, Publisher, Subscriber, open_node_with_prefix, services};

use crate::config::RallydConfig;
use crate::controller::{Controller, StartError};
use crate::inputs::{Received, publisher_id};
use crate::lock::{ArmLock, LockError};
use crate::mailbox::{LoopSide, mailboxes};
use crate::outbox::{self, Outbox};
use crate::pacer::{OwnTimer, Pacer, StateClocked, Wake};
use crate::record::{RecordError, Recorder, Setup, TickRecord};
use crate::requests;
use crate::step::{Finished, Input, Mode, OBSERVATION_CAPACITY, STATE_CAPACITY, Step};
use crate::telemetry::LoopTiming;
use rally_program::clock::{monotonic_ns, setup_realtime};

/// Commands that fail to send this many ticks in a row end the loop (a second at 500 Hz).
const UNSENDABLE_TICKS: u32 = 500;

/// What rallyd runs with.
pub struct Options {
    pub config: RallydConfig,
    pub mode: Mode,
    /// Record every tick to this file (JSON lines), for `--replay`.
    pub record: Option<PathBuf>,
    /// The iceoryx2 domain (its file prefix; iceoryx2's default when None).
    pub prefix: Option<String>,
}

/// Why rallyd could not start, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Files(#[from] FilesError),
    #[error(transparent)]
    Start(#[from] StartError),
    #[error(transparent)]
    Lock(#[from] LockError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("another process publishes joint commands already: {0}")]
    SecondController(IpcError),
    #[error("the recording: {0}")]
    Record(#[from] RecordError),
    #[error("installing the signal handler: {0}")]
    Signal(#[from] ctrlc::Error),
    #[error("joint commands could not be sent for {UNSENDABLE_TICKS} ticks in a row")]
    Unsendable,
}

impl RunError {
    /// A start refused for what rallyd was given (a file, or files that do not fit
    /// together), not for the machine: the binary exits 2 for it, as for a bad config.
    pub fn is_refusal(&self) -> bool {
        matches!(self, Self::Files(_) | Self::Start(_))
    }
}

/// A file the config names that could not be read, or is not what it should be.
#[derive(Debug, thiserror::Error)]
pub enum FilesError {
    #[error("reading {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Invalid { path: PathBuf, source: ConfigError },
}

/// The files the config names, read and checked.
pub struct Files {
    pub urdf: String,
    pub promp: ProMp,
    pub policy: GaussianPolicy,
    pub estimator: EstimatorConfig,
}

impl Files {
    pub fn read(config: &RallydConfig) -> Result<Self, FilesError> {
        let read = |path: &Path| {
            rally_program::read_text(path).map_err(|source| FilesError::Read {
                path: path.to_owned(),
                source,
            })
        };
        let invalid = |path: &Path| {
            let path = path.to_owned();
            move |source| FilesError::Invalid { path, source }
        };
        let f = &config.files;
        let urdf = read(&f.urdf)?;
        let promp = ProMp::from_json(&read(&f.promp)?).map_err(invalid(&f.promp))?;
        let policy = match &f.policy {
            Some(path) => GaussianPolicy::from_json(&read(path)?).map_err(invalid(path))?,
            // The zero policy: θ = 0, the ProMP's own mean at the hit.
            None => GaussianPolicy::episodic(
                &nalgebra::DVector::zeros(rally_core::hitting::ACTION_DIM),
                &nalgebra::DVector::from_element(rally_core::hitting::ACTION_DIM, 0.5),
            ),
        };
        let estimator = match &f.estimator {
            Some(path) => EstimatorConfig::from_toml_str(&read(path)?).map_err(invalid(path))?,
            None => EstimatorConfig::rally(),
        };
        Ok(Self {
            urdf,
            promp,
            policy,
            estimator,
        })
    }
}

/// The loop's ports, and their node (dropped after them).
struct Ports {
    states: Subscriber<JointState>,
    observations: Subscriber<BallObservation>,
    commands: Publisher<JointCommand>,
    _node: rally_ipc::Node,
}

impl Ports {
    /// rallyd's ports in `prefix`'s domain. Commands first: iceoryx2 refuses a second
    /// publisher (another controller).
    fn open(prefix: Option<&str>) -> Result<Self, RunError> {
        let node = open_node_with_prefix("rallyd", prefix)?;
        let commands = services::JOINT_COMMAND
            .publisher(&node)
            .map_err(RunError::SecondController)?;
        Ok(Self {
            states: services::JOINT_STATE.subscriber(&node)?,
            observations: services::OBSERVATIONS.subscriber(&node)?,
            commands,
            _node: node,
        })
    }
}

/// rallyd running: its step, ports, mailboxes, outbox, timing and recorder.
pub struct Daemon {
    step: Step,
    ports: Ports,
    mail: LoopSide,
    outbox: Outbox,
    outbox_thread: Option<JoinHandle<()>>,
    timing: LoopTiming,
    recorder: Option<(Recorder, JoinHandle<Result<(), RecordError>>)>,
    requests: Option<JoinHandle<()>>,
    pub stop: Arc<AtomicBool>,
    states: [Received<JointState>; STATE_CAPACITY],
    observations: [Received<BallObservation>; OBSERVATION_CAPACITY],
    /// IPC failures of this tick, reported to the step at the next.
    ipc_errors: u32,
    unsendable: u32,
    /// Commands sent: each loans one sample from iceoryx2.
    sent: u64,
    mode: Mode,
    period_ns: u64,
    spin_ns: u64,
    _lock: ArmLock,
}

impl Daemon {
    /// Takes the arm's lock, reads and checks the files, opens the ports and starts the
    /// request thread (and the recorder). `stop` ends the loop, safely.
    pub fn start(options: &Options, stop: Arc<AtomicBool>) -> Result<Self, RunError> {
        let prefix = options.prefix.as_deref();
        let lock = ArmLock::acquire(prefix)?;
        let config = &options.config;
        let files = Files::read(config)?;
        let controller = Controller::new(
            config.clone(),
            &files.urdf,
            &files.promp,
            files.policy.clone(),
            &files.estimator,
        )?;
        let step = Step::new(controller, options.mode);
        let (request_side, mail) = mailboxes();
        let (log, recorder) = match &options.record {
            Some(path) => {
                let (log, policies) = std::sync::mpsc::channel();
                let setup = Setup {
                    config: config.clone(),
                    urdf: files.urdf.clone(),
                    promp: files.promp.clone(),
                    estimator: files.estimator.clone(),
                    policy: files.policy.clone(),
                    mode: options.mode,
                };
                (Some(log), Some(Recorder::start(path, &setup, policies)?))
            }
            None => (None, None),
        };
        let ports = Ports::open(prefix)?;
        let (outbox, outbox_thread) = outbox::start(prefix)?;
        let requests = requests::serve(
            prefix,
            request_side,
            files.promp.dof(),
            step.controller().target(),
            log,
            stop.clone(),
        )?;
        Ok(Self {
            step,
            ports,
            mail,
            outbox,
            outbox_thread: Some(outbox_thread),
            timing: LoopTiming::new(options.mode == Mode::RealTime),
            recorder,
            requests: Some(requests),
            stop,
            states: [Received::<JointState>::EMPTY; STATE_CAPACITY],
            observations: [Received::<BallObservation>::EMPTY; OBSERVATION_CAPACITY],
            ipc_errors: 0,
            unsendable: 0,
            sent: 0,
            mode: options.mode,
            period_ns: rally_ipc::to_ns(config.control.period),
            spin_ns: config.realtime.spin_us * 1000,
            _lock: lock,
        })
    }

    /// The pacer of this daemon's mode.
    pub fn pacer(&self, config: &RallydConfig) -> Box<dyn Pacer> {
        let timeout = |t: f64| rally_ipc::to_ns(t);
        match self.mode {
            Mode::RealTime => Box::new(OwnTimer::new(self.period_ns, self.spin_ns)),
            Mode::Lockstep => Box::new(StateClocked::lockstep(
                self.period_ns,
                timeout(config.control.lockstep_state_timeout),
            )),
            Mode::ClockedByBackend => Box::new(StateClocked::by_backend(
                self.period_ns,
                timeout(config.control.state_timeout),
                self.spin_ns,
            )),
        }
    }

    /// Runs the loop until `stop` is set and the arm is at rest (a swing under way is
    /// finished and retracted first), or commands cannot be sent.
    pub fn run(&mut self, pacer: &mut dyn Pacer) -> Result<(), RunError> {
        crate::allocator::mark_loop_thread();
        let never = AtomicBool::new(false);
        loop {
            let stopping = self.stop.load(Ordering::SeqCst);
            if stopping && self.step.controller().may_stop() {
                return Ok(());
            }
            let states = &self.ports.states;
            let mut state_waiting = || states.has_samples().unwrap_or(true);
            let wake_on = if stopping { &never } else { &*self.stop };
            let Some(wake) = pacer.wait(&mut state_waiting, wake_on) else {
                continue;
            };
            self.tick(wake)?;
        }
    }

    /// One tick, from the pacer's wake: drain the inputs, step, send what the step
    /// produced, record the tick.
    pub fn tick(&mut self, wake: Wake) -> Result<(), RunError> {
        if let Some(late) = wake.late_ns {
            self.timing.lateness(late);
        }
        self.timing.overruns += wake.missed;
        let state_count = drain_newest(&self.ports.states, &mut self.states, &mut self.ipc_errors);
        let observation_count = drain(
            &self.ports.observations,
            &mut self.observations,
            &mut self.ipc_errors,
        );
        let policy = self.mail.policies.pop().ok();
        let offered = policy.as_ref().map(|(version, _)| *version);
        let target = self.mail.targets.pop().ok();
        let ipc_errors = std::mem::take(&mut self.ipc_errors) + self.outbox.take_errors();
        let began = monotonic_ns();
        let output = self.step.step(Input {
            wall_ns: wake.wall_ns,
            states: &self.states[..state_count],
            observations: &self.observations[..observation_count],
            policy,
            target,
            ipc_errors,
        });
        if output.committed {
            self.timing.commit(monotonic_ns() - began);
        }
        let command = output.command.map(|command| self.send_command(command));
        self.hand_over(&output.episodes);
        self.retire_policies();
        if let Some((recorder, _)) = self.recorder.as_mut() {
            recorder.push(&TickRecord {
                tick: self.timing.ticks,
                wall_ns: wake.wall_ns,
                state_count,
                states: self.states,
                observation_count,
                observations: self.observations,
                policy: offered,
                target,
                ipc_errors,
                command,
                episodes: output.episodes,
            });
        }
        self.timing.ticks += 1;
        // A subscriber of the commands that joined since (a view, a second backend's
        // attempt): its connection is set up here, after the command is out.
        let _ = self.ports.commands.update_connections();
        if self.unsendable >= UNSENDABLE_TICKS {
            return Err(RunError::Unsendable);
        }
        Ok(())
    }

    /// Hands the episode reports the tick finished, the fault changes and, when due,
    /// telemetry to the outbox.
    fn hand_over(&mut self, episodes: &Finished) {
        let mut handed = !episodes.is_empty();
        for report in episodes.as_slice() {
            self.outbox.episode(*report);
        }
        while let Some(change) = self.step.take_fault_change() {
            self.outbox.fault(change);
            handed = true;
        }
        if self.timing.due(self.step.phase(), self.step.faults()) {
            self.outbox
                .telemetry(self.timing.stamp(self.step.telemetry()));
            handed = true;
        }
        if handed {
            self.outbox.wake();
        }
    }

    /// `command`, stamped and sent; a send that fails is counted (and, in a row, ends
    /// the loop).
    fn send_command(&mut self, mut command: JointCommand) -> JointCommand {
        command.published_ns = monotonic_ns();
        self.sent += 1;
        if self.ports.commands.send_copy(command).is_err() {
            self.ipc_errors += 1;
            self.unsendable += 1;
        } else {
            self.unsendable = 0;
        }
        command
    }

    /// Policies the step replaced go back to the request thread, which frees them: the
    /// loop thread never does.
    fn retire_policies(&mut self) {
        while let Some(old) = self.step.take_retired() {
            if let Err(rtrb::PushError::Full(old)) = self.mail.retired.push(old) {
                self.step.keep_retired(old);
                break;
            }
        }
    }

    pub fn step(&self) -> &Step {
        &self.step
    }

    pub fn ticks(&self) -> u64 {
        self.timing.ticks
    }

    /// Commands sent so far (each loans one sample from iceoryx2).
    pub fn samples_sent(&self) -> u64 {
        self.sent
    }

    pub fn overruns(&self) -> u64 {
        self.timing.overruns
    }

    /// Stops the request thread and the recorder; says what was recorded.
    pub fn finish(mut self) -> String {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(requests) = self.requests.take() {
            let _ = requests.join();
        }
        self.outbox.close();
        if let Some(outbox) = self.outbox_thread.take() {
            let _ = outbox.join();
        }
        let (ticks, overruns) = (self.timing.ticks, self.timing.overruns);
        let mut summary = format!(
            "stopped after {ticks} ticks, {overruns} overruns, {} episodes",
            self.step.controller().episodes()
        );
        if let Some((recorder, writer)) = self.recorder.take() {
            let dropped = recorder.dropped();
            // Dropping the control thread's end lets the writer finish the file.
            drop(recorder);
            summary += &match writer.join() {
                Ok(Ok(())) if dropped > 0 => {
                    format!("; recorded, {dropped} ticks dropped (the disk fell behind)")
                }
                Ok(Ok(())) => "; recorded every tick".to_owned(),
                Ok(Err(e)) => format!("; the recording failed: {e}"),
                Err(_) => "; the recorder thread panicked".to_owned(),
            };
        }
        summary
    }
}

/// The next sample of `subscriber` with who sent it; None when none waits, or when the
/// receive failed (counted in `ipc_errors`: it ends the drain for this tick).
fn receive<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    subscriber: &Subscriber<T>,
    ipc_errors: &mut u32,
) -> Option<Received<T>> {
    match subscriber.receive() {
        Ok(sample) => sample.map(|sample| Received {
            message: *sample,
            publisher: publisher_id(sample.header().publisher_id().value()),
        }),
        Err(_) => {
            *ipc_errors += 1;
            None
        }
    }
}

/// Every waiting sample of `subscriber`, of which the newest `buffer.len()` are kept in
/// `buffer`, oldest first; how many. After a stall of rallyd's (a busy machine) the
/// states queued meanwhile are old, and judging the backend's clock by the oldest would
/// make every fresh observation look from the future until the backlog drained. The
/// buffer is written as a ring and turned once at the end: in place, nothing allocates.
fn drain_newest<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    subscriber: &Subscriber<T>,
    buffer: &mut [Received<T>],
    ipc_errors: &mut u32,
) -> usize {
    let capacity = buffer.len();
    if capacity == 0 {
        return 0;
    }
    let mut taken = 0;
    while let Some(received) = receive(subscriber, ipc_errors) {
        buffer[taken % capacity] = received;
        taken += 1;
    }
    if taken > capacity {
        // The oldest kept sample sits where the next would have gone.
        buffer.rotate_left(taken % capacity);
    }
    taken.min(capacity)
}

/// Up to `buffer.len()` new samples of `subscriber` into `buffer`, oldest first; how
/// many. The rest wait for the next tick.
fn drain<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    subscriber: &Subscriber<T>,
    buffer: &mut [Received<T>],
    ipc_errors: &mut u32,
) -> usize {
    let mut count = 0;
    while count < buffer.len()
        && let Some(received) = receive(subscriber, ipc_errors)
    {
        buffer[count] = received;
        count += 1;
    }
    count
}

/// Runs rallyd until SIGINT or SIGTERM (then a safe stop: a swing is finished and the
/// arm retracted), and returns what it did.
pub fn run(options: &Options) -> Result<String, RunError> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))?;
    let mut daemon = Daemon::start(options, stop)?;
    if options.mode != Mode::Lockstep {
        let r = &options.config.realtime;
        for warning in setup_realtime(r.fifo_priority, r.lock_memory, r.cpu).warnings {
            crate::note!("rallyd: warning: {warning}");
        }
    }
    let mut pacer = daemon.pacer(&options.config);
    crate::note!(
        "rallyd: {} mode, period {} µs",
        pacer.name(),
        daemon.period_ns / 1000
    );
    let ran = daemon.run(pacer.as_mut());
    let summary = daemon.finish();
    ran.map(|()| summary)
}
