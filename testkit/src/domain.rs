//! A test's own iceoryx2 domain and the real processes it runs in it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use rally_ipc::messages::{LaunchRequest, LaunchResponse};
use rally_ipc::{Node, children, open_node_with_prefix, remove_domain, services};

use crate::wait::within;

/// A test's iceoryx2 domain: every process it starts shares the prefix, nothing else
/// sees them, and the domain's last file is removed when it is dropped — declare it
/// before the processes and nodes, so they stop first.
pub struct Domain {
    pub prefix: String,
    /// Processes started so far (each has a log of its own).
    started: AtomicUsize,
}

/// Held by the tests of one binary that time things on the wall clock, so that they do
/// not share the two cores with each other's processes.
static TIMING: Mutex<()> = Mutex::new(());

impl Domain {
    pub fn new(test: &str) -> Self {
        Self {
            prefix: format!("rally_{}_{test}_", std::process::id()),
            started: AtomicUsize::new(0),
        }
    }

    /// The timing lock, whether or not an earlier holder panicked.
    pub fn timing() -> MutexGuard<'static, ()> {
        TIMING
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// A node of the test's own in the domain.
    pub fn node(&self) -> Node {
        open_node_with_prefix("test", Some(&self.prefix)).expect("a node in the test's domain")
    }

    /// rally binary `name` with `args` in this domain, run from the workspace root (it
    /// reads config/ there); its stderr goes to `target/test-logs/<prefix><n>-<name>.log`.
    pub fn command(&self, name: &str, args: &[&str]) -> Command {
        let mut command = children::in_domain(&binary(name), &self.prefix, &workspace_root());
        command.args(args).stderr(self.log(name));
        command
    }

    fn log(&self, name: &str) -> Stdio {
        let folder = workspace_root().join("target/test-logs");
        let n = self.started.fetch_add(1, Ordering::Relaxed);
        let file = std::fs::create_dir_all(&folder).and_then(|()| {
            std::fs::File::create(folder.join(format!("{}{n}-{name}.log", self.prefix)))
        });
        file.map_or_else(|_| Stdio::null(), Stdio::from)
    }

    /// Example `name` of the workspace (examples/), built by `cargo test --workspace`,
    /// with `args` in this domain, started.
    pub fn example(&self, name: &str, args: &[&str]) -> Process {
        let folder = binary("rally").with_file_name("examples");
        self.program(&folder.join(name), name, args)
    }

    /// `program` with `args` in this domain, started; its stderr logged as `name`'s.
    pub fn program(&self, program: &Path, name: &str, args: &[&str]) -> Process {
        let child = children::in_domain(program, &self.prefix, &workspace_root())
            .args(args)
            .stderr(self.log(name))
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", program.display()));
        Process(child)
    }

    /// [`Self::command`] started.
    pub fn start(&self, name: &str, args: &[&str]) -> Process {
        let child = self
            .command(name, args)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Process(child)
    }

    /// Program `name` with `args`, run to its end: its exit code and what it wrote to
    /// stderr. A panic fails the test whatever the code.
    pub fn exit_of(&self, name: &str, args: &[&str]) -> (Option<i32>, String) {
        let output = self
            .command(name, args)
            .stderr(Stdio::piped())
            .output()
            .unwrap_or_else(|e| panic!("running {name}: {e}"));
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(!stderr.contains("panicked"), "{name} panicked: {stderr}");
        (output.status.code(), stderr)
    }

