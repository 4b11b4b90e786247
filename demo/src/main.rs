//! `rally-demo` (run as `rally demo`): the main job, the whole simulated stack end to end
//! as separate processes over iceoryx2 — `rally-sim` (the rapier3d WAM and launcher),
//! `rally-tracker` (the sim's ball through the 120 Hz noise model) and `rallyd` (EKF,
//! commit, policy, ProMP, 500 Hz playback) — with a learned hitting policy pushed to
//! rallyd. It throws balls, counts the hits from the sim's own contact events, and
//! summarises.

mod figures;
mod online;
mod policy;
mod stack;

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use nalgebra::Vector3;
use rally_core::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
use rally_core::scene::SimConfig;
use rally_core::tracking::Observation;
use rally_ipc::messages::{
    BallObservation, DropReason, EpisodeReason, EpisodeReport, EventKind, LaunchRequest,
    LaunchResponse, Phase, PolicyMessage, ReturnFate, SimEvent, Telemetry,
};
use rally_ipc::{Client, Subscriber, open_node_with_prefix, services, to_seconds};
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

use rally_cli::args::finite_numbers;
use rally_cli::config::Ball as BallChoice;
use rally_cli::failure::Failure;
use rally_cli::live::{IpcNode, ipc_failure, poll, subscriber};
use stack::Stack;
use std::process::ExitCode;

use clap::Parser;
use rally_cli::program;

fn main() -> ExitCode {
    program::main(|args: Args| run(&args))
}

/// The whole simulated stack, end to end: rally-sim, rally-tracker and rallyd as their
/// own processes, a learnt policy pushed to rallyd, balls thrown, a summary and figures.
#[derive(Debug, Parser)]
#[command(name = "rally-demo", bin_name = "rally demo", version)]
pub struct Args {
    /// The ball: table-tennis balls, or shuttlecocks (the sim, rallyd and the learner
    /// then read config/shuttlecock/).
    #[arg(long, value_enum, default_value_t = BallChoice::TableTennis)]
    ball: BallChoice,
    /// Balls to throw.
    #[arg(long, default_value_t = 50)]
    throws: usize,
    /// The hitting policy (JSON, from `rally learn`); without it one is learned for this
    /// setup, or taken from the cache if it was learned before.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// τ_des x,y on the floor, m: where rallyd returns the balls [default: rallyd's
    /// config]. A policy learnt over a region of targets (`[task] target_spread`) aims
    /// for it; any other plays as it learnt.
    #[arg(long, value_parser = finite_numbers::<2>, allow_hyphen_values = true, conflicts_with = "targets")]
    target: Option<[f64; 2]>,
    /// τ_des drawn per ball uniformly in the rectangle `--targets=x0,y0,x1,y1` on the
    /// floor, m, and told to rallyd before each throw; alone, a 2 m × 2 m square at the
    /// centre of the opponent's half.
    #[arg(
        long,
        value_parser = finite_numbers::<4>,
        allow_hyphen_values = true,
        num_args = 0..=1,
        require_equals = true
    )]
    targets: Option<Option<[f64; 4]>>,
    /// The sim steps once per rallyd command: deterministic timing, as fast as the
    /// processes go (the default).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// The sim runs on the wall clock and rallyd on its 500 Hz timer.
    #[arg(long)]
    realtime: bool,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Figures, CSV and the processes' logs go here.
    #[arg(long, default_value = "target/rally-demo")]
    out: PathBuf,
    /// End with one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Have rallyd record every tick to this file, for `rallyd --replay`.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Run `rally view` beside the stack, saving the run to demo.rrd in the output
    /// folder (open it with `rerun`).
    #[arg(long)]
    view: bool,
    /// A world unlike the model (config/worlds/): the sim and its tracker play it; the
    /// policy, the prior and rallyd know only the model.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Run the online learner beside the stack from the demo's policy: it learns from
    /// rallyd's episode reports alone and pushes what it learns as it goes; the summary
    /// gains the learning curve, per 25 balls, and learning.png.
    #[arg(long)]
    online: bool,
    /// The online learner.
    #[arg(long, value_enum, default_value_t = online::Learner::Aim, requires = "online")]
    learner: online::Learner,
}

