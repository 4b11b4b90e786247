//! One tick of rallyd, whole: what arrived in, what to send out. The live loop, the
//! replay of a recording and the allocation test all drive this same `step`, so a
//! replay reproduces the loop and not just the controller.
//!
//! In: the joint states and observations received since the last tick (checked here,
//! dropped by reason), a policy or a target handed over by the request thread. Then
//! the faults — states stale, the backend's FAULT, rejections, a foreign command
//! sequence, a second backend, a failed send — and while any holds the arm is brought
//! to rest (a controlled stop) and told to hold there; once they have cleared and the
//! arm has stopped, it starts again from the arm as measured. Out: the command and the
//! episode reports finished.

use rally_core::policy::GaussianPolicy;
use rally_ipc::messages::{BallObservation, JointCommand, JointState, Phase, Telemetry, faults};
use rally_ipc::{to_ns, to_seconds};

use crate::backend::BackendMonitor;
use crate::controller::Controller;
pub use crate::controller::Finished;
use crate::faults::{FaultChange, Faults};
use crate::inputs::{InputGuard, Received, TakenState};
use crate::safety::NonFinite;

pub use crate::config::{OBSERVATION_CAPACITY, STATE_CAPACITY};

/// What a tick takes in.
pub struct Input<'a> {
    /// CLOCK_MONOTONIC at the tick, ns.
    pub wall_ns: u64,
    /// Joint states received since the last tick, oldest first.
    pub states: &'a [Received<JointState>],
    /// Observations received since the last tick, oldest first.
    pub observations: &'a [Received<BallObservation>],
    /// A policy accepted by the request thread, and its version: swapped in between
    /// episodes.
    pub policy: Option<(u64, GaussianPolicy)>,
    /// A new τ_des, from the next commit on.
    pub target: Option<[f64; 2]>,
    /// Sends and receives that failed since the last tick.
    pub ipc_errors: u32,
}

/// What a tick sends out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output {
    /// None until the first joint state.
    pub command: Option<JointCommand>,
    /// Whether this tick committed to a swing or aimed one anew (its duration is the
    /// commit latency).
    pub committed: bool,
    /// The episode reports this tick finished, oldest first.
    pub episodes: Finished,
}

pub struct Step {
    guard: InputGuard,
    monitor: BackendMonitor,
    controller: Controller,
    follows_states: bool,
    state_timeout_ns: u64,
    /// The newest joint state taken and when it arrived.
    newest: Option<TakenState>,
    started_ns: Option<u64>,
    faults: Faults,
    ipc_errors: u64,
    /// A policy waiting for the episode to end, and the one it replaced (dropped off
    /// the loop thread by whoever takes it).
    pending_policy: Option<(u64, GaussianPolicy)>,
    retired: [Option<GaussianPolicy>; 2],
    taken: [BallObservation; OBSERVATION_CAPACITY],
}

/// How the loop is paced, as far as a tick cares: whether the backend's clock stands
/// still between its states, and which timeout makes states stale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// rallyd's own timer; the backend's clock runs on with the wall clock.
    RealTime,
    /// One tick per state of the sim, whose clock is the time; a sim paused by a busy
    /// machine is slow, not dead (`control.lockstep_state_timeout`).
    Lockstep,
    /// One tick per state of a real-time backend.
    ClockedByBackend,
}

impl Step {
    /// The loop around `controller` (its arm and config set the input guard's ranges and
    /// the backend's timeouts), paced as `mode` says.
    pub fn new(controller: Controller, mode: Mode) -> Self {
        let config = controller.config();
        let c = &config.control;
        let state_timeout = match mode {
            Mode::Lockstep => c.lockstep_state_timeout,
            Mode::RealTime | Mode::ClockedByBackend => c.state_timeout,
        };
        let guard = InputGuard::new(controller.arm(), &config.inputs, c.period);
        let monitor = BackendMonitor::new(c.rejection_timeout, c.rejection_hold);
        let faults = Faults::new(c.fault_clear);
        Self {
            guard,
            monitor,
            controller,
            follows_states: mode != Mode::RealTime,
            state_timeout_ns: to_ns(state_timeout),
            newest: None,
            started_ns: None,
            faults,
            ipc_errors: 0,
            pending_policy: None,
            retired: [None, None],
            taken: [BallObservation {
                sequence: 0,
                timestamp_ns: 0,
                position: [0.0; 3],
            }; OBSERVATION_CAPACITY],
        }
    }

