//! One rallyd per arm. A second controller commanding the same arm is the most
//! dangerous fault a daemon can have, so a rallyd takes an exclusive lock on its domain
//! before it opens a port, and a second one refuses to start, naming the first's pid.
//! The lock is flock(2)'s: the kernel releases it when its holder dies, however it
//! dies, so a lock left by a killed rallyd never blocks a restart. (iceoryx2 refuses a
//! second publisher of joint commands too; this says who holds the arm.)
//!
//! The lock cannot be turned against its owner: it lives in a folder only the owner
//! can write — `$RUNTIME_DIRECTORY` (systemd's `RuntimeDirectory=`), else
//! `$XDG_RUNTIME_DIR/rally`, else `/run/rally` for root, else `$TMPDIR/rally-<uid>` —
//! made with mode 0700 and refused unless it is a real folder of the owner's that no one
//! else can write; the file is opened without following a symbolic link and refused
//! unless it is a regular file of the owner's with one name. Nothing outside the lock
//! file is ever written.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "another rallyd (pid {pid}) already controls the arm of this domain ({}); stop it first",
        path.display()
    )]
    Held { pid: String, path: PathBuf },
    #[error("the lock {}: {why}; refusing to use it", path.display())]
    Unsafe { path: PathBuf, why: String },
    #[error("the lock file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Held for as long as rallyd runs.
pub struct ArmLock {
    _file: File,
}

/// The folder the locks live in, for a process of user `uid`.
pub fn folder(uid: u32) -> PathBuf {
    let from = |variable: &str| {
        std::env::var_os(variable)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    if let Some(runtime) = from("RUNTIME_DIRECTORY") {
        // systemd may list several, separated by colons: the first is rallyd's.
        let first = runtime
            .to_string_lossy()
            .split(':')
            .next()
            .map(PathBuf::from);
        if let Some(first) = first {
            return first;
        }
    }
    if let Some(xdg) = from("XDG_RUNTIME_DIR") {
        return xdg.join("rally");
    }
    if uid == 0 {
        return PathBuf::from("/run/rally");
    }
    std::env::temp_dir().join(format!("rally-{uid}"))
}

/// The lock file of the domain `prefix` (iceoryx2's default domain when None).
pub fn path(prefix: Option<&str>) -> PathBuf {
    folder(effective_uid()).join(format!("{}rallyd.lock", prefix.unwrap_or("iox2_")))
}

fn effective_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

impl ArmLock {
    pub fn acquire(prefix: Option<&str>) -> Result<Self, LockError> {
        let path = path(prefix);
        let uid = effective_uid();
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        if let Some(folder) = path.parent() {
            own_folder(folder, uid)?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC | libc::O_NONBLOCK)
            .open(&path)
            .map_err(|source| {
                if source.raw_os_error() == Some(libc::ELOOP) {
                    LockError::Unsafe {
                        path: path.clone(),
                        why: "it is a symbolic link".into(),
                    }
                } else {
                    io(source)
                }
            })?;
        let meta = file.metadata().map_err(io)?;
        let why = if !meta.file_type().is_file() {
            Some("it is not a regular file".to_owned())
        } else if meta.uid() != uid {
            Some(format!("it belongs to uid {}, not {uid}", meta.uid()))
        } else if meta.nlink() != 1 {
            Some(format!("it has {} names (a hard link)", meta.nlink()))
        } else {
            None
        };
        if let Some(why) = why {
            return Err(LockError::Unsafe { path, why });
        }
        // SAFETY: flock on a file descriptor we own, open for the whole call.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let mut pid = String::new();
            let _ = Read::by_ref(&mut file).take(32).read_to_string(&mut pid);
            return Err(LockError::Held {
                pid: pid.trim().to_owned(),
                path,
            });
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(Self { _file: file })
    }
}

/// Makes `folder` (mode 0700) if it does not exist, and checks that it is a real folder
/// (not a link) that belongs to `uid` and that no one else may write.
fn own_folder(folder: &Path, uid: u32) -> Result<(), LockError> {
    let unsafe_folder = |why: String| LockError::Unsafe {
        path: folder.to_owned(),
        why,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(folder) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(source) => {
            return Err(LockError::Io {
                path: folder.to_owned(),
                source,
            });
        }
    }
    let meta = std::fs::symlink_metadata(folder).map_err(|source| LockError::Io {
        path: folder.to_owned(),
        source,
    })?;
    if meta.file_type().is_symlink() {
        return Err(unsafe_folder("the folder is a symbolic link".into()));
    }
    if !meta.is_dir() {
        return Err(unsafe_folder("it is not a folder".into()));
    }
    if meta.uid() != uid {
        return Err(unsafe_folder(format!(
            "the folder belongs to uid {}, not {uid} (another user made it first)",
            meta.uid()
        )));
    }
    if meta.mode() & 0o022 != 0 {
        return Err(unsafe_folder(format!(
            "others may write in the folder (mode {:o})",
            meta.mode() & 0o777
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_domain_is_refused_with_the_first_holders_pid() {
        let prefix = format!("rally_lock_test_{}_", std::process::id());
        let first = ArmLock::acquire(Some(&prefix)).unwrap();
        // flock locks belong to the open file: a second open in this process conflicts
        // as a second process would.
        let second = ArmLock::acquire(Some(&prefix));
        match second {
            Err(LockError::Held { pid, .. }) => assert_eq!(pid, std::process::id().to_string()),
            other => panic!("{other:?}", other = other.map(|_| ())),
        }
        drop(first);
        assert!(
            ArmLock::acquire(Some(&prefix)).is_ok(),
            "released when its holder lets go"
        );
        let _ = std::fs::remove_file(path(Some(&prefix)));
    }

    /// A symbolic link planted at the lock's path is refused, and its target is left
    /// as it was.
    #[test]
    fn a_planted_symbolic_link_is_refused_and_its_target_untouched() {
        let prefix = format!("rally_lock_link_{}_", std::process::id());
        let lock = path(Some(&prefix));
        let folder = lock.parent().unwrap().to_owned();
        std::fs::DirBuilder::new()
            .mode(0o700)
            .recursive(true)
            .create(&folder)
            .unwrap();
        let target = folder.join(format!("{prefix}victim"));
        std::fs::write(&target, "precious").unwrap();
        let _ = std::fs::remove_file(&lock);
        std::os::unix::fs::symlink(&target, &lock).unwrap();
        let refused = ArmLock::acquire(Some(&prefix)).map(|_| ()).unwrap_err();
        assert!(
            matches!(&refused, LockError::Unsafe { why, .. } if why.contains("symbolic link")),
            "{refused}"
        );
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "precious");
        let _ = std::fs::remove_file(&lock);
        let _ = std::fs::remove_file(&target);
    }

    #[test]
    fn a_folder_others_may_write_is_refused() {
        let folder = std::env::temp_dir().join(format!("rally_lock_open_{}", std::process::id()));
        std::fs::create_dir_all(&folder).unwrap();
        std::fs::set_permissions(&folder, std::os::unix::fs::PermissionsExt::from_mode(0o777))
            .unwrap();
        let refused = own_folder(&folder, effective_uid()).unwrap_err();
        assert!(
            refused.to_string().contains("others may write"),
            "{refused}"
        );
        let _ = std::fs::remove_dir(&folder);
    }
}
