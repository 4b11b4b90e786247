//! `rally-demo` (run as `rally demo`): the main job, the whole simulated stack end to end
//! as separate processes over iceoryx2 — `rally-sim` (the rapier3d WAM and launcher),
//! `rally-tracker` (the sim's ball through the 120 Hz noise model) and `rallyd` (EKF,
//! commit, policy, ProMP, 500 Hz playback) — with a learned hitting policy pushed to
//! rallyd. It throws balls, scores each from the sim's own events and rallyd's report,
//! and summarises.

mod ball;
mod derived;
mod figures;
mod online;
mod play;
mod policy;
mod ports;
mod stack;
mod summary;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use clap::Parser;
use rally_core::ball::SpinDraw;
use rally_core::estimation::FilterKind;
use rally_core::scene::{SimConfig, WorldFile};
use rally_ipc::Node;
use rally_ipc::messages::PolicyMessage;
use rally_program::args::finite_numbers;
use rally_program::config::Ball as BallChoice;
use rally_program::entry;
use rally_program::failure::Failure;

use play::{Play, set_target};
use ports::Ports;
use stack::Stack;
use summary::Summary;

fn main() -> ExitCode {
    entry::main(|args: Args| run(&args))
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
    #[arg(long, value_enum, default_value_t = online::Learner::Calibrate, requires = "online")]
    learner: online::Learner,
    /// The learner's config (the prior's fit, and the model the online learner
    /// calibrates) [default: the ball's learn.toml].
    #[arg(long)]
    learn_config: Option<PathBuf>,
    /// The launcher spins its balls: `KIND:RAD_S` or `KIND:LO-HI`, KIND none, topspin,
    /// backspin, sidespin or random (the sim's `[launcher] spin_kind` and `spin_rad_s`).
    #[arg(long)]
    spin: Option<SpinDraw>,
    /// rallyd's ball filter (its `[estimator] filter`; config/rallyd.toml's without it).
    #[arg(long, value_parser = filter_kind)]
    filter: Option<FilterKind>,
}

/// `ekf` or `ekf-spin`, as rallyd's config names the filters.
fn filter_kind(name: &str) -> Result<FilterKind, String> {
    toml::Value::String(name.to_owned())
        .try_into()
        .map_err(|_| format!("{name:?} is not a ball filter: ekf or ekf-spin"))
}

impl Args {
    /// "lockstep" or "realtime".
    fn mode(&self) -> &'static str {
        if self.realtime {
            "realtime"
        } else {
            "lockstep"
        }
    }
}

/// The predictions of the first ball, for the figure like the thesis's Fig. 5.4:
/// (time before the true crossing, predicted y, predicted z).
pub type PredictionTrace = Vec<(f64, f64, f64)>;

pub fn run(args: &Args) -> Result<(), Failure> {
    let started = Instant::now();
    let root = repository()?;
    let out = out_folder(&root, &args.out)?;
    // The world file is the sim's and the tracker's to read, but a bad one is refused
    // here, before the prior's fit, not after it by a child.
    if let Some(world) = &args.world {
        rally_program::read_parsed(world, WorldFile::from_toml)
            .map_err(|e| Failure::BadInput(anyhow!("--world {e}")))?;
    }
    let (sim_config, learn_config) = derived::sim_and_learner(args, &root, &out)?;
    let chosen = policy::choose(args.policy.as_deref(), &root, &learn_config, args.quiet)?;
    let message = PolicyMessage::from_policy(&chosen.policy)
        .map_err(|e| Failure::BadInput(anyhow!("the policy does not fit rallyd: {e}")))?;
    let court = scene(&root.join(&sim_config))?.court;

    let mut stack = Stack::start(args, root, &out, &sim_config)?;
    let node = stack.node("rally-demo")?;
    let mut ports = Ports::open(&node)?;
    // rallyd is up when it publishes telemetry; then the policy goes in.
    let first = stack
        .wait_for(Duration::from_secs(20), || ports.telemetry())?
        .ok_or_else(|| Failure::Failed(anyhow!("rallyd sent no telemetry within 20 s")))?;
    let version = push(&node, &message)?;
    if args.online {
        online::start(&mut stack, args, &chosen.policy, &learn_config, &out)?;
    }
    if let Some(target) = args.target {
        set_target(&node, target, "--target")?;
    }
    if !args.json {
        rally_program::outln!("rally demo — {} balls, {} mode", args.throws, args.mode());
        rally_program::outln!(
            "policy: {} → rallyd policy version {version}",
            chosen.source
        );
        rally_program::outln!("output: {}\n", out.display());
    }
    // Let the tracker connect before the first ball.
    std::thread::sleep(Duration::from_millis(300));
    let targets = args.targets.map(|given| {
        given.unwrap_or_else(|| {
            let [x, y] = court.centre();
            [x - 1.0, y - 1.0, x + 1.0, y + 1.0]
        })
    });
    let mut play = Play::new(&mut stack, &node, ports, args, first)?;
    let balls = play.all(args, targets)?;
    let record = play.finish()?;
    // The demo's own node first: the stack removes the domain's shared memory only once
    // none of its nodes lives.
    drop(node);
    drop(stack);

    let summary = Summary::new(args, &balls, &record, chosen.source, &out, started);
    figures::write(&out, &balls, &record.trace, &court)?;
    if args.online {
        online::figure(&out, &summary.learning_curve)?;
    }
    summary.print(args.json)
}

/// The repository the processes run in (they read config/ from it): the one this
/// program was built in (target/release/rally-demo → ../../), or the working folder.
fn repository() -> Result<PathBuf, Failure> {
    let here = std::env::current_exe().map_err(|e| Failure::Failed(e.into()))?;
    Ok(here
        .ancestors()
        .nth(3)
        .filter(|root| root.join("config/wam7.urdf").exists())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".")))
}

/// Where the demo's files go: `out` under the repository unless absolute.
fn out_folder(root: &Path, out: &Path) -> Result<PathBuf, Failure> {
    let out = if out.is_absolute() {
        out.to_path_buf()
    } else {
        root.join(out)
    };
    std::fs::create_dir_all(&out)
        .map_err(|e| Failure::Failed(anyhow!("creating {}: {e}", out.display())))?;
    Ok(out)
}

/// Pushes the demo's policy to rallyd; its version there.
fn push(node: &Node, message: &PolicyMessage) -> Result<u64, Failure> {
    let answer = rally_cli::live::policy::push_from(node, message, 5.0)?;
    if !answer.is_accepted() {
        return Err(Failure::Rejected(anyhow!(
            "rallyd rejected the policy: {}",
            answer.reason()
        )));
    }
    Ok(answer.version)
}

/// The scene config the sim reads (its court is what returns are judged against).
fn scene(path: &std::path::Path) -> Result<SimConfig, Failure> {
    SimConfig::from_toml(&rally_program::config::read(path)?)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", path.display())))
}
