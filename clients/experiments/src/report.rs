//! One shape for what every experiment shows: its rows as JSON lines (`--json`) or as
//! a table for a reader, and with `--out FOLDER` the files drawn from the same rows —
//! the CSV and the figures. An experiment computes its rows, wraps them in its
//! [`Report`] and hands that to [`publish`]; nothing else prints or writes.

use std::path::Path;

use rally_program::failure::Failure;

use crate::learning::{self, OutputArgs};

/// An experiment's rows, as shown and as written.
pub trait Report {
    /// The rows as JSON lines, one per row (a sweep's in its order).
    fn print_json(&self) -> Result<(), Failure>;
    /// The rows as a table.
    fn print_table(&self);
    /// The CSV and the figures, into `folder`.
    fn write(&self, folder: &Path) -> Result<(), Failure>;
}

/// Shows `report` as `output` asks — JSON lines or the table — and writes its files
/// when `output` names a folder.
pub fn publish(report: &impl Report, output: &OutputArgs) -> Result<(), Failure> {
    if output.json {
        report.print_json()?;
    } else {
        report.print_table();
    }
    if let Some(folder) = learning::out_dir(&output.out)? {
        report.write(folder)?;
    }
    Ok(())
}