    /// `rally` with `args`, run to its end; stdout and stderr captured.
    pub fn rally(&self, args: &[&str]) -> Output {
        self.command("rally", args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .output()
            .expect("rally runs")
    }

    /// A rallyd config of `keys` (TOML) with the shipped URDF and ProMP named by absolute
    /// path unless `keys` names them, written for this domain; returns its path.
    pub fn rallyd_config(&self, keys: &str) -> String {
        let shipped = workspace_root().join("config");
        let folder = workspace_root().join("target/test-logs");
        let _ = std::fs::create_dir_all(&folder);
        let path = folder.join(format!(
            "{}{}-rallyd.toml",
            self.prefix,
            self.started.fetch_add(1, Ordering::Relaxed)
        ));
        let mut table: toml::Table = toml::from_str(keys).expect("the test's keys are TOML");
        let files = table
            .entry("files")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(files) = files {
            for (key, file) in [("urdf", "wam7.urdf"), ("promp", "promp.json")] {
                files
                    .entry(key)
                    .or_insert_with(|| shipped.join(file).to_string_lossy().into_owned().into());
            }
        }
        let text = toml::to_string(&table).expect("a config serialises");
        std::fs::write(&path, text).expect("the test's rallyd config is written");
        path.to_string_lossy().into_owned()
    }

    /// rally-sim in lockstep.
    pub fn sim(&self) -> Process {
        self.start("rally-sim", &["--lockstep"])
    }

    /// rallyd in lockstep, with more arguments.
    pub fn rallyd(&self, args: &[&str]) -> Process {
        let args: Vec<&str> = ["--lockstep"].iter().chain(args).copied().collect();
        self.start("rallyd", &args)
    }

    /// The sim's tracker feed without dropouts.
    pub fn tracker(&self) -> Process {
        self.start("rally-tracker", &["--source", "sim", "--dropout", "0"])
    }

    /// The simulated stack in lockstep — rally-sim, rallyd, the sim tracker without
    /// dropouts — given half a second to open their ports.
    pub fn stack(&self) -> Stack {
        self.stack_with(&[])
    }

    /// [`Self::stack`] with more arguments for rallyd.
    pub fn stack_with(&self, rallyd: &[&str]) -> Stack {
        let stack = Stack {
            sim: self.sim(),
            rallyd: self.rallyd(rallyd),
            tracker: self.tracker(),
        };
        std::thread::sleep(Duration::from_millis(500));
        stack
    }
}

impl Drop for Domain {
    /// A node of the domain still alive here (a process not stopped, a node leaked) would
    /// leave the domain's shared memory in /dev/shm for good: the test fails for it,
    /// unless it is failing already.
    fn drop(&mut self) {
        if let Err(e) = remove_domain(&self.prefix)
            && !std::thread::panicking()
        {
            panic!("the test's domain stays in /dev/shm: {e}");
        }
    }
}

/// The three processes of a simulated stack; each stops when dropped, in the reverse of
/// the order they started (fields drop in declaration order).
pub struct Stack {
    pub tracker: Process,
    pub rallyd: Process,
    pub sim: Process,
}

/// A child process: SIGTERM when dropped (a clean exit releases its shared memory),
/// SIGKILL 2 s later if it has not gone.
pub struct Process(pub Child);

impl Process {
    pub fn signal(&mut self, signal: i32) {
        children::signal(&mut self.0, signal);
    }

    /// SIGTERM, and how it ended and how long that took.
    pub fn terminate(&mut self) -> (ExitStatus, Duration) {
        let start = Instant::now();
        self.signal(libc::SIGTERM);
        let status = self.0.wait().expect("the process ends");
        (status, start.elapsed())
    }

    /// SIGKILL, reaped.
    pub fn kill(&mut self) {
        self.signal(libc::SIGKILL);
        let _ = self.0.wait();
    }

    /// Its exit status if it has ended within `timeout`.
    pub fn exited_within(&mut self, timeout: Duration) -> Option<ExitStatus> {
        within(timeout, || self.0.try_wait().ok().flatten())
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        children::stop_all([&mut self.0], Duration::from_secs(2));
    }
}

/// rally binary `name`, built beside the running test or benchmark. `cargo build
/// --workspace` builds every program; `cargo test --workspace` builds a package's programs
/// for that package's own integration tests, so every program package keeps at least one
/// (its start-up refusals).
pub fn binary(name: &str) -> PathBuf {
    let here = std::env::current_exe().expect("the running binary's path");
    let mut folder = here.parent().expect("a folder").to_path_buf();
    if folder.ends_with("deps") {
        folder.pop();
    }
    let binary = folder.join(name);
    assert!(
        binary.exists(),
        "{} is missing: build it (`cargo build --release --workspace`), or give its package an integration test so that `cargo test --workspace` builds it",
        binary.display()
    );
    binary
}

/// Runs rally binary `name` with `args` from the repository's root, as a user would, and
/// waits for its output.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(binary(name))
        .current_dir(workspace_root())
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{name} does not run: {e}"))
}

/// Asserts that the program `what` names exited 0 (its stderr the message if not).
pub fn success(what: &str, output: &Output) {
    assert!(
        output.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The repository's root: config/ and the binaries' working folder.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Throws a ball at (y, z) on the hitting plane, drawn from `seed`, through the sim's
/// launch service.
pub fn launch(node: &Node, target: [f64; 2], seed: u64) -> LaunchResponse {
    let client = services::LAUNCH.client(node).expect("a launch client");
    let pending = client
        .send_copy(LaunchRequest {
            target,
            has_target: 1,
            has_seed: 1,
            seed,
            ..LaunchRequest::LAUNCHERS
        })
        .expect("the launch request is sent");
    within(Duration::from_secs(5), || {
        pending.receive().expect("an answer").map(|r| *r)
    })
    .expect("the sim answers the launch")
}
