//! Throwing the balls: each waits for rallyd at rest, gets its τ_des, is launched by the
//! sim, and is followed — the sim's events, rallyd's report, the tracker's points for
//! the first ball's prediction trace — until it has landed and rallyd is at rest again.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use nalgebra::Vector3;
use rally_core::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
use rally_core::tracking::Observation;
use rally_ipc::messages::{EventKind, LaunchRequest, LaunchResponse, Phase, Telemetry};
use rally_ipc::{Node, ipc_failure, to_seconds};
use rally_program::failure::Failure;
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};

use crate::ball::Ball;
use crate::ports::{Ports, why_not_idle};
use crate::stack::Stack;
use crate::{Args, PredictionTrace};

/// What the whole run saw besides its balls.
pub struct Record {
    /// rallyd's telemetry after the last ball.
    pub last_telemetry: Telemetry,
    /// Faults entered, and the kinds seen ([`rally_ipc::messages::faults`] bits).
    pub faults: u64,
    pub fault_flags: u32,
    /// The first crossing ball's predictions.
    pub trace: PredictionTrace,
}

pub struct Play<'a> {
    stack: &'a mut Stack,
    node: &'a Node,
    ports: Ports,
    /// Every episode report, as `rally episodes` prints them.
    episode_log: BufWriter<File>,
    filter: BallFilter,
    predictor: CrossingPredictor,
    record: Record,
}

impl<'a> Play<'a> {
    pub fn new(
        stack: &'a mut Stack,
        node: &'a Node,
        ports: Ports,
        args: &Args,
        first: Telemetry,
    ) -> Result<Self, Failure> {
        let path = stack.out.join("episodes.jsonl");
        let log = File::create(&path)
            .map_err(|e| Failure::Failed(anyhow!("creating {}: {e}", path.display())))?;
        let config = EstimatorConfig::rally().with_ball(args.ball.kind());
        Ok(Self {
            stack,
            node,
            ports,
            episode_log: BufWriter::new(log),
            filter: BallFilter::new(&config),
            predictor: CrossingPredictor::new(&config),
            record: Record {
                last_telemetry: first,
                faults: 0,
                fault_flags: 0,
                trace: Vec::new(),
            },
        })
    }