/// One ball, as the sim saw it and rallyd reported it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Ball {
    pub ball: usize,
    /// The true crossing of the hitting plane (y, z), if the ball got there.
    pub crossing: Option<[f64; 2]>,
    /// rallyd's predicted crossing at the commit, and whether it committed.
    pub predicted: Option<[f64; 2]>,
    pub committed: bool,
    /// Why rallyd let the ball go, when it did.
    pub let_go: Option<&'static str>,
    /// The racket sent the ball back (a sim contact with the ball leaving towards +x).
    pub hit: bool,
    /// The sim judged its landing in the opponent's half.
    pub returned: bool,
    /// It touched the net.
    pub net: bool,
    /// τ_des rallyd aimed this ball at.
    pub target: Option<[f64; 2]>,
    /// Where the ball first touched the floor.
    pub landing: Option<[f64; 3]>,
    /// rallyd's cost of the episode (eq. 5.5).
    pub cost: Option<f64>,
    /// rallyd's own judgement from the outgoing track: returned or not, and where it
    /// says the ball lands (None: not judged).
    pub judged_returned: Option<bool>,
    pub judged_landing: Option<[f64; 3]>,
    /// The policy version rallyd swung with.
    pub policy_version: Option<u64>,
}

/// The run's summary, also the `--json` line.
#[derive(Debug, Serialize)]
struct Summary {
    mode: &'static str,
    throws: usize,
    hits: usize,
    hit_rate: f64,
    /// Over the net and in the opponent's half, of all balls.
    returns: usize,
    return_rate: f64,
    /// Balls that touched the net.
    net: usize,
    committed: usize,
    /// Of the balls the sim saw hit: the share rallyd judged (from its tracker alone) as
    /// the sim did, returned or not; and the median distance of its judged landing from
    /// the sim's, m.
    judged_agree: f64,
    judged_landing_error_m: f64,
    /// Of the returned balls: the landing's distance from the ball's τ_des, m.
    mean_landing_error: f64,
    landing_error_median_m: f64,
    /// The share of returned balls within 20 cm and 50 cm of their τ_des.
    within_20cm: f64,
    within_50cm: f64,
    /// The least-squares slope of landing against τ_des, in x and in y (NaN with one
    /// target).
    slope_x: f64,
    slope_y: f64,
    mean_cost: f64,
    commit_p99_us: f64,
    jitter_p99_us: f64,
    overruns: u64,
    faults: u64,
    /// The kinds of fault seen, by name.
    fault_names: Vec<&'static str>,
    policy: String,
    /// With `--online`: the learner, how the run learnt per 25 balls (by the sim's
    /// truth), the last 50 balls, and how many of its aims the learner took back.
    #[serde(skip_serializing_if = "Option::is_none")]
    online: Option<online::Learner>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    learning_curve: Vec<online::Window>,
    #[serde(skip_serializing_if = "Option::is_none")]
    last_50: Option<online::Window>,
    #[serde(skip_serializing_if = "Option::is_none")]
    taken_back: Option<usize>,
    out: PathBuf,
    seconds: f64,
}

/// The predictions of the first ball, for the figure like the thesis's Fig. 5.4:
/// (time before the true crossing, predicted y, predicted z).
pub type PredictionTrace = Vec<(f64, f64, f64)>;