    pub fn step(&mut self, input: Input) -> Output {
        let wall = input.wall_ns;
        self.started_ns.get_or_insert(wall);
        self.ipc_errors += u64::from(input.ipc_errors);
        self.take_requests(input.policy, input.target);
        let mut took_state = false;
        for received in input.states {
            if let Some(taken) = self.guard.take_state(received, wall, self.state_timeout_ns) {
                self.monitor.observe(&taken.state, wall, taken.new_backend);
                self.newest = Some(taken);
                took_state = true;
            }
        }
        if took_state {
            self.monitor.judge(wall);
        }
        let Some(newest) = self.newest else {
            // No backend yet: nothing to command; silent past the timeout is a fault.
            let silent = self
                .started_ns
                .is_some_and(|start| wall.saturating_sub(start) > self.state_timeout_ns);
            let cause = if silent { faults::BACKEND_STALE } else { 0 };
            self.faults.update(cause, wall, 0);
            return Output {
                command: None,
                committed: false,
                episodes: Finished::new(),
            };
        };
        let state = newest.state;
        let since = wall.saturating_sub(newest.received_ns);
        let now_ns = state.timestamp_ns + if self.follows_states { 0 } else { since };
        let now = to_seconds(now_ns);
        let count = self
            .guard
            .take_observations(input.observations, now_ns, wall, &mut self.taken);
        let causes = self.input_faults(since, wall, input.ipc_errors);
        let aims = |step: &Self| step.controller.commits() + step.controller.reaims();
        let aimed = aims(self);
        let stopping = |step: &Self| step.controller.is_held() && !step.controller.stopped();
        let command = if self.faults.update(causes, wall, now_ns) != 0 || stopping(self) {
            self.stop(now_ns, &state, took_state)
        } else {
            self.track(now, &state, count).unwrap_or_else(|NonFinite| {
                self.faults
                    .update(causes | faults::NON_FINITE_SETPOINT, wall, now_ns);
                self.stop(now_ns, &state, took_state)
            })
        };
        Output {
            command: Some(command),
            committed: aims(self) != aimed,
            episodes: self.controller.take_finished(),
        }
    }

    /// A tick of the controlled stop a fault makes: the episode under way ends at its
    /// first tick, and the safety layer brakes the arm from where it is — the newest
    /// joint state if it arrived this tick, else the last setpoint (the arm was last told
    /// that) — within its acceleration and jerk limits; once at rest, the arm is told to
    /// hold its measured posture. Every command carries rallyd's estimate of the
    /// backend's clock now, so a contract backend takes it even while states are stale.
    fn stop(&mut self, now_ns: u64, state: &JointState, measured: bool) -> JointCommand {
        if !self.controller.is_held() {
            self.controller
                .stop(to_seconds(now_ns), measured.then_some(state));
        }
        let sequence = self.monitor.next_sequence();
        let mut command = if self.controller.stopped() {
            JointCommand::hold(sequence, now_ns, state.q)
        } else {
            let (q, qd, qdd) = self.controller.brake();
            JointCommand::track(sequence, now_ns, q, qd, qdd)
        };
        command.observation_sequence = self.controller.observation_sequence();
        command
    }

    /// A pushed policy waits for the arm to be idle; a target applies from the next
    /// commit on.
    fn take_requests(&mut self, policy: Option<(u64, GaussianPolicy)>, target: Option<[f64; 2]>) {
        if let Some(offered) = policy {
            // A newer push replaces one still waiting; the older is retired unused.
            if let Some((_, older)) = self.pending_policy.replace(offered) {
                self.retire(older);
            }
        }
        if let Some(target) = target {
            self.controller.set_target(target);
        }
    }

    /// The causes of faults the inputs show this tick: the backend's own (rejections, a
    /// foreign command), states older than the timeout, a second backend, IPC failures.
    fn input_faults(&self, since_state_ns: u64, wall: u64, ipc_errors: u32) -> u32 {
        let mut faults = self.monitor.faults();
        if since_state_ns > self.state_timeout_ns {
            faults |= faults::BACKEND_STALE;
            // Stale states say nothing about rejections.
            faults &= !faults::COMMANDS_REJECTED;
        }
        if self.guard.second_backend(wall, self.state_timeout_ns) {
            faults |= faults::SECOND_BACKEND;
        }
        if ipc_errors > 0 {
            faults |= faults::IPC;
        }
        faults
    }

