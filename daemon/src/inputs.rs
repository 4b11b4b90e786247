//! Every message from another process is distrusted: joint states and observations are
//! checked — finite, within what the arm and the room allow, in order, not from the
//! future, from the one publisher there should be — before they reach the filter or the
//! safety layer. What is dropped is counted by reason; nothing here allocates.

use rally_core::robot::{Arm, DOF};
use rally_ipc::messages::{BallObservation, DROP_REASONS, DropReason, JointState};

use crate::config::InputConfig;

/// A message as the loop received it, with who published it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Received<T> {
    pub message: T,
    /// The iceoryx2 id of its publisher, folded to 64 bits (see [`publisher_id`]).
    pub publisher: u64,
}

impl Received<JointState> {
    /// A slot of the loop's buffer before anything arrived.
    pub const EMPTY: Self = Self {
        message: JointState::ZERO,
        publisher: 0,
    };
}

impl Received<BallObservation> {
    /// A slot of the loop's buffer before anything arrived.
    pub const EMPTY: Self = Self {
        message: BallObservation {
            sequence: 0,
            timestamp_ns: 0,
            position: [0.0; 3],
        },
        publisher: 0,
    };
}

/// iceoryx2's 128-bit publisher id folded to 64 bits: enough to tell two publishers
/// apart, and a number JSON recordings carry.
pub fn publisher_id(id: u128) -> u64 {
    (id >> 64) as u64 ^ id as u64
}

/// Messages dropped, by [`DropReason`].
pub type Dropped = [u64; DROP_REASONS];

/// How long a tracker stays the tracker after its last observation: a different
/// publisher sooner than this is a second tracker, later it is the tracker restarted.
const TRACKER_ALIVE_NS: u64 = 1_000_000_000;

/// One publisher's stream: who, and its last message taken.
#[derive(Clone, Copy, Debug, Default)]
struct Stream {
    publisher: Option<u64>,
    sequence: u64,
    timestamp_ns: u64,
    wall_ns: u64,
    /// Whether a message of this publisher was taken yet (order is checked from then on).
    started: bool,
    /// The largest `timestamp − arrival` of the messages taken, ns: the one that waited
    /// least tells the publisher's clock best (one that waited long — stamped, then its
    /// publisher preempted before it sent — would make every prompt one after it look
    /// early).
    lead_ns: i64,
    /// Since when (arrival, ns) every message of this publisher was refused for its order
    /// or its clock; 0 while they are taken.
    refused_since_ns: u64,
}

impl Stream {
    /// Whether `publisher` may speak: the one there is, or a new one once the old has
    /// been silent for `alive_ns` (it restarted). `Err` for a second publisher.
    fn admit(&mut self, publisher: u64, wall_ns: u64, alive_ns: u64) -> Result<bool, DropReason> {
        match self.publisher {
            Some(current) if current == publisher => Ok(false),
            Some(_) if wall_ns.saturating_sub(self.wall_ns) <= alive_ns => {
                Err(DropReason::SecondPublisher)
            }
            _ => {
                *self = Stream {
                    publisher: Some(publisher),
                    ..Stream::default()
                };
                Ok(true)
            }
        }
    }

    fn take(&mut self, sequence: u64, timestamp_ns: u64, wall_ns: u64) {
        let lead = timestamp_ns as i64 - wall_ns as i64;
        self.lead_ns = if self.started {
            self.lead_ns.max(lead)
        } else {
            lead
        };
        self.sequence = sequence;
        self.timestamp_ns = timestamp_ns;
        self.wall_ns = wall_ns;
        self.started = true;
        self.refused_since_ns = 0;
    }

    /// Counts a message refused for its order or its clock at `wall_ns`; true once every
    /// message has been refused for longer than `alive_ns`: the publisher's clock or
    /// counter jumped, and the stream starts again from its next message rather than
    /// stay blind to it for good.
    fn refuse(&mut self, wall_ns: u64, alive_ns: u64) -> bool {
        if self.refused_since_ns == 0 {
            self.refused_since_ns = wall_ns.max(1);
        }
        wall_ns.saturating_sub(self.refused_since_ns) > alive_ns
    }
}

/// States lost between two taken that the sequence gap may account for (a subscriber's
/// buffer of them); beyond it only the wall clock does.
const STATE_GAP_CREDIT: u64 = rally_ipc::services::JOINT_STATE.buffer as u64;

/// A joint state taken in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TakenState {
    pub state: JointState,
    /// When it arrived, CLOCK_MONOTONIC ns.
    pub received_ns: u64,
    /// The first of a backend (rallyd's first, or a backend restarted).
    pub new_backend: bool,
}