pub fn run(args: &Args) -> Result<(), Failure> {
    let started = Instant::now();
    let lockstep = !args.realtime;
    let here = std::env::current_exe().map_err(|e| Failure::Failed(e.into()))?;
    let sim_binary = program::sibling("rally-sim")?;
    let daemon_binary = program::sibling("rallyd")?;
    let tracker_binary = program::sibling("rally-tracker")?;
    // The repository (target/release/rally-demo → ../../): the processes read config/ from it.
    let root = here
        .ancestors()
        .nth(3)
        .filter(|root| root.join("config/wam7.urdf").exists())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    let out = if args.out.is_absolute() {
        args.out.clone()
    } else {
        root.join(&args.out)
    };
    std::fs::create_dir_all(&out)
        .map_err(|e| Failure::Failed(anyhow!("creating {}: {e}", out.display())))?;
    let chosen = policy::choose(args.policy.as_deref(), &root, args.ball, args.quiet)?;
    let message = PolicyMessage::from_policy(&chosen.policy)
        .map_err(|e| Failure::BadInput(anyhow!("the policy does not fit rallyd: {e}")))?;

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // Ctrl-C stops the demo; dropping the stack then stops every child.
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));

    let mut stack = Stack::new(root.clone());
    let mode = if lockstep { "--lockstep" } else { "--realtime" };
    let (sim_config, mut daemon_config) = (
        args.ball.config_file("sim.toml"),
        args.ball.config_file("rallyd.toml"),
    );
    if args.online && args.learner.explores() {
        daemon_config = online::exploring_config(&root, &daemon_config, &out)?;
    }
    if args.view {
        // First, so that it sees the first state and ball.
        let rrd = out.join("demo.rrd").to_string_lossy().into_owned();
        stack.spawn(
            "rally-view",
            &program::sibling("rally-view")?,
            &["--save", &rrd, "--sim-config", &sim_config],
            &out.join("rally-view.log"),
        )?;
        std::thread::sleep(Duration::from_millis(200));
    }
    let world = args
        .world
        .as_ref()
        .map(|w| w.to_string_lossy().into_owned());
    let world_args: Vec<&str> = world.iter().flat_map(|w| ["--world", w.as_str()]).collect();
    stack.spawn(
        "rally-sim",
        &sim_binary,
        &[&[mode, "--config", &sim_config][..], &world_args].concat(),
        &out.join("rally-sim.log"),
    )?;
    let record = args
        .record
        .as_ref()
        .map(|path| path.to_string_lossy().into_owned());
    let mut daemon_args = vec!["--config", &daemon_config];
    if lockstep {
        daemon_args.push("--lockstep");
    }
    if let Some(path) = &record {
        daemon_args.extend(["--record", path]);
    }
    stack.spawn(
        "rallyd",
        &daemon_binary,
        &daemon_args,
        &out.join("rallyd.log"),
    )?;
    let seed = args.seed.to_string();
    stack.spawn(
        "rally-tracker",
        &tracker_binary,
        &[&["--source", "sim", "--seed", &seed][..], &world_args].concat(),
        &out.join("tracker.log"),
    )?;

    let node = open_node_with_prefix("rally-demo", Some(&stack.prefix))
        .map_err(|e| Failure::Failed(anyhow!(e)))?;
    let mut ports = Ports::open(&node)?;
    // rallyd is up when it publishes telemetry; then the policy goes in.
    let first = wait_for(&mut stack, &stop, Duration::from_secs(20), || {
        ports.telemetry()
    })?
    .ok_or_else(|| Failure::Failed(anyhow!("rallyd sent no telemetry within 20 s")))?;
    let answer = rally_cli::live::policy::push_from(&node, &message, 5.0)?;
    if answer.accepted != 1 {
        return Err(Failure::Rejected(anyhow!(
            "rallyd rejected the policy: {}",
            answer.reason()
        )));
    }
    if args.online {
        let start = out.join("policy.json");
        let text = serde_json::to_string(&chosen.policy).map_err(|e| Failure::Failed(e.into()))?;
        std::fs::write(&start, text)
            .map_err(|e| Failure::Failed(anyhow!("writing {}: {e}", start.display())))?;
        online::spawn(&mut stack, args.learner, &start, &out, args.throws)?;
    }
    if let Some(target) = args.target {
        let answer = rally_cli::live::target::set_target(&node, target, 5.0)?;
        if answer.accepted != 1 {
            return Err(Failure::BadInput(anyhow!(
                "--target {target:?}: rallyd refused it (finite, within {} m)",
                rally_core::hitting::MAX_TARGET
            )));
        }
    }
    if !args.json {
        rally_cli::outln!("rally demo — {} balls, {} mode", args.throws, &mode[2..]);
        rally_cli::outln!(
            "policy: {} → rallyd policy version {}",
            chosen.source,
            answer.version
        );
        rally_cli::outln!("output: {}\n", out.display());
    }
    let mut last_telemetry = first;
    // Let the tracker connect before the first ball.
    std::thread::sleep(Duration::from_millis(300));

    let config = EstimatorConfig::rally().with_ball(args.ball.kind());
    let predictor = CrossingPredictor::new(&config);
    let mut filter = BallFilter::new(&config);
    let mut trace: PredictionTrace = Vec::new();
    let mut balls = Vec::with_capacity(args.throws);
    let (mut faults, mut fault_flags) = (0u64, 0u32);
    // Every episode report, as `rally episodes` prints them.
    let episodes_path = out.join("episodes.jsonl");
    let mut episode_log = std::io::BufWriter::new(
        std::fs::File::create(&episodes_path)
            .map_err(|e| Failure::Failed(anyhow!("creating {}: {e}", episodes_path.display())))?,
    );
    let court = scene(&root.join(&sim_config))?.court;
    let targets = args.targets.map(|given| {
        given.unwrap_or_else(|| {
            let [x, y] = court.centre();
            [x - 1.0, y - 1.0, x + 1.0, y + 1.0]
        })
    });
    let mut aim_rng = SmallRng::seed_from_u64(args.seed ^ 0x7A26_E700);
    let bar = rally_cli::progress::bar(args.throws as u64, args.quiet || args.json, "balls");
    for index in 1..=args.throws {
        // The next ball waits for the arm to be back at rest.
        let mut seen = None;
        wait_for(&mut stack, &stop, Duration::from_secs(30), || {
            let telemetry = ports.telemetry()?;
            seen = telemetry.or(seen);
            Ok(telemetry.filter(|t| t.phase == Phase::Idle as u32))
        })?
        .ok_or_else(|| {
            Failure::Failed(anyhow!(
                "rallyd did not come back to idle within 30 s ({})",
                why_not_idle(seen)
            ))
        })?;
        // This ball's τ_des: drawn and told to rallyd, or rallyd's own.
        let aim = match targets {
            Some([x0, y0, x1, y1]) => {
                let aim = [aim_rng.random_range(x0..=x1), aim_rng.random_range(y0..=y1)];
                let answer = rally_cli::live::target::set_target(&node, aim, 5.0)?;
                if answer.accepted != 1 {
                    return Err(Failure::BadInput(anyhow!(
                        "--targets: rallyd refused τ_des {aim:?}"
                    )));
                }
                aim
            }
            None => last_telemetry.target,
        };
        let request = LaunchRequest {
            speed: 0.0,
            target: [0.0; 2],
            has_target: 0,
            has_seed: 1,
            seed: args.seed * 1000 + index as u64,
        };
        let pending = ports
            .launcher
            .send_copy(request)
            .map_err(ipc_failure("launching"))?;
        let launch = wait_for(&mut stack, &stop, Duration::from_secs(5), || {
            pending
                .receive()
                .map(|r| r.map(|r| *r))
                .map_err(ipc_failure("launch response"))
        })?
        .ok_or_else(|| Failure::Failed(anyhow!("the sim did not answer the launch")))?;
        let launched_at = to_seconds(launch.timestamp_ns);
        filter.reset();
        let mut ball = Ball {
            ball: index,
            target: Some(aim),
            ..Ball::default()
        };
        let mut predictions = Vec::new();
        let mut landed = false;
        let until = Instant::now() + Duration::from_secs(30);
        // The ball is done once it has landed and rallyd is back at rest (its episode
        // report is published when the retract ends).
        let mut done = false;
        while !done && Instant::now() < until {
            stack.check()?;
            if stop.load(Ordering::SeqCst) {
                return Err(Failure::Failed(anyhow!(
                    "interrupted: every process stopped"
                )));
            }
            while let Some(e) = ports.events.receive().map_err(ipc_failure("events"))? {
                if e.launch_id != launch.launch_id {
                    continue;
                }
                match e.kind {
                    k if k == EventKind::Crossing as u32 => {
                        ball.crossing = Some([e.position[1], e.position[2]]);
                        predictions
                            .iter_mut()
                            .for_each(|p: &mut (f64, f64, f64)| p.0 -= to_seconds(e.timestamp_ns));
                    }
                    k if k == EventKind::Contact as u32 && e.velocity[0] > 0.0 => ball.hit = true,
                    k if k == EventKind::Net as u32 => ball.net = true,
                    k if k == EventKind::In as u32 => ball.returned = true,
                    k if k == EventKind::Landing as u32 && !landed => {
                        ball.landing = Some(e.position);
                        landed = true;
                    }
                    _ => {}
                }
            }
            while let Some(o) = ports
                .observations
                .receive()
                .map_err(ipc_failure("observations"))?
            {
                let t = to_seconds(o.timestamp_ns);
                if trace.is_empty() && t >= launched_at && ball.crossing.is_none() {
                    let _ = filter.observe(&Observation::new(t, Vector3::from(o.position)));
                    if let Some(estimate) = filter.estimate()
                        && let Some(c) = predictor.hitting_mean(&estimate, launch.plane_x)
                    {
                        predictions.push((t, c.position.y, c.position.z));
                    }
                }
            }
            while let Some(report) = ports.episodes.receive().map_err(ipc_failure("episodes"))? {
                let report: EpisodeReport = *report;
                let line = serde_json::to_string(&rally_cli::live::status::Episode::from(&report))
                    .map_err(|e| Failure::Failed(e.into()))?;
                writeln!(episode_log, "{line}")?;
                // This ball's swing; a ball let go (say, the previous one bouncing back)
                // counts only while no swing is known.
                if to_seconds(report.predicted_time_ns) < launched_at || ball.committed {
                    continue;
                }
                ball.committed = report.committed == 1;
                ball.let_go = (report.committed == 0)
                    .then(|| report.reason().map_or("unknown", EpisodeReason::name));
                ball.predicted = Some([report.predicted_position[1], report.predicted_position[2]]);
                ball.cost = Some(report.cost);
                ball.policy_version = Some(report.policy_version);
                if report.fate().is_some_and(|f| f != ReturnFate::Unjudged) {
                    ball.judged_returned = Some(report.returned == 1);
                    ball.judged_landing = report.judged_landing[0]
                        .is_finite()
                        .then_some(report.judged_landing);
                }
            }
            while let Some(t) = ports.telemetry()? {
                if t.phase == Phase::Fault as u32 && last_telemetry.phase != Phase::Fault as u32 {
                    faults += 1;
                }
                fault_flags |= t.faults;
                last_telemetry = t;
            }
            // One more pass over the reports once the ball is done.
            done = landed && last_telemetry.phase == Phase::Idle as u32;
            std::thread::sleep(Duration::from_micros(300));
        }
        if trace.is_empty() && ball.crossing.is_some() {
            trace = predictions;
        }
        balls.push(ball);
        bar.inc(1);
    }
    bar.finish_and_clear();
    episode_log.flush()?;
    // The last telemetry after the last ball.
    std::thread::sleep(Duration::from_millis(200));
    while let Some(t) = ports.telemetry()? {
        last_telemetry = t;
    }
    drop(stack);

    let hits = balls.iter().filter(|b| b.hit).count();
    let returned: Vec<&Ball> = balls.iter().filter(|b| b.returned).collect();
    // Each returned ball's landing against its own τ_des.
    let pairs: Vec<([f64; 2], [f64; 2])> = returned
        .iter()
        .filter_map(|b| Some((b.target?, b.landing?)))
        .map(|(t, l)| (t, [l[0], l[1]]))
        .collect();
    let mut errors: Vec<f64> = pairs
        .iter()
        .map(|(t, l)| (l[0] - t[0]).hypot(l[1] - t[1]))
        .collect();
    errors.sort_by(f64::total_cmp);
    let within = |limit: f64| {
        errors.iter().filter(|e| **e <= limit).count() as f64 / errors.len().max(1) as f64
    };
    let hit: Vec<&Ball> = balls.iter().filter(|b| b.hit).collect();
    let agree = hit
        .iter()
        .filter(|b| b.judged_returned == Some(b.returned))
        .count();
    let mut judged_errors: Vec<f64> = hit
        .iter()
        .filter_map(|b| Some((b.judged_landing?, b.landing?)))
        .map(|(j, l)| (j[0] - l[0]).hypot(j[1] - l[1]))
        .collect();
    judged_errors.sort_by(f64::total_cmp);
    // Swings only: a ball let go has no cost (NaN: nothing was measured).
    let costs: Vec<f64> = balls
        .iter()
        .filter_map(|b| b.cost)
        .filter(|c| c.is_finite())
        .collect();
    let learning_curve = if args.online {
        online::learning_curve(&balls)
    } else {
        Vec::new()
    };
    let summary = Summary {
        mode: &mode[2..],
        throws: balls.len(),
        hits,
        hit_rate: hits as f64 / balls.len().max(1) as f64,
        returns: returned.len(),
        return_rate: returned.len() as f64 / balls.len().max(1) as f64,
        net: balls.iter().filter(|b| b.net).count(),
        committed: balls.iter().filter(|b| b.committed).count(),
        judged_agree: agree as f64 / hit.len().max(1) as f64,
        judged_landing_error_m: judged_errors
            .get(judged_errors.len() / 2)
            .copied()
            .unwrap_or(f64::NAN),
        mean_landing_error: mean(&errors),
        landing_error_median_m: errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN),
        within_20cm: within(0.2),
        within_50cm: within(0.5),
        slope_x: slope(pairs.iter().map(|(t, l)| (t[0], l[0]))),
        slope_y: slope(pairs.iter().map(|(t, l)| (t[1], l[1]))),
        mean_cost: mean(&costs),
        commit_p99_us: last_telemetry.commit_p99_us,
        jitter_p99_us: last_telemetry.jitter_p99_us,
        overruns: last_telemetry.overruns,
        faults,
        fault_names: rally_ipc::messages::faults::names(fault_flags).collect(),
        policy: chosen.source,
        online: args.online.then_some(args.learner),
        last_50: args.online.then(|| online::last(&balls, 50)),
        taken_back: args.online.then(|| online::taken_back(&out)),
        learning_curve,
        out: out.clone(),
        seconds: started.elapsed().as_secs_f64(),
    };
    figures::write(&out, &balls, &trace, &court)?;
    if args.online {
        online::figure(&out, &summary.learning_curve)?;
    }
    print_summary(&summary, args.json)
}

fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        f64::NAN
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

/// The least-squares slope of y against x (NaN when x does not vary).
fn slope(points: impl Iterator<Item = (f64, f64)> + Clone) -> f64 {
    let n = points.clone().count() as f64;
    let (mx, my) = points
        .clone()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (sxy, sxx) = points.fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    if sxx > 1e-12 { sxy / sxx } else { f64::NAN }
}

/// The scene config the sim reads (its court is what returns are judged against).
fn scene(path: &std::path::Path) -> Result<SimConfig, Failure> {
    SimConfig::from_toml(&rally_cli::config::read(path)?)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", path.display())))
}

fn print_summary(s: &Summary, json: bool) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    if json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(s).map_err(|e| Failure::Failed(e.into()))?
        )?;
        return Ok(());
    }
    let rows: [(&str, String); 16] = [
        ("balls", s.throws.to_string()),
        ("hits", s.hits.to_string()),
        ("hit rate", format!("{:.1} %", 100.0 * s.hit_rate)),
        (
            "returned",
            format!(
                "{} ({:.1} %: over the net and in)",
                s.returns,
                100.0 * s.return_rate
            ),
        ),
        ("into the net", s.net.to_string()),
        (
            "rallyd's judgement",
            format!(
                "as the sim's for {:.0} % of hits; its landings {:.0} mm from the sim's (median)",
                100.0 * s.judged_agree,
                1e3 * s.judged_landing_error_m
            ),
        ),
        ("committed swings", s.committed.to_string()),
        (
            "landing error",
            format!(
                "median {:.2} m, mean {:.2} m from τ_des (returns)",
                s.landing_error_median_m, s.mean_landing_error
            ),
        ),
        (
            "within 20 / 50 cm",
            format!(
                "{:.0} % / {:.0} %",
                100.0 * s.within_20cm,
                100.0 * s.within_50cm
            ),
        ),
        (
            "slope to τ_des",
            if s.slope_x.is_finite() && s.slope_y.is_finite() {
                format!("x {:.2}, y {:.2}", s.slope_x, s.slope_y)
            } else {
                "– (one target: --targets draws one per ball)".into()
            },
        ),
        ("mean cost (eq. 5.5)", format!("{:.2}", s.mean_cost)),
        ("commit latency p99", format!("{:.1} µs", s.commit_p99_us)),
        (
            "loop jitter p99",
            if s.mode == "lockstep" {
                "– (lockstep: no timer)".into()
            } else {
                format!("{:.1} µs", s.jitter_p99_us)
            },
        ),
        ("overruns", s.overruns.to_string()),
        (
            "faults",
            if s.faults == 0 {
                "0".into()
            } else {
                format!("{} ({})", s.faults, s.fault_names.join(", "))
            },
        ),
        ("wall time", format!("{:.0} s", s.seconds)),
    ];
    for (name, value) in rows {
        writeln!(out, "{name:>22}  {value}")?;
    }
    if let (Some(learner), Some(last)) = (s.online, s.last_50) {
        writeln!(
            out,
            "\nlearning online ({learner:?}; {} aims taken back), per 25 balls:",
            s.taken_back.unwrap_or(0)
        )?;
        writeln!(
            out,
            "{:>8} {:>9} {:>9} {:>10} {:>8}",
            "balls", "returned", "median", "within 20", "policy"
        )?;
        for w in s.learning_curve.iter().chain([&last]) {
            writeln!(
                out,
                "{:>8} {:>8.0}% {:>7.2} m {:>9.0}% {:>8}",
                if std::ptr::eq(w, &last) {
                    "last 50".to_string()
                } else {
                    w.balls.to_string()
                },
                100.0 * w.return_rate,
                w.landing_error_median_m,
                100.0 * w.within_20cm,
                w.policy_version
            )?;
        }
    }
    writeln!(out, "\nfigures: {}", s.out.display())?;
    Ok(())
}

