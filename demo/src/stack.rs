//! The demo's child processes — rally-sim, rally-tracker, rallyd — under one iceoryx2
//! prefix of their own: started, watched, and stopped however the demo ends.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use rally_ipc::{PREFIX_VARIABLE, remove_domain};

use rally_cli::failure::Failure;

pub struct Stack {
    pub prefix: String,
    /// The repository the children run in (they read config/ from it).
    pub root: PathBuf,
    children: Vec<(&'static str, Child)>,
}

impl Stack {
    pub fn new(root: PathBuf) -> Self {
        Self {
            prefix: format!("rally_demo_{}_", std::process::id()),
            root,
            children: Vec::new(),
        }
    }

    /// Starts `program` (a path) as the child `name`, its stderr to `log`.
    pub fn spawn(
        &mut self,
        name: &'static str,
        program: &Path,
        arguments: &[&str],
        log: &Path,
    ) -> Result<(), Failure> {
        let stderr = std::fs::File::create(log)
            .map_err(|e| Failure::Failed(anyhow!("creating {}: {e}", log.display())))?;
        let child = Command::new(program)
            .args(arguments)
            .current_dir(&self.root)
            .env(PREFIX_VARIABLE, &self.prefix)
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .map_err(|e| Failure::Failed(anyhow!("starting {}: {e}", program.display())))?;
        self.children.push((name, child));
        Ok(())
    }

    /// An error naming the first child that has exited, if one has.
    pub fn check(&mut self) -> Result<(), Failure> {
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
    /// SIGTERM to every child, a second to finish (rallyd retracts the arm), then SIGKILL;
    /// then the domain's shared memory is removed.
    fn drop(&mut self) {
        for (_, child) in &mut self.children {
            // SAFETY: kill(2) on a child's pid; it has not been reaped yet.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        }
        let until = Instant::now() + Duration::from_secs(3);
        for (_, child) in &mut self.children {
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10));
            }
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
        let _ = remove_domain(&self.prefix);
    }
}
