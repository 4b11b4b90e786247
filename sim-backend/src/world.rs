//! The simulated world: the arm, the ball with drag, the floor; stepped one control
//! period at a time with the last setpoint held, and the ball's events detected. The
//! contract — checks, timeouts, stops — is the backend shell's; the world only moves.

use nalgebra::Vector3;
use rally_core::ball::{BallProperties, Throw};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rapier3d_f64::prelude::*;

use crate::arm::{ArmError, JointState, Racket, SimArm, vector};
use rally_core::scene::{ArmConfig, SimConfig, WorldConfig};

/// What happened to the ball, on the sim clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BallEvent {
    Launch {
        t: f64,
        p: Vector3<f64>,
        v: Vector3<f64>,
    },
    /// The ball's centre passed the hitting plane (moving −x).
    Crossing { t: f64, p: Vector3<f64> },
    /// The ball bounced off the racket's head in the step ending at t, at p: its velocity
    /// and the strings' (where it touched) before and after that step.
    Contact {
        t: f64,
        p: Vector3<f64>,
        v_in: Vector3<f64>,
        v_out: Vector3<f64>,
        racket_in: Vector3<f64>,
        racket_out: Vector3<f64>,
    },
    /// The first touch of the net.
    Net { t: f64, p: Vector3<f64> },
    /// The first floor contact; `struck` when the racket hit the ball before it.
    Landing {
        t: f64,
        p: Vector3<f64>,
        struck: bool,
    },
}

struct Ball {
    body: RigidBodyHandle,
    collider: ColliderHandle,
    properties: BallProperties,
    previous: Vector3<f64>,
    previous_velocity: Vector3<f64>,
    /// The strings' velocity at the ball's position, last step.
    previous_strings: Vector3<f64>,
    crossed: bool,
    /// Whether this contact's bounce has been reported.
    bounced: bool,
    /// Whether the racket has hit the ball.
    struck: bool,
    netted: bool,
    landed: bool,
}

pub struct World {
    physics: PhysicsWorld,
    pub config: SimConfig,
    /// How this world departs from the model `config` describes.
    pub departures: WorldConfig,
    /// The ball's properties in this world (its drag the world's).
    ball_properties: BallProperties,
    /// The strings' friction in this world.
    friction: f64,
    pub arm: SimArm,
    floor: ColliderHandle,
    net: ColliderHandle,
    ball: Option<Ball>,
    time: f64,
    events: Vec<BallEvent>,
    pub rng: SmallRng,
}

const ARM_GROUP: Group = Group::GROUP_1;
const BALL_GROUP: Group = Group::GROUP_2;
const FLOOR_GROUP: Group = Group::GROUP_3;
const NET_GROUP: Group = Group::GROUP_4;

/// A net absorbs most of a ball's speed: its restitution and friction.
const NET_RESTITUTION: f64 = 0.1;
const NET_FRICTION: f64 = 0.8;

impl World {
    /// The world of `config` (checked: a value rapier cannot take is refused here, not
    /// met inside a step) with the arm of `urdf` at rest: the model's world.
    pub fn new(urdf: &str, config: SimConfig, seed: u64) -> Result<Self, ArmError> {
        Self::unlike_the_model(urdf, config, WorldConfig::default(), seed)
    }