/// Polls `f` until it yields or `within` passes, failing early when a child dies or the
/// user interrupts.
fn wait_for<T>(
    stack: &mut Stack,
    stop: &AtomicBool,
    within: Duration,
    mut f: impl FnMut() -> Result<Option<T>, Failure>,
) -> Result<Option<T>, Failure> {
    let until = Instant::now() + within;
    while Instant::now() < until {
        stack.check()?;
        if stop.load(Ordering::SeqCst) {
            return Err(Failure::Failed(anyhow!(
                "interrupted: every process stopped"
            )));
        }
        if let Some(v) = poll(Duration::from_millis(20), &mut f)? {
            return Ok(Some(v));
        }
    }
    Ok(None)
}

/// The demo's iceoryx2 ports.
struct Ports {
    events: Subscriber<SimEvent>,
    observations: Subscriber<BallObservation>,
    episodes: Subscriber<EpisodeReport>,
    telemetry: Subscriber<Telemetry>,
    launcher: Client<LaunchRequest, LaunchResponse>,
}

impl Ports {
    fn open(node: &IpcNode) -> Result<Self, Failure> {
        let launcher = rally_cli::live::launch::launch_client(node)?;
        Ok(Self {
            events: subscriber(node, &services::SIM_EVENTS)?,
            observations: subscriber(node, &services::OBSERVATIONS)?,
            episodes: subscriber(node, &services::EPISODES)?,
            telemetry: subscriber(node, &services::TELEMETRY)?,
            launcher,
        })
    }

    fn telemetry(&mut self) -> Result<Option<Telemetry>, Failure> {
        self.telemetry
            .receive()
            .map(|s| s.map(|s| *s))
            .map_err(ipc_failure("telemetry"))
    }
}

/// What rallyd's last telemetry says about why it is not idle: its phase, its faults and
/// the joint states it dropped, by reason.
fn why_not_idle(telemetry: Option<Telemetry>) -> String {
    let Some(t) = telemetry else {
        return "no telemetry from it".into();
    };
    let phase = Phase::from_u32(t.phase).map_or("unknown", Phase::name);
    let faults: Vec<_> = rally_ipc::messages::faults::names(t.faults).collect();
    let dropped: Vec<_> = DropReason::ALL
        .iter()
        .filter(|r| t.dropped_states[**r as usize] > 0)
        .map(|r| format!("{} {}", r.name(), t.dropped_states[*r as usize]))
        .collect();
    format!(
        "it is in {phase}; faults: {}; joint states dropped: {}",
        faults.join(", "),
        if dropped.is_empty() {
            "none".into()
        } else {
            dropped.join(", ")
        }
    )
}
