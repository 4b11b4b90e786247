//! The backend contract on top of the world (docs/backend-contract.md): joint commands
//! checked and applied, joint states, ball truth and events as messages, launches.

use nalgebra::Vector3;
use rally_core::ball::{BallState, FlightModel, Throw, ThrowDistribution, throw::aim};
use rally_ipc::messages::{
    BallTruth, CommandMode, CommandRejection, EventKind, JointCommand, JointState, LaunchRequest,
    LaunchResponse, SimEvent, status,
};
use rally_ipc::to_ns;
use rand::SeedableRng;
use rand::rngs::SmallRng;

use crate::world::{BallEvent, Rejection, World};

pub struct Backend {
    pub world: World,
    state_sequence: u64,
    event_sequence: u64,
    last_command: u64,
    last_rejection: CommandRejection,
    rejected: u64,
    launch_id: u64,
    ever_commanded: bool,
}

impl Backend {
    pub fn new(world: World) -> Self {
        Self {
            world,
            state_sequence: 0,
            event_sequence: 0,
            last_command: 0,
            last_rejection: CommandRejection::None,
            rejected: 0,
            launch_id: 0,
            ever_commanded: false,
        }
    }

    /// The sim clock, ns.
    pub fn now_ns(&self) -> u64 {
        to_ns(self.world.time())
    }

    /// Applies `command`, or rejects it (counted, the arm keeps its last good command
    /// or holds).
    pub fn accept(&mut self, command: &JointCommand) -> Result<(), CommandRejection> {
        let verdict = self.check(command);
        match verdict {
            Ok(CommandMode::Track) => match self.world.command(&command.q, &command.qd) {
                Ok(()) => {}
                Err(Rejection::NonFinite) => return self.reject(CommandRejection::NonFinite),
                Err(Rejection::OutOfRange) => return self.reject(CommandRejection::OutOfRange),
            },
            Ok(CommandMode::Hold) => self.world.hold(),
            Err(why) => return self.reject(why),
        }
        self.last_command = command.sequence;
        self.ever_commanded = true;
        self.last_rejection = CommandRejection::None;
        Ok(())
    }

    fn check(&self, command: &JointCommand) -> Result<CommandMode, CommandRejection> {
        let mode = command.mode().ok_or(CommandRejection::UnknownMode)?;
        let values = command.q.iter().chain(&command.qd).chain(&command.qdd);
        if values.chain(&command.torque).any(|v| !v.is_finite()) {
            return Err(CommandRejection::NonFinite);
        }
        let timeout = to_ns(self.world.config.arm.command_timeout);
        if command.sequence <= self.last_command || command.timestamp_ns + timeout < self.now_ns() {
            return Err(CommandRejection::Stale);
        }
        Ok(mode)
    }

    fn reject(&mut self, why: CommandRejection) -> Result<(), CommandRejection> {
        self.rejected += 1;
        self.last_rejection = why;
        Err(why)
    }

    /// One control period.
    pub fn step(&mut self) {
        self.world.step_period();
    }

    pub fn joint_state(&mut self) -> JointState {
        let arm = self.world.arm_state();
        self.state_sequence += 1;
        let mut flags = if self.world.holding() || !self.ever_commanded {
            status::HOLDING
        } else {
            status::TRACKING
        };
        if self.ever_commanded && self.world.timed_out() {
            flags |= status::COMMAND_TIMEOUT;
        }
        if self.last_rejection != CommandRejection::None {
            flags |= status::REJECTED;
        }
        JointState {
            sequence: self.state_sequence,
            timestamp_ns: self.now_ns(),
            q: arm.q,
            qd: arm.qd,
            // The sim does not read back its motors' impulses; see the contract.
            torque: [0.0; 7],
            status: flags,
            last_rejection: self.last_rejection as u32,
            rejected_commands: self.rejected,
            command_sequence: self.last_command,
        }
    }

    pub fn ball_truth(&self) -> BallTruth {
        let ball = self.world.ball_state();
        let (p, v) = ball.unwrap_or((Vector3::zeros(), Vector3::zeros()));
        BallTruth {
            sequence: self.state_sequence,
            timestamp_ns: self.now_ns(),
            launch_id: if ball.is_some() { self.launch_id } else { 0 },
            position: p.into(),
            velocity: v.into(),
        }
    }

    /// The events since the last call, as messages, into `out`.
    pub fn events(&mut self, out: &mut Vec<SimEvent>) {
        let id = self.launch_id;
        let mut sequence = self.event_sequence;
        let court = self.world.config.court.clone();
        for event in self.world.drain_events() {
            let (kind, t, p, v) = match event {
                BallEvent::Launch { t, p, v } => (EventKind::Launch, t, p, v),
                BallEvent::Crossing { t, p } => (EventKind::Crossing, t, p, Vector3::zeros()),
                BallEvent::Contact { t, p, v_out, .. } => (EventKind::Contact, t, p, v_out),
                BallEvent::Net { t, p } => (EventKind::Net, t, p, Vector3::zeros()),
                BallEvent::Landing { t, p, .. } => (EventKind::Landing, t, p, Vector3::zeros()),
            };
            // A struck ball's landing is followed by its verdict, at the same place.
            let verdict = match event {
                BallEvent::Landing {
                    struck: true, p, ..
                } if court.is_in(p.x, p.y) => Some(EventKind::In),
                BallEvent::Landing { struck: true, .. } => Some(EventKind::Out),
                _ => None,
            };
            for kind in std::iter::once(kind).chain(verdict) {
                sequence += 1;
                out.push(SimEvent {
                    sequence,
                    timestamp_ns: to_ns(t),
                    launch_id: id,
                    kind: kind as u32,
                    position: p.into(),
                    velocity: v.into(),
                });
            }
        }
        self.event_sequence = sequence;
    }

    /// Throws a ball as asked: at the target (or a random one) of the launcher's area,
    /// from the launcher's distribution of starts, at the given speed (or the random
    /// flight time).
    pub fn launch(&mut self, request: &LaunchRequest) -> LaunchResponse {
        let mut rng = if request.has_seed == 1 {
            SmallRng::seed_from_u64(request.seed)
        } else {
            SmallRng::from_rng(&mut self.world.rng)
        };
        let properties = self.world.config.ball.properties();
        let model = FlightModel::new(self.world.config.physics.gravity);
        let launcher: ThrowDistribution = self.world.config.launcher.clone();
        let mut throw = launcher.sample(&model, properties.drag, &mut rng);
        let valid = |v: f64| v.is_finite();
        if request.has_target == 1 && request.target.iter().all(|v| valid(*v)) {
            throw.target = Vector3::new(launcher.plane_x, request.target[0], request.target[1]);
        }
        if request.speed > 0.0 && valid(request.speed) {
            throw.flight_time = (throw.target - throw.launch.position).norm() / request.speed;
        }
        if request.has_target == 1 || request.speed > 0.0 {
            let velocity = aim(
                &model,
                &throw.launch.position,
                properties.drag,
                &throw.target,
                throw.flight_time,
            );
            throw = Throw {
                launch: BallState::new(throw.launch.position, velocity, properties.drag),
                ..throw
            };
        }
        self.launch_id += 1;
        self.world.launch(&throw);
        LaunchResponse {
            launch_id: self.launch_id,
            timestamp_ns: self.now_ns(),
            position: throw.launch.position.into(),
            velocity: throw.launch.velocity.into(),
            drag: properties.drag,
            radius: properties.radius,
            plane_x: launcher.plane_x,
        }
    }
}
