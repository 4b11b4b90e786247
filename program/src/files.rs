//! Reading a file a user names (a config, a URDF, a policy, a track). It must be a
//! regular file of at most [`MAX_FILE_BYTES`]: a FIFO would block the reader until
//! someone writes to it, `/dev/zero` would fill the memory, and both are refused at
//! once with what the path is instead.

use std::io::{self, Read};
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

/// The largest file rally reads, bytes: far above a policy of thousands of features
/// (a few MB as JSON) or a long recorded track.
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// The text of the regular file at `path`; an error that says what is wrong otherwise.
pub fn read_text(path: &Path) -> io::Result<String> {
    // O_NONBLOCK: opening a FIFO for reading waits for a writer without it.
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)?;
    let meta = file.metadata()?;
    let kind = meta.file_type();
    if !kind.is_file() {
        use std::os::unix::fs::FileTypeExt;
        let what = if kind.is_dir() {
            "a folder"
        } else if kind.is_fifo() {
            "a FIFO"
        } else if kind.is_char_device() || kind.is_block_device() {
            "a device"
        } else if kind.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("it is {what}; rally reads regular files"),
        ));
    }
    let too_big = || {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "it is larger than the {} MiB rally reads",
                MAX_FILE_BYTES >> 20
            ),
        )
    };
    if meta.len() > MAX_FILE_BYTES {
        return Err(too_big());
    }
    let mut text = String::new();
    file.take(MAX_FILE_BYTES + 1).read_to_string(&mut text)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(too_big());
    }
    Ok(text)
}

/// A file a user names, read and parsed by `parse`: the error names the path and says
/// whether reading or parsing failed, and what.
pub fn read_parsed<T, E: std::fmt::Display>(
    path: &Path,
    parse: impl FnOnce(&str) -> Result<T, E>,
) -> Result<T, FileError> {
    let failed = |message: String| FileError {
        path: path.display().to_string(),
        message,
    };
    let text = read_text(path).map_err(|e| failed(format!("reading it: {e}")))?;
    parse(&text).map_err(|e| failed(e.to_string()))
}

/// [`read_parsed`] of the file a user may name; without one, `T`'s default (a setting
/// file left out is the defaults).
pub fn read_parsed_or_default<T: Default, E: std::fmt::Display>(
    path: Option<&Path>,
    parse: impl FnOnce(&str) -> Result<T, E>,
) -> Result<T, FileError> {
    path.map_or_else(|| Ok(T::default()), |path| read_parsed(path, parse))
}

/// A file that could not be read or parsed: its path and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileError {
    pub path: String,
    pub message: String,
}

impl std::fmt::Display for FileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

impl std::error::Error for FileError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_regular_file_is_read() {
        let folder = tempfile::tempdir().unwrap();
        let path = folder.path().join("a.toml");
        std::fs::write(&path, "x = 1\n").unwrap();
        assert_eq!(read_text(&path).unwrap(), "x = 1\n");
    }

    /// `/dev/zero` would be read until memory runs out, a FIFO would block until a
    /// writer came: both are refused at once.
    #[test]
    fn a_device_a_fifo_and_a_folder_are_refused_at_once() {
        let refused = read_text(Path::new("/dev/zero")).unwrap_err();
        assert!(refused.to_string().contains("a device"), "{refused}");
        let folder = tempfile::tempdir().unwrap();
        let fifo = folder.path().join("fifo");
        let name = std::ffi::CString::new(fifo.to_string_lossy().as_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o600) }, 0);
        let started = std::time::Instant::now();
        let refused = read_text(&fifo).unwrap_err();
        assert!(refused.to_string().contains("a FIFO"), "{refused}");
        assert!(started.elapsed() < std::time::Duration::from_secs(5));
        let refused = read_text(folder.path()).unwrap_err();
        assert!(refused.to_string().contains("a folder"), "{refused}");
    }
}
