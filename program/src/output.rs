//! Printing that never panics. `println!` and `eprintln!` panic when their stream is
//! closed (a pipe whose reader left, a closed descriptor); rally's output goes through
//! these instead, which drop what cannot be written.

/// A line on stdout, dropped if stdout is gone.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// A line on stderr, dropped if stderr is gone.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// `rows` as a CSV file at `path` (a header from the row type's fields).
pub fn write_csv<R: serde::Serialize>(
    path: &std::path::Path,
    rows: impl IntoIterator<Item = R>,
) -> Result<(), crate::failure::Failure> {
    use crate::failure::Failure;
    use anyhow::Context as _;
    let mut writer = csv::Writer::from_path(path)
        .with_context(|| format!("creating {}", path.display()))
        .map_err(Failure::failed)?;
    for row in rows {
        writer
            .serialize(row)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::failed)?;
    }
    writer.flush().map_err(|e| Failure::Failed(e.into()))?;
    Ok(())
}
