//! The simulated world as an arm behind the backend shell: the shell checks rallyd's
//! commands, times them out and brakes the arm (docs/backend-contract.md); this writes
//! its setpoints to the world's motors, steps the world, reads the arm back, and
//! publishes what only a simulator has — the ball's truth, the sim clock, ball events —
//! and serves launches.

use std::collections::VecDeque;

use nalgebra::Vector3;
use rally_backend_shell::{Arm, ArmState, ContractConfig, Setpoint};
use rally_core::ball::{BallState, Throw, ThrowDistribution, throw::aim};
use rally_core::robot::{BrakeLimits, DOF, StopPlanner};
use rally_ipc::messages::{
    BallTruth, EventKind, JointState, LaunchRequest, LaunchResponse, SimClock, SimEvent,
};
use rally_ipc::{IpcError, Node, Publisher, Server, services, to_ns};
use rand::SeedableRng;
use rand::rngs::SmallRng;

use crate::world::{BallEvent, World};

/// The sim's publications besides the joint states, and its launch service.
pub struct SimPorts {
    balls: Publisher<BallTruth>,
    clock: Publisher<SimClock>,
    events: Publisher<SimEvent>,
    launches: Server<LaunchRequest, LaunchResponse>,
}

impl SimPorts {
    pub fn open(node: &Node) -> Result<Self, IpcError> {
        Ok(Self {
            balls: services::BALL_TRUTH.publisher(node)?,
            clock: services::SIM_CLOCK.publisher(node)?,
            events: services::SIM_EVENTS.publisher(node)?,
            launches: services::LAUNCH.server(node)?,
        })
    }
}

pub struct Backend {
    pub world: World,
    ports: Option<SimPorts>,
    /// Setpoints on their way to the motors: this world's command delay, in periods.
    delayed: VecDeque<Setpoint>,
    delay_periods: usize,
    event_sequence: u64,
    launch_id: u64,
    /// Events drained from the world, reused between periods.
    pending: Vec<SimEvent>,
    /// Failed sends and receives of the sim's own ports.
    pub ipc_errors: u64,
}

impl Backend {
    /// The world behind the shell; with `ports`, it publishes and serves on them.
    pub fn new(world: World, ports: Option<SimPorts>) -> Self {
        let period = world.config.physics.control_period;
        let delay_periods = world.departures.command_delay_periods(period);
        Self {
            world,
            ports,
            delayed: VecDeque::with_capacity(delay_periods + 1),
            delay_periods,
            event_sequence: 0,
            launch_id: 0,
            pending: Vec::with_capacity(16),
            ipc_errors: 0,
        }
    }

    /// What the shell needs to know of this arm: its ranges (the URDF's), the command
    /// timeout and brake limits of `[arm]`, the arm's dynamics (a stop the motors can
    /// follow), the control period.
    pub fn contract(&self) -> ContractConfig {
        let model = &self.world.arm.model;
        let arm = &self.world.config.arm;
        let caps = std::array::from_fn(|j| BrakeLimits {
            acceleration: arm.brake_acceleration[j],
            jerk: arm.brake_jerk[j],
        });
        ContractConfig {
            lower: std::array::from_fn(|j| model.joints[j].lower),
            upper: std::array::from_fn(|j| model.joints[j].upper),
            command_timeout_ns: to_ns(arm.command_timeout),
            stop: StopPlanner::new(Some(model), arm.brake_torque_share, caps),
            period: self.world.config.physics.control_period,
        }
    }

    /// The sim clock, ns.
    pub fn now_ns(&self) -> u64 {
        to_ns(self.world.time())
    }

    pub fn ball_truth(&self, sequence: u64) -> BallTruth {
        let ball = self.world.ball_state();
        let (p, v) = ball.unwrap_or((Vector3::zeros(), Vector3::zeros()));
        BallTruth {
            sequence,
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
    /// flight time), spinning as asked (or as the launcher does).
    pub fn launch(&mut self, request: &LaunchRequest) -> LaunchResponse {
        let mut rng = match request.seeded() {
            Some(seed) => SmallRng::seed_from_u64(seed),
            None => SmallRng::from_rng(&mut self.world.rng),
        };
        let properties = self.world.ball_properties();
        let model = self.world.config.flight();
        let mut launcher: ThrowDistribution = self.world.config.launcher.clone();
        if let Some(spin) = request.spin() {
            (launcher.spin_kind, launcher.spin_rad_s) = (spin.kind, spin.rate);
        }
        let mut throw = launcher.sample(&model, properties.drag, &mut rng);
        let valid = |v: f64| v.is_finite();
        if let Some([y, z]) = request.aimed().filter(|t| t.iter().all(|v| valid(*v))) {
            throw.target = Vector3::new(launcher.plane_x, y, z);
        }
        if request.speed > 0.0 && valid(request.speed) {
            throw.flight_time = (throw.target - throw.launch.position).norm() / request.speed;
        }
        if request.aimed().is_some() || request.speed > 0.0 {
            let velocity = aim(
                &model.with_spin(throw.spin),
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
            spin: throw.spin.into(),
        }
    }
}

impl Arm for Backend {
    fn clock_ns(&mut self) -> u64 {
        self.now_ns()
    }

    fn read(&mut self) -> ArmState {
        let arm = self.world.arm_state();
        ArmState {
            q: arm.q,
            qd: arm.qd,
            // The sim does not read back its motors' impulses; see the contract.
            torque: [0.0; DOF],
            fault: false,
        }
    }

    /// The motors get each setpoint `delay_periods` late (this world's command path).
    fn write(&mut self, setpoint: &Setpoint) {
        self.delayed.push_back(*setpoint);
        if self.delayed.len() > self.delay_periods
            && let Some(due) = self.delayed.pop_front()
        {
            self.world.drive(&due.q, &due.qd);
        }
    }

    fn advance(&mut self) {
        self.world.step_period();
    }

    fn published(&mut self, state: &JointState) {
        let mut pending = std::mem::take(&mut self.pending);
        pending.clear();
        self.events(&mut pending);
        let truth = self.ball_truth(state.sequence);
        if let Some(ports) = &self.ports {
            let clock = SimClock {
                sequence: state.sequence,
                timestamp_ns: state.timestamp_ns,
            };
            let mut failed = u64::from(ports.balls.send_copy(truth).is_err());
            failed += u64::from(ports.clock.send_copy(clock).is_err());
            for event in &pending {
                failed += u64::from(ports.events.send_copy(*event).is_err());
            }
            self.ipc_errors += failed;
        }
        self.pending = pending;
    }

    fn serve(&mut self) {
        let Some(ports) = self.ports.take() else {
            return;
        };
        loop {
            match ports.launches.receive() {
                Ok(Some(request)) => {
                    let response = self.launch(&request);
                    self.ipc_errors += u64::from(request.send_copy(response).is_err());
                }
                Ok(None) => break,
                Err(_) => {
                    self.ipc_errors += 1;
                    break;
                }
            }
        }
        self.ports = Some(ports);
    }
}
