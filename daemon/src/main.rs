//! `rallyd [--config FILE] [--lockstep | --clocked-by-backend] [--record FILE]`: the
//! control daemon; `rallyd --replay FILE` replays a recording.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use rallyd::config::{DEFAULT_FOLDER, RallydConfig};
use rallyd::run::{Options, run};
use rallyd::step::Mode;

#[global_allocator]
static GLOBAL: rallyd::allocator::LoopAllocator = rallyd::allocator::LoopAllocator;

#[derive(Debug, Parser)]
#[command(name = "rallyd", version, about = "rally's control daemon")]
struct Args {
    /// The config (its [files] relative to its folder); the defaults (config/rallyd.toml)
    /// without it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Follow the sim clock: one tick per joint state.
    #[arg(long, conflicts_with = "clocked_by_backend")]
    lockstep: bool,
    /// Let a real-time backend clock the loop, as a robot clocks libfranka's: one tick
    /// per new joint state, with the real-time set-up and watchdog; no timer of its own.
    #[arg(long)]
    clocked_by_backend: bool,
    /// Record every tick's inputs and outputs to this file (JSON lines), for --replay.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Replay a recording through a fresh step, print its episode reports (JSON lines)
    /// and check every command and report against the recorded ones: exit 0 when all
    /// match, 3 at the first that does not. Nothing else runs.
    #[arg(long, conflicts_with_all = ["config", "lockstep", "clocked_by_backend", "record"])]
    replay: Option<PathBuf>,
    /// With --replay: then show the replayed run in Rerun (runs `rally-view --replay FILE
    /// --spawn`, found beside rallyd).
    #[arg(long, requires = "replay")]
    view: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Some(path) = &args.replay {
        let checked = replay(path);
        return if args.view { view(path) } else { checked };
    }
    let config = match &args.config {
        Some(path) => RallydConfig::load(path),
        None => {
            let mut config = RallydConfig::default();
            config.files.resolve(Path::new(DEFAULT_FOLDER));
            Ok(config)
        }
    };
    let config = match config {
        Ok(config) => config,
        Err(e) => {
            rallyd::note!("rallyd: {e}");
            return ExitCode::from(2);
        }
    };
    let mode = if args.lockstep {
        Mode::Lockstep
    } else if args.clocked_by_backend {
        Mode::ClockedByBackend
    } else {
        Mode::RealTime
    };
    let options = Options {
        config,
        mode,
        record: args.record,
        prefix: rally_ipc::prefix_from_env(),
    };
    match run(&options) {
        Ok(summary) => {
            rallyd::note!("rallyd: {summary}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            rallyd::note!("rallyd: {e}");
            ExitCode::from(if e.is_refusal() { 2 } else { 1 })
        }
    }
}

/// Runs rally-view on the recording in rallyd's place.
fn view(path: &Path) -> ExitCode {
    use std::os::unix::process::CommandExt as _;
    let program = std::env::current_exe()
        .map(|exe| exe.with_file_name("rally-view"))
        .unwrap_or_else(|_| PathBuf::from("rally-view"));
    let error = std::process::Command::new(&program)
        .arg("--replay")
        .arg(path)
        .arg("--spawn")
        .exec();
    rallyd::note!("rallyd: starting {}: {error}", program.display());
    ExitCode::from(1)
}

fn replay(path: &Path) -> ExitCode {
    let result = match rallyd::record::replay(path) {
        Ok(result) => result,
        Err(e) => {
            rallyd::note!("rallyd: {e}");
            return ExitCode::from(1);
        }
    };
    for episode in &result.episodes {
        if let Ok(line) = serde_json::to_string(episode) {
            {
                use std::io::Write as _;
                let _ = writeln!(std::io::stdout(), "{line}");
            }
        }
    }
    let gap = result.gap_at.map_or(String::new(), |t| {
        format!(" (stopped at a gap after tick {t})")
    });
    match &result.divergence {
        None => {
            rallyd::note!(
                "rallyd: replayed {} ticks and {} episodes{gap}: every command and report as recorded",
                result.ticks,
                result.episodes.len()
            );
            rallyd::note!("rallyd: the commands: {}", result.motion);
            ExitCode::SUCCESS
        }
        Some(divergence) => {
            rallyd::note!("rallyd: the replay departs from the recording at {divergence}{gap}");
            ExitCode::from(3)
        }
    }
}