    /// Without a fault: the controller's setpoint for this tick as a tracking command.
    fn track(
        &mut self,
        now: f64,
        state: &JointState,
        observations: usize,
    ) -> Result<JointCommand, NonFinite> {
        if self.controller.is_held() {
            self.controller.resume(now, state);
        }
        self.swap_policy_if_idle();
        let (q, qd, qdd) = self
            .controller
            .tick(now, state, &self.taken[..observations])?;
        let mut command =
            JointCommand::track(self.monitor.next_sequence(), state.timestamp_ns, q, qd, qdd);
        command.observation_sequence = self.controller.observation_sequence();
        Ok(command)
    }

    /// A pushed policy takes effect between episodes, never in a swing.
    fn swap_policy_if_idle(&mut self) {
        if !self.controller.between_episodes() {
            return;
        }
        // The request thread checked it against the same task: it fits.
        if let Some((version, policy)) = self.pending_policy.take()
            && let Ok(old) = self.controller.set_policy(policy, version)
        {
            self.retire(old);
        }
    }

    /// Keeps a replaced policy until the loop hands it to the request thread, which
    /// drops it: nothing is freed on the loop thread. A tick retires at most two (a
    /// waiting push replaced, and the running policy swapped).
    fn retire(&mut self, policy: GaussianPolicy) {
        if let Some(slot) = self.retired.iter_mut().find(|slot| slot.is_none()) {
            *slot = Some(policy);
        } else {
            // Both slots taken: the request thread has not taken a retired policy for
            // ticks on end; the oldest goes, here.
            self.retired.rotate_left(1);
            self.retired[1] = Some(policy);
        }
    }

    /// A replaced policy, to be dropped off the loop thread.
    pub fn take_retired(&mut self) -> Option<GaussianPolicy> {
        self.retired.iter_mut().find_map(Option::take)
    }

    /// Gives back a retired policy the request thread had no room for yet.
    pub fn keep_retired(&mut self, policy: GaussianPolicy) {
        self.retire(policy);
    }

    /// The episode's phase.
    pub fn phase(&self) -> Phase {
        self.controller.phase()
    }

    /// The faults that hold after the last tick ([`faults`] bits).
    pub fn faults(&self) -> u32 {
        self.faults.active()
    }

    /// The oldest fault entered or left that the log has not taken.
    pub fn take_fault_change(&mut self) -> Option<FaultChange> {
        self.faults.take_change()
    }

    /// Telemetry of the step: everything but the loop's timing, which
    /// [`LoopTiming`](crate::telemetry::LoopTiming) adds (0, or NaN where not measured).
    pub fn telemetry(&self) -> Telemetry {
        let (command_lag, command_lag_swings) = self.controller.command_lag();
        Telemetry {
            sequence: 0,
            timestamp_ns: self.newest.map_or(0, |n| n.state.timestamp_ns),
            phase: self.controller.phase() as u32,
            faults: self.faults.active(),
            policy_version: self.controller.policy_version(),
            ticks: 0,
            overruns: 0,
            jitter_p50_us: f64::NAN,
            jitter_p99_us: f64::NAN,
            jitter_p999_us: f64::NAN,
            jitter_max_us: f64::NAN,
            commit_p99_us: f64::NAN,
            commit_max_us: f64::NAN,
            episodes: self.controller.episodes(),
            returned: self.controller.returned(),
            ball: self.controller.estimate(),
            target: self.controller.target(),
            backend_status: self.monitor.status,
            backend_rejection: self.monitor.rejection,
            backend_rejections: self.monitor.rejections,
            command_sequence: self.monitor.sent(),
            accepted_sequence: self.monitor.accepted(),
            dropped_states: self.guard.dropped_states,
            dropped_observations: self.guard.dropped_observations,
            ipc_errors: self.ipc_errors,
            loop_allocations: 0,
            fault_counts: self.faults.entered(),
            ball_spin: self.controller.spin(),
            drag_prior: self.controller.drag_prior(),
            drag_prior_balls: self.controller.drag_prior_balls(),
            command_lag,
            command_lag_swings,
        }
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The policy in use.
    pub fn policy(&self) -> &GaussianPolicy {
        self.controller.policy()
    }
}