pub struct InputGuard {
    lower: [f64; DOF],
    upper: [f64; DOF],
    speed: [f64; DOF],
    room: [[f64; 3]; 2],
    future_ns: u64,
    period_ns: u64,
    budget: usize,
    states: Stream,
    observations: Stream,
    /// When a second backend last spoke, ns (0: never).
    second_backend_ns: u64,
    pub dropped_states: Dropped,
    pub dropped_observations: Dropped,
}

impl InputGuard {
    pub fn new(arm: &Arm, config: &InputConfig, period: f64) -> Self {
        let joint = |j: usize| &arm.joints[j];
        Self {
            lower: std::array::from_fn(|j| joint(j).lower - config.joint_tolerance),
            upper: std::array::from_fn(|j| joint(j).upper + config.joint_tolerance),
            speed: std::array::from_fn(|j| joint(j).velocity * config.speed_tolerance),
            room: config.room,
            future_ns: rally_ipc::to_ns(config.future_tolerance),
            period_ns: rally_ipc::to_ns(period),
            budget: config.observations_per_tick,
            states: Stream::default(),
            observations: Stream::default(),
            second_backend_ns: 0,
            dropped_states: [0; DROP_REASONS],
            dropped_observations: [0; DROP_REASONS],
        }
    }

    /// Checks a joint state that arrived at `wall_ns`; a backend silent for `alive_ns`
    /// may be replaced by a new one.
    pub fn take_state(
        &mut self,
        received: &Received<JointState>,
        wall_ns: u64,
        alive_ns: u64,
    ) -> Option<TakenState> {
        match self.check_state(received, wall_ns, alive_ns) {
            Ok(new_backend) => Some(TakenState {
                state: received.message,
                received_ns: wall_ns,
                new_backend,
            }),
            Err(reason) => {
                if reason == DropReason::SecondPublisher {
                    self.second_backend_ns = wall_ns;
                }
                self.dropped_states[reason as usize] += 1;
                None
            }
        }
    }

    fn check_state(
        &mut self,
        received: &Received<JointState>,
        wall_ns: u64,
        alive_ns: u64,
    ) -> Result<bool, DropReason> {
        let s = &received.message;
        if s.q
            .iter()
            .chain(&s.qd)
            .chain(&s.torque)
            .any(|v| !v.is_finite())
        {
            return Err(DropReason::NonFinite);
        }
        let inside = (0..DOF).all(|j| {
            (self.lower[j]..=self.upper[j]).contains(&s.q[j]) && s.qd[j].abs() <= self.speed[j]
        });
        if !inside {
            return Err(DropReason::OutOfBounds);
        }
        let mut stream = self.states;
        let new_backend = stream.admit(received.publisher, wall_ns, alive_ns)?;
        if stream.started
            && let Err(reason) = self.in_order_and_on_time(&stream, s, wall_ns)
        {
            if !self.states.refuse(wall_ns, alive_ns) {
                return Err(reason);
            }
            stream.started = false;
        }
        stream.take(s.sequence, s.timestamp_ns, wall_ns);
        self.states = stream;
        Ok(new_backend)
    }

    /// A state follows the last taken (sequence and stamp), and its stamp is no further
    /// ahead than the backend's clock can be: as far as the wall clock moved since the
    /// promptest state taken, or one period per state since the last (in lockstep the
    /// sim's clock runs faster than the wall's), and the tolerance.
    fn in_order_and_on_time(
        &self,
        stream: &Stream,
        s: &JointState,
        wall_ns: u64,
    ) -> Result<(), DropReason> {
        if s.sequence <= stream.sequence || s.timestamp_ns <= stream.timestamp_ns {
            return Err(DropReason::OutOfOrder);
        }
        let by_wall = (wall_ns as i64).saturating_add(stream.lead_ns);
        let states = (s.sequence - stream.sequence).min(STATE_GAP_CREDIT);
        let by_sequence = stream.timestamp_ns + states * self.period_ns;
        let allowed = by_wall.max(by_sequence as i64) + self.future_ns as i64;
        if s.timestamp_ns as i64 > allowed {
            return Err(DropReason::FromTheFuture);
        }
        Ok(())
    }

    /// Whether a second backend spoke within the last `window_ns`.
    pub fn second_backend(&self, wall_ns: u64, window_ns: u64) -> bool {
        self.second_backend_ns != 0 && wall_ns.saturating_sub(self.second_backend_ns) <= window_ns
    }