    /// The world of `config` as `departures` changes it (config/worlds/): the racket's
    /// contact and mounting, the air's drag, the motors' torques and stiffness.
    pub fn unlike_the_model(
        urdf: &str,
        config: SimConfig,
        departures: WorldConfig,
        seed: u64,
    ) -> Result<Self, ArmError> {
        rally_core::check::Validate::validate(&config)?;
        rally_core::check::Validate::validate(&departures)?;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -config.physics.gravity);
        physics.integration_parameters.dt = config.physics.step;
        physics.integration_parameters.num_solver_iterations = config.physics.substeps;
        let friction = config.racket.friction * departures.racket_friction_factor;
        let racket = Racket {
            restitution: departures.restitution(config.racket.restitution)?,
            friction,
            mounting: departures.racket_mounting(),
        };
        let motors = motors_in(&config.arm, &departures);
        // The arm touches the ball only; its links neither collide with each other nor
        // with the floor (the real one has no floor sensor either).
        let arm = SimArm::build(
            &mut physics,
            urdf,
            &motors,
            racket,
            InteractionGroups::new(ARM_GROUP, BALL_GROUP, InteractionTestMode::And),
        )?;
        arm.scale_torque_limits(&mut physics, departures.torque_limit_factor);
        let mut ball_properties = config.ball.properties();
        ball_properties.drag *= departures.drag_factor;
        let ground = physics.insert_body(RigidBodyBuilder::fixed());
        let floor = physics.insert_collider(
            ColliderBuilder::halfspace(rapier3d_f64::na::Unit::new_unchecked(Vector::Z))
                .restitution(config.ball.floor_restitution)
                .restitution_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(InteractionGroups::new(
                    FLOOR_GROUP,
                    BALL_GROUP,
                    InteractionTestMode::And,
                )),
            Some(ground),
        );
        let court = &config.court;
        // A 2 cm thick sheet from the floor to the net's top.
        let net = physics.insert_collider(
            ColliderBuilder::cuboid(0.01, 0.5 * court.net_width, 0.5 * court.net_height)
                .translation(Vector::new(court.net_x, 0.0, 0.5 * court.net_height))
                .restitution(NET_RESTITUTION)
                .friction(NET_FRICTION)
                .collision_groups(InteractionGroups::new(
                    NET_GROUP,
                    BALL_GROUP,
                    InteractionTestMode::And,
                )),
            Some(ground),
        );
        let rest: [f64; 7] = std::array::from_fn(|i| config.arm.rest[i]);
        let mut world = Self {
            physics,
            departures,
            ball_properties,
            friction,
            arm,
            floor,
            net,
            ball: None,
            time: 0.0,
            events: Vec::with_capacity(16),
            rng: SmallRng::seed_from_u64(seed),
            config,
        };
        world.arm.set_targets(&mut world.physics, &rest, &[0.0; 7]);
        Ok(world)
    }

    /// The ball's properties in this world: the launcher aims with its drag (it was
    /// set up in this air).
    pub fn ball_properties(&self) -> BallProperties {
        self.ball_properties
    }

    /// The sim clock, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The racket head's pose in the world frame.
    pub fn head_pose_in_world(&self) -> nalgebra::Isometry3<f64> {
        self.arm.head_pose(&self.physics)
    }

    pub fn arm_state(&self) -> JointState {
        self.arm.state(&self.physics)
    }

    /// Drives every joint towards (q, q̇) until the next setpoint.
    pub fn drive(&mut self, q: &[f64; 7], qd: &[f64; 7]) {
        self.arm.set_targets(&mut self.physics, q, qd);
    }

    /// Throws a ball: it appears at the throw's launch state now.
    pub fn launch(&mut self, throw: &Throw) {
        if let Some(old) = self.ball.take() {
            self.physics.remove_body_with_colliders(old.body, true);
        }
        let properties = self.ball_properties;
        let p = throw.launch.position;
        let v = throw.launch.velocity;
        let body = self.physics.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(vector(&p))
                .linvel(vector(&v))
                .angvel(vector(&throw.spin))
                .ccd_enabled(true)
                .can_sleep(false),
        );
        let collider = self.physics.insert_collider(
            // A shell, not rapier's solid ball: its inertia sets what friction does to
            // its spin on the strings and the floor.
            ColliderBuilder::ball(properties.radius)
                .mass_properties(MassProperties::new(
                    vector(&Vector3::zeros()),
                    properties.mass,
                    vector(&Vector3::repeat(
                        properties.inertia_factor * properties.mass * properties.radius.powi(2),
                    )),
                ))
                .restitution(0.0)
                .friction(self.friction)
                .collision_groups(InteractionGroups::new(
                    BALL_GROUP,
                    ARM_GROUP | FLOOR_GROUP | NET_GROUP,
                    InteractionTestMode::And,
                )),
            Some(body),
        );
        self.ball = Some(Ball {
            body,
            collider,
            properties,
            previous: p,
            previous_velocity: v,
            previous_strings: Vector3::zeros(),
            crossed: false,
            bounced: false,
            struck: false,
            netted: false,
            landed: false,
        });
        self.events.push(BallEvent::Launch { t: self.time, p, v });
    }

    /// A throw drawn from the launcher's distribution (seeded), with this ball's drag and
    /// Magnus coefficient.
    pub fn random_throw(&mut self) -> Throw {
        let model = self.config.flight();
        let drag = self.ball_properties.drag;
        self.config
            .launcher
            .clone()
            .sample(&model, drag, &mut self.rng)
    }

    /// The ball's position and velocity, if one is in the air or on the floor.
    pub fn ball_state(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let ball = self.ball.as_ref()?;
        let body = &self.physics.bodies[ball.body];
        let (p, v) = (body.translation(), body.linvel());
        Some((Vector3::new(p.x, p.y, p.z), Vector3::new(v.x, v.y, v.z)))
    }

    /// The ball's angular velocity, rad/s, if one is in play.
    pub fn ball_spin(&self) -> Option<Vector3<f64>> {
        let ball = self.ball.as_ref()?;
        let w = self.physics.bodies[ball.body].angvel();
        Some(Vector3::new(w.x, w.y, w.z))
    }

    /// The events since the last call.
    pub fn drain_events(&mut self) -> impl Iterator<Item = BallEvent> + '_ {
        self.events.drain(..)
    }

    /// One control period: the physics steps it holds, the setpoint held throughout.
    pub fn step_period(&mut self) {
        for _ in 0..self.config.steps_per_period() {
            self.step_physics();
        }
    }

    fn step_physics(&mut self) {
        let dt = self.config.physics.step;
        let g = self.config.physics.gravity;
        if let Some(ball) = &self.ball {
            // Drag −m·k·|v|·v and the Magnus force m·c·(ω × v) at the step's midpoint
            // velocity, so they do not lag a step; ω is the body's own, which the racket's
            // and the floor's friction change.
            let body = &mut self.physics.bodies[ball.body];
            let (v, w) = (body.linvel(), body.angvel());
            let (v, w) = (Vector3::new(v.x, v.y, v.z), Vector3::new(w.x, w.y, w.z));
            let (k, c) = (ball.properties.drag, ball.properties.magnus);
            let accel =
                |v: &Vector3<f64>| -k * v.norm() * v + c * w.cross(v) - Vector3::new(0.0, 0.0, g);
            let mid = v + 0.5 * dt * accel(&v);
            let force = ball.properties.mass * (-k * mid.norm() * mid + c * w.cross(&mid));
            body.reset_forces(false);
            body.add_force(vector(&force), true);
        }
        self.physics.step();
        self.time += dt;
        self.detect_events();
    }

    fn detect_events(&mut self) {
        let Some(ball) = self.ball.as_mut() else {
            return;
        };
        let body = &self.physics.bodies[ball.body];
        let (p, v) = (body.translation(), body.linvel());
        let (p, v) = (Vector3::new(p.x, p.y, p.z), Vector3::new(v.x, v.y, v.z));
        let t = self.time;
        let plane = self.config.launcher.plane_x;
        if !ball.crossed && ball.previous.x > plane && p.x <= plane {
            // Between the last step and this one, where the chord meets the plane.
            let s = (ball.previous.x - plane) / (ball.previous.x - p.x);
            let dt = self.config.physics.step;
            self.events.push(BallEvent::Crossing {
                t: t - dt + s * dt,
                p: ball.previous + (p - ball.previous) * s,
            });
            ball.crossed = true;
        }
        let touching = |other: ColliderHandle| {
            self.physics
                .narrow_phase
                .contact_pair(ball.collider, other)
                .is_some_and(|pair| pair.has_any_active_contact())
        };
        let on_racket = touching(self.arm.head_collider);
        let strings = |at: &Vector3<f64>| {
            let u = self.physics.bodies[self.arm.racket_body()].velocity_at_point(vector(at));
            Vector3::new(u.x, u.y, u.z)
        };
        // Contact pairs turn active a little before the strings are reached (rapier
        // predicts contacts), so the bounce is the step in which the ball, relative to
        // the strings, turns from approaching to leaving; restitution relates the
        // velocities on either side of it.
        if on_racket {
            let head = self.arm.head_pose(&self.physics);
            let normal = head * nalgebra::Vector3::z();
            let side = (p - head.translation.vector).dot(&normal).signum();
            let u = strings(&p);
            let approach = (ball.previous_velocity - ball.previous_strings).dot(&normal) * side;
            let leave = (v - u).dot(&normal) * side;
            if !ball.bounced && approach < 0.0 && leave >= 0.0 {
                self.events.push(BallEvent::Contact {
                    t,
                    p,
                    v_in: ball.previous_velocity,
                    v_out: v,
                    racket_in: ball.previous_strings,
                    racket_out: u,
                });
                ball.bounced = true;
                ball.struck = true;
            }
        } else {
            ball.bounced = false;
        }
        ball.previous_velocity = v;
        ball.previous_strings = strings(&p);
        if !ball.netted && touching(self.net) {
            ball.netted = true;
            self.events.push(BallEvent::Net { t, p });
        }
        if !ball.landed && touching(self.floor) {
            ball.landed = true;
            let (ahead, landing) = touchdown(&p, &v, ball.properties.radius);
            self.events.push(BallEvent::Landing {
                t: t + ahead,
                p: landing,
                struck: ball.struck,
            });
        }
        ball.previous = p;
    }
}

/// Rapier reports the floor contact a little ahead (its prediction distance): the ball
/// carried on from `p` at `v` to where its centre is one `radius` above the floor; how
/// long that takes, s, and where.
fn touchdown(p: &Vector3<f64>, v: &Vector3<f64>, radius: f64) -> (f64, Vector3<f64>) {
    let above = p.z - radius;
    let ahead = if v.z < 0.0 {
        (above / -v.z).max(0.0)
    } else {
        0.0
    };
    let mut landing = p + v * ahead;
    landing.z = radius;
    (ahead, landing)
}

/// The arm's motors in a world unlike the model: the stiffness scaled, the damping by
/// its square root (the damping ratio kept).
fn motors_in(arm: &ArmConfig, departures: &WorldConfig) -> ArmConfig {
    let mut motors = arm.clone();
    let damping = departures.motor_damping_factor();
    motors
        .stiffness
        .iter_mut()
        .for_each(|k| *k *= departures.motor_stiffness_factor);
    motors.damping.iter_mut().for_each(|d| *d *= damping);
    motors
}