    /// `args.throws` balls, each aimed at rallyd's τ_des or one drawn in `targets`.
    pub fn all(&mut self, args: &Args, targets: Option<[f64; 4]>) -> Result<Vec<Ball>, Failure> {
        let mut aim_rng = SmallRng::seed_from_u64(args.seed ^ 0x7A26_E700);
        let bar =
            rally_program::progress::bar(args.throws as u64, args.quiet || args.json, "balls");
        let mut balls = Vec::with_capacity(args.throws);
        for index in 1..=args.throws {
            self.wait_until_idle()?;
            let aim = match targets {
                Some([x0, y0, x1, y1]) => {
                    let aim = [aim_rng.random_range(x0..=x1), aim_rng.random_range(y0..=y1)];
                    set_target(self.node, aim, "--targets")?;
                    aim
                }
                None => self.record.last_telemetry.target,
            };
            balls.push(self.throw(Ball::new(index, aim), args.seed * 1000 + index as u64)?);
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(balls)
    }

    /// The run's record, with rallyd's telemetry after the last ball.
    pub fn finish(mut self) -> Result<Record, Failure> {
        self.episode_log.flush()?;
        std::thread::sleep(Duration::from_millis(200));
        while let Some(t) = self.ports.telemetry()? {
            self.record.last_telemetry = t;
        }
        Ok(self.record)
    }

    /// The next ball waits for the arm to be back at rest.
    fn wait_until_idle(&mut self) -> Result<(), Failure> {
        let mut seen = None;
        let ports = &mut self.ports;
        self.stack
            .wait_for(Duration::from_secs(30), || {
                let telemetry = ports.telemetry()?;
                seen = telemetry.or(seen);
                Ok(telemetry.filter(|t| t.phase() == Some(Phase::Idle)))
            })?
            .ok_or_else(|| {
                Failure::Failed(anyhow!(
                    "rallyd did not come back to idle within 30 s ({})",
                    why_not_idle(seen)
                ))
            })?;
        Ok(())
    }

    fn launch(&mut self, seed: u64) -> Result<LaunchResponse, Failure> {
        let request = LaunchRequest {
            has_seed: 1,
            seed,
            ..LaunchRequest::LAUNCHERS
        };
        let pending = self
            .ports
            .launcher
            .send_copy(request)
            .map_err(ipc_failure("launching"))?;
        self.stack
            .wait_for(Duration::from_secs(5), || {
                pending
                    .receive()
                    .map(|r| r.map(|r| *r))
                    .map_err(ipc_failure("launch response"))
            })?
            .ok_or_else(|| Failure::Failed(anyhow!("the sim did not answer the launch")))
    }

    /// One ball, followed until it has landed and rallyd is at rest (its episode report
    /// is published when the retract ends), or for 30 s.
    fn throw(&mut self, mut ball: Ball, seed: u64) -> Result<Ball, Failure> {
        let launch = self.launch(seed)?;
        let launched_at = to_seconds(launch.timestamp_ns);
        self.filter.reset();
        let mut predictions: PredictionTrace = Vec::new();
        let until = Instant::now() + Duration::from_secs(30);
        let mut done = false;
        while !done && Instant::now() < until {
            self.stack.check()?;
            while let Some(e) = self.ports.events.receive().map_err(ipc_failure("events"))? {
                if e.launch_id != launch.launch_id {
                    continue;
                }
                ball.on_event(&e);
                if e.kind() == Some(EventKind::Crossing) {
                    // The trace is against the time left to the true crossing.
                    let crossed = to_seconds(e.timestamp_ns);
                    predictions.iter_mut().for_each(|p| p.0 -= crossed);
                }
            }
            let tracing = self.record.trace.is_empty() && ball.crossing.is_none();
            self.predict(
                launched_at,
                launch.plane_x,
                tracing.then_some(&mut predictions),
            )?;
            self.take_reports(&mut ball, launched_at)?;
            self.take_telemetry()?;
            // One more pass over the reports once the ball is done.
            done =
                ball.landing.is_some() && self.record.last_telemetry.phase() == Some(Phase::Idle);
            std::thread::sleep(Duration::from_micros(300));
        }
        if self.record.trace.is_empty() && ball.crossing.is_some() {
            self.record.trace = predictions;
        }
        Ok(ball)
    }

    /// The tracker's points so far; while `tracing`, the demo's own EKF over those of
    /// this launch, and its predicted crossing of the plane at `plane_x` after each.
    fn predict(
        &mut self,
        launched_at: f64,
        plane_x: f64,
        mut tracing: Option<&mut PredictionTrace>,
    ) -> Result<(), Failure> {
        while let Some(o) = self
            .ports
            .observations
            .receive()
            .map_err(ipc_failure("observations"))?
        {
            let t = to_seconds(o.timestamp_ns);
            let Some(predictions) = tracing.as_deref_mut().filter(|_| t >= launched_at) else {
                continue;
            };
            let _ = self
                .filter
                .observe(&Observation::new(t, Vector3::from(o.position)));
            if let Some(estimate) = self.filter.estimate()
                && let Some(c) = self.predictor.hitting_mean(&estimate, plane_x)
            {
                predictions.push((t, c.position.y, c.position.z));
            }
        }
        Ok(())
    }

    fn take_reports(&mut self, ball: &mut Ball, launched_at: f64) -> Result<(), Failure> {
        while let Some(report) = self
            .ports
            .episodes
            .receive()
            .map_err(ipc_failure("episodes"))?
        {
            let report = *report;
            let line = serde_json::to_string(&rally_cli::live::status::Episode::from(&report))
                .map_err(|e| Failure::Failed(e.into()))?;
            writeln!(self.episode_log, "{line}")?;
            ball.on_report(&report, launched_at);
        }
        Ok(())
    }

    fn take_telemetry(&mut self) -> Result<(), Failure> {
        while let Some(t) = self.ports.telemetry()? {
            let entered = t.phase() == Some(Phase::Fault)
                && self.record.last_telemetry.phase() != Some(Phase::Fault);
            self.record.faults += u64::from(entered);
            self.record.fault_flags |= t.faults;
            self.record.last_telemetry = t;
        }
        Ok(())
    }
}

/// Tells rallyd τ_des `target`; `what` names the option it came from in a refusal.
pub fn set_target(node: &Node, target: [f64; 2], what: &str) -> Result<(), Failure> {
    let answer = rally_cli::live::target::set_target(node, target, 5.0)?;
    if !answer.is_accepted() {
        return Err(Failure::BadInput(anyhow!(
            "{what}: rallyd refused τ_des {target:?} (finite, within {} m)",
            rally_core::hitting::MAX_TARGET
        )));
    }
    Ok(())
}