    /// Checks `received` (oldest first) against the backend's clock `now_ns` and copies
    /// the newest of those taken — at most the per-tick budget — into `out`; returns how
    /// many.
    pub fn take_observations(
        &mut self,
        received: &[Received<BallObservation>],
        now_ns: u64,
        wall_ns: u64,
        out: &mut [BallObservation],
    ) -> usize {
        let mut taken = 0;
        for r in received {
            match self.check_observation(r, now_ns, wall_ns) {
                Ok(()) => {
                    if taken == out.len() {
                        out.rotate_left(1);
                        taken -= 1;
                        self.dropped_observations[DropReason::OverBudget as usize] += 1;
                    }
                    out[taken] = r.message;
                    taken += 1;
                }
                Err(reason) => self.dropped_observations[reason as usize] += 1,
            }
        }
        // A flood: only the newest reach the filter.
        if taken > self.budget {
            let excess = taken - self.budget;
            out[..taken].rotate_left(excess);
            self.dropped_observations[DropReason::OverBudget as usize] += excess as u64;
            taken = self.budget;
        }
        taken
    }

    fn check_observation(
        &mut self,
        received: &Received<BallObservation>,
        now_ns: u64,
        wall_ns: u64,
    ) -> Result<(), DropReason> {
        let o = &received.message;
        if o.position.iter().any(|v| !v.is_finite()) {
            return Err(DropReason::NonFinite);
        }
        let [low, high] = self.room;
        if (0..3).any(|a| !(low[a]..=high[a]).contains(&o.position[a])) {
            return Err(DropReason::OutOfBounds);
        }
        if o.timestamp_ns > now_ns.saturating_add(self.future_ns) {
            return Err(DropReason::FromTheFuture);
        }
        let mut stream = self.observations;
        stream.admit(received.publisher, wall_ns, TRACKER_ALIVE_NS)?;
        if stream.started
            && (o.timestamp_ns <= stream.timestamp_ns || o.sequence <= stream.sequence)
        {
            if !self.observations.refuse(wall_ns, TRACKER_ALIVE_NS) {
                return Err(DropReason::OutOfOrder);
            }
            stream.started = false;
        }
        stream.take(o.sequence, o.timestamp_ns, wall_ns);
        self.observations = stream;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guard() -> InputGuard {
        let (arm, _) = rally_testkit::fixtures::arm();
        InputGuard::new(&arm, &InputConfig::default(), 0.002)
    }

    const REST: [f64; DOF] = rally_core::robot::REST;
    const MS: u64 = 1_000_000;

    fn state(sequence: u64, stamp_ms: u64) -> Received<JointState> {
        Received {
            message: JointState::tracking(sequence, stamp_ms * MS, REST, [0.0; DOF], 0),
            publisher: 1,
        }
    }

    #[test]
    fn bad_states_are_dropped_and_counted_by_reason() {
        let mut guard = guard();
        let alive = 20 * MS;
        assert!(
            guard
                .take_state(&state(1, 0), 1000 * MS, alive)
                .is_some_and(|t| t.new_backend)
        );
        let mut nan = state(2, 2);
        nan.message.q[3] = f64::NAN;
        assert!(guard.take_state(&nan, 1002 * MS, alive).is_none());
        let mut far = state(3, 4);
        far.message.q[0] = 1e300;
        assert!(guard.take_state(&far, 1004 * MS, alive).is_none());
        assert!(guard.take_state(&state(4, 6), 1006 * MS, alive).is_some());
        // Back in time, the same sequence, and a stamp 1000 s ahead.
        assert!(guard.take_state(&state(5, 1), 1008 * MS, alive).is_none());
        assert!(guard.take_state(&state(4, 8), 1008 * MS, alive).is_none());
        assert!(
            guard
                .take_state(&state(6, 1_000_008), 1008 * MS, alive)
                .is_none()
        );
        // The stream goes on from its last good state.
        assert!(guard.take_state(&state(7, 10), 1010 * MS, alive).is_some());
        // A second backend while the first is alive.
        let mut other = state(1, 0);
        other.publisher = 2;
        assert!(guard.take_state(&other, 1011 * MS, alive).is_none());
        assert!(guard.second_backend(1011 * MS, alive));
        let d = guard.dropped_states;
        assert_eq!(
            (
                d[DropReason::NonFinite as usize],
                d[DropReason::OutOfBounds as usize],
                d[DropReason::OutOfOrder as usize],
                d[DropReason::FromTheFuture as usize],
                d[DropReason::SecondPublisher as usize]
            ),
            (1, 1, 2, 1, 1)
        );
        // Once the first has been silent past the timeout, a new one is a restart.
        assert!(
            guard
                .take_state(&other, 1100 * MS, alive)
                .is_some_and(|t| t.new_backend)
        );
    }

    #[test]
    fn a_state_that_waited_to_be_sent_does_not_make_the_prompt_ones_after_it_look_early() {
        let mut guard = guard();
        let alive = 20 * MS;
        assert!(guard.take_state(&state(1, 0), 1000 * MS, alive).is_some());
        assert!(guard.take_state(&state(2, 2), 1002 * MS, alive).is_some());
        // Stamped at 4 ms, then its backend was preempted for 28 ms before sending it.
        assert!(guard.take_state(&state(3, 4), 1032 * MS, alive).is_some());
        // The next ones are prompt: 28 ms of stamp in no time since the last taken.
        for k in 0..100 {
            let (stamp, wall) = (32 + 2 * k, 1032 + 2 * k);
            assert!(
                guard
                    .take_state(&state(4 + k, stamp), wall * MS, alive)
                    .is_some(),
                "state {k} after the late one"
            );
        }
        assert_eq!(guard.dropped_states, [0; DROP_REASONS]);
    }

    #[test]
    fn in_lockstep_the_clock_may_run_ahead_of_the_wall_one_period_per_state() {
        let mut guard = guard();
        let alive = 250 * MS;
        let wall = |k: u64| 1_000 * MS + k * 100_000;
        for k in 1..=50 {
            assert!(guard.take_state(&state(k, 2 * k), wall(k), alive).is_some());
        }
        // Three states lost: four periods.
        assert!(guard.take_state(&state(54, 108), wall(51), alive).is_some());
        // One state, 1000 s.
        assert!(
            guard
                .take_state(&state(55, 1_000_000), wall(52), alive)
                .is_none()
        );
        assert!(guard.take_state(&state(56, 112), wall(53), alive).is_some());
        // 20 states past a joint's speed limit (a strained stroke): dropped, and the
        // first one within it, 21 periods on, taken.
        for k in 57..77 {
            let mut fast = state(k, 2 * k);
            fast.message.qd[1] = 100.0;
            assert!(guard.take_state(&fast, wall(k), alive).is_none());
        }
        assert!(guard.take_state(&state(77, 154), wall(77), alive).is_some());
        let d = guard.dropped_states;
        assert_eq!(d[DropReason::FromTheFuture as usize], 1);
        assert_eq!(d[DropReason::OutOfBounds as usize], 20);
    }

    #[test]
    fn a_backend_whose_clock_jumped_for_good_is_followed_again_after_the_timeout() {
        let mut guard = guard();
        let alive = 20 * MS;
        assert!(guard.take_state(&state(1, 0), 1000 * MS, alive).is_some());
        // From here on its clock reads 1000 s more: refused while the arm can hold on
        // the last good state, then taken as the backend's clock.
        let jumped = |k: u64| state(1 + k, 1_000_000 + 2 * k);
        let taken: Vec<bool> = (1..=20)
            .map(|k| {
                guard
                    .take_state(&jumped(k), (1000 + 2 * k) * MS, alive)
                    .is_some()
            })
            .collect();
        let first = taken.iter().position(|&t| t).expect("followed again");
        assert!(taken[first..].iter().all(|&t| t), "{taken:?}");
        assert!((10..=12).contains(&first), "after 20 ms: {first}");
        assert_eq!(
            guard.dropped_states[DropReason::FromTheFuture as usize],
            first as u64
        );
    }

    #[test]
    fn a_future_observation_does_not_blind_the_guard_and_a_flood_is_cut_to_the_budget() {
        let mut guard = guard();
        let at = |sequence: u64, ms: u64| Received {
            message: BallObservation {
                sequence,
                timestamp_ns: ms * MS,
                position: [3.0, 0.0, 1.2],
            },
            publisher: 9,
        };
        let mut out = [at(0, 0).message; 64];
        // Stamped 1000 s ahead of the backend's clock (100 ms): dropped, and the next
        // good one is taken.
        assert_eq!(
            guard.take_observations(&[at(1, 1_000_000)], 100 * MS, 0, &mut out),
            0
        );
        assert_eq!(
            guard.take_observations(&[at(2, 99)], 100 * MS, 0, &mut out),
            1
        );
        // 20 at once: the newest 4 reach the filter.
        let flood: Vec<_> = (0..20).map(|k| at(10 + k, 100 + k)).collect();
        assert_eq!(guard.take_observations(&flood, 200 * MS, 0, &mut out), 4);
        assert_eq!(out[3].sequence, 29);
        assert_eq!(out[0].sequence, 26);
        let d = guard.dropped_observations;
        assert_eq!(d[DropReason::FromTheFuture as usize], 1);
        assert_eq!(d[DropReason::OverBudget as usize], 16);
    }
}
