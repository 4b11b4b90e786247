//! `rally launch`: asks the running sim to throw one ball and reports its events.

use std::io::Write;
use std::time::Duration;

use anyhow::anyhow;
use rally_core::ball::SpinDraw;
use rally_ipc::messages::{EventKind, LaunchRequest, LaunchResponse, SimEvent};
use rally_ipc::{Client, services, to_seconds};
use serde::Serialize;

use rally_ipc::{ipc_failure, open_node, poll};
use rally_program::args::finite_numbers;
use rally_program::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Launch speed, m/s [default: the launcher's random flight time].
    #[arg(long)]
    speed: Option<f64>,
    /// Aim point y,z on the hitting plane, m [default: random in the launcher's area].
    #[arg(long, value_parser = finite_numbers::<2>, allow_hyphen_values = true)]
    target: Option<[f64; 2]>,
    /// Seed of the throw [default: the sim's own random stream].
    #[arg(long)]
    seed: Option<u64>,
    /// Spin the ball: `KIND:RAD_S` or `KIND:LO-HI`, KIND none, topspin, backspin,
    /// sidespin or random [default: as the sim's `[launcher]` says].
    #[arg(long)]
    spin: Option<SpinDraw>,
    /// Give up waiting for the landing after this many seconds of wall time.
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
    /// One JSON object instead of lines of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize, Default)]
struct Point {
    t: f64,
    p: [f64; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    v: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    v_out: Option<[f64; 3]>,
}

#[derive(Serialize)]
struct Report {
    launch: Point,
    k: f64,
    radius: f64,
    /// The ball's spin at launch, rad/s.
    spin: [f64; 3],
    crossing: Option<Point>,
    contact: Option<Point>,
    landing: Option<Point>,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let speed = args.speed.unwrap_or(0.0);
    if !(speed >= 0.0 && speed.is_finite()) {
        return Err(Failure::BadInput(anyhow!("--speed must be finite and > 0")));
    }
    let node = open_node("rally-launch")?;
    // Listen before asking, so no event is missed.
    let events = services::SIM_EVENTS.subscriber(&node)?;
    let client = launch_client(&node)?;
    let request = LaunchRequest {
        speed,
        target: args.target.unwrap_or_default(),
        has_target: u32::from(args.target.is_some()),
        has_seed: u32::from(args.seed.is_some()),
        seed: args.seed.unwrap_or(0),
        ..LaunchRequest::LAUNCHERS
    };
    let request = match args.spin {
        Some(spin) => request.spinning(spin),
        None => request,
    };
    let pending = client
        .send_copy(request)
        .map_err(ipc_failure("sending the launch request"))?;
    let response = poll(Duration::from_secs(2), || {
        pending
            .receive()
            .map(|r| r.map(|r| *r))
            .map_err(ipc_failure("receiving the launch response"))
    })?
    .ok_or_else(|| Failure::Failed(anyhow!("no sim answered within 2 s: is rally-sim running?")))?;
    let mut report = Report::of(&response);
    let _ = poll(Duration::from_secs_f64(args.timeout.max(0.0)), || {
        while let Some(event) = events.receive().map_err(ipc_failure("receiving events"))? {
            if event.launch_id == response.launch_id && report.on_event(&event) {
                return Ok(Some(()));
            }
        }
        Ok(None)
    })?;
    let mut stdout = std::io::stdout().lock();
    if args.json {
        let text = serde_json::to_string(&report).map_err(|e| Failure::Failed(e.into()))?;
        writeln!(stdout, "{text}")?;
    } else {
        report.print(&mut stdout, response.launch_id)?;
    }
    Ok(())
}

impl Report {
    /// The launch as the sim answered it, before any event.
    fn of(response: &LaunchResponse) -> Self {
        Report {
            launch: Point {
                t: to_seconds(response.timestamp_ns),
                p: response.position,
                v: Some(response.velocity),
                ..Point::default()
            },
            k: response.drag,
            radius: response.radius,
            spin: response.spin,
            crossing: None,
            contact: None,
            landing: None,
        }
    }

    /// One of the launch's events; true once the ball has landed.
    fn on_event(&mut self, event: &SimEvent) -> bool {
        let point = Point {
            t: to_seconds(event.timestamp_ns),
            p: event.position,
            ..Point::default()
        };
        match event.kind() {
            Some(EventKind::Crossing) => self.crossing = Some(point),
            Some(EventKind::Contact) if self.contact.is_none() => {
                self.contact = Some(Point {
                    v_out: Some(event.velocity),
                    ..point
                })
            }
            Some(EventKind::Landing) => {
                self.landing = Some(point);
                return true;
            }
            _ => {}
        }
        false
    }

    fn print(&self, out: &mut impl Write, launch_id: u64) -> Result<(), Failure> {
        let show = |p: &Option<Point>| {
            p.as_ref().map_or("—".to_owned(), |p| {
                format!(
                    "t {:.3} s at ({:.3}, {:.3}, {:.3}) m",
                    p.t, p.p[0], p.p[1], p.p[2]
                )
            })
        };
        let [wx, wy, wz] = self.spin;
        writeln!(
            out,
            "launch {launch_id} (k {:.3} 1/m, radius {} m, spin ({wx:.0}, {wy:.0}, {wz:.0}) rad/s)",
            self.k, self.radius
        )?;
        writeln!(out, "crossing {}", show(&self.crossing))?;
        writeln!(out, "contact  {}", show(&self.contact))?;
        writeln!(out, "landing  {}", show(&self.landing))?;
        Ok(())
    }
}

/// A client of the sim's launch service on `node`.
pub fn launch_client(
    node: &rally_ipc::Node,
) -> Result<Client<LaunchRequest, LaunchResponse>, Failure> {
    Ok(services::LAUNCH.client(node)?)
}
