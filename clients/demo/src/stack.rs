//! The demo's child processes — rally-sim, rally-tracker, rallyd, and the view and the
//! learner when asked for — under one iceoryx2 prefix of their own: started, watched,
//! and stopped however the demo ends (Ctrl-C included).

use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use rally_ipc::{Node, children, open_node_with_prefix, poll, remove_domain};
use rally_program::entry::sibling;
use rally_program::failure::Failure;

use crate::{Args, derived, online};

pub struct Stack {
    pub prefix: String,
    /// The repository the children run in (they read config/ from it).
    pub root: PathBuf,
    /// Where their logs and the demo's files go.
    pub out: PathBuf,
    children: Vec<(&'static str, Child)>,
    /// Set by Ctrl-C: the demo stops, and dropping the stack stops every child.
    interrupted: Arc<AtomicBool>,
}

impl Stack {
    /// The stack `args` asks for: the view first when asked (so that it sees the first
    /// state and ball), then rally-sim, rallyd and rally-tracker, in the world of
    /// `--world` if given, the sim on `sim_config`.
    pub fn start(
        args: &Args,
        root: PathBuf,
        out: &Path,
        sim_config: &str,
    ) -> Result<Self, Failure> {
        let mut stack = Self::new(root, out);
        let mode = format!("--{}", args.mode());
        let mut daemon_config = args.ball.config_file("rallyd.toml");
        if args.online && args.learner.explores() {
            daemon_config = online::exploring_config(&stack.root, &daemon_config, out)?;
        }
        if let Some(filter) = args.filter {
            let filter = toml::Value::try_from(filter).map_err(|e| Failure::Failed(e.into()))?;
            let keys = [("estimator", "filter", filter)];
            daemon_config = derived::write(
                &stack.root,
                &daemon_config,
                out,
                "rallyd-filter.toml",
                &keys,
            )?;
        }
        if args.view {
            let rrd = out.join("demo.rrd").to_string_lossy().into_owned();
            stack.run("rally-view", &["--save", &rrd, "--sim-config", sim_config])?;
            std::thread::sleep(Duration::from_millis(200));
        }
        let world = args
            .world
            .as_ref()
            .map(|w| w.to_string_lossy().into_owned());
        let world: Vec<&str> = world.iter().flat_map(|w| ["--world", w.as_str()]).collect();
        stack.run(
            "rally-sim",
            &[&[mode.as_str(), "--config", sim_config][..], &world].concat(),
        )?;
        let record = args
            .record
            .as_ref()
            .map(|p| p.to_string_lossy().into_owned());
        let mut daemon = vec!["--config", &daemon_config];
        daemon.extend(["--lockstep"].iter().filter(|_| !args.realtime));
        daemon.extend(record.iter().flat_map(|path| ["--record", path.as_str()]));
        stack.run("rallyd", &daemon)?;
        let seed = args.seed.to_string();
        stack.run(
            "rally-tracker",
            &[&["--source", "sim", "--seed", &seed][..], &world].concat(),
        )?;
        Ok(stack)
    }

    fn new(root: PathBuf, out: &Path) -> Self {
        let interrupted = Arc::new(AtomicBool::new(false));
        let flag = interrupted.clone();
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
        Self {
            prefix: format!("rally_demo_{}_", std::process::id()),
            root,
            out: out.to_path_buf(),
            children: Vec::new(),
            interrupted,
        }
    }

    /// The sibling program `name` as a child in the stack's domain, run in the
    /// repository, its stderr to `<name>.log` in the output folder.
    pub fn run(&mut self, name: &'static str, arguments: &[&str]) -> Result<(), Failure> {
        let program = sibling(name)?;
        let log = self.out.join(format!("{name}.log"));
        let stderr = std::fs::File::create(&log)
            .map_err(|e| Failure::Failed(anyhow!("creating {}: {e}", log.display())))?;
        let child = children::in_domain(&program, &self.prefix, &self.root)
            .args(arguments)
            .stderr(stderr)
            .spawn()
            .map_err(|e| Failure::Failed(anyhow!("starting {}: {e}", program.display())))?;
        self.children.push((name, child));
        Ok(())
    }

    /// A node of this process in the stack's domain.
    pub fn node(&self, name: &str) -> Result<Node, Failure> {
        Ok(open_node_with_prefix(name, Some(&self.prefix))?)
    }

    /// Polls `f` until it yields or `within` passes, failing early when a child dies or
    /// the user interrupts.
    pub fn wait_for<T>(
        &mut self,
        within: Duration,
        mut f: impl FnMut() -> Result<Option<T>, Failure>,
    ) -> Result<Option<T>, Failure> {
        let until = Instant::now() + within;
        while Instant::now() < until {
            self.check()?;
            if let Some(v) = poll(Duration::from_millis(20), &mut f)? {
                return Ok(Some(v));
            }
        }
        Ok(None)
    }

    /// An error naming the first child that has exited, if one has, or the user's
    /// interrupt.
    pub fn check(&mut self) -> Result<(), Failure> {
        if self.interrupted.load(Ordering::SeqCst) {
            return Err(Failure::Failed(anyhow!(
                "interrupted: every process stopped"
            )));
        }
        for (name, child) in &mut self.children {
            if let Ok(Some(status)) = child.try_wait() {
                return Err(Failure::Failed(anyhow!(
                    "{name} exited ({status}) in the middle of the demo; its log is in the output folder"
                )));
            }
        }
        Ok(())
    }
}

impl Drop for Stack {
    /// Every child stopped together, with 3 s to finish (rallyd retracts the arm); then
    /// the domain's shared memory is removed.
    fn drop(&mut self) {
        children::stop_all(
            self.children.iter_mut().map(|(_, child)| child),
            Duration::from_secs(3),
        );
        if let Err(e) = remove_domain(&self.prefix) {
            rally_program::errln!("rally demo: {e} (its file stays in /dev/shm)");
        }
    }
}
