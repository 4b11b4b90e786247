//! One shape for what every experiment shows: its rows as JSON lines (`--json`) or as
//! a table for a reader, and with `--out FOLDER` the files drawn from the same rows —
//! the CSV and the figures. An experiment computes its rows and hands the three ways
//! of showing them to [`publish`]; nothing else prints or writes.

use std::path::Path;

use rally_program::failure::Failure;

use crate::learning::{self, OutputArgs};

/// Shows an experiment's rows as `output` asks — `json` (its JSON lines, a sweep's in
/// its order) or `table` — and, when `output` names a folder, writes its `files` (the
/// CSV and the figures) into it.
pub fn publish(
    output: &OutputArgs,
    json: impl FnOnce() -> Result<(), Failure>,
    table: impl FnOnce(),
    files: impl FnOnce(&Path) -> Result<(), Failure>,
) -> Result<(), Failure> {
    if output.json {
        json()?;
    } else {
        table();
    }
    match learning::out_dir(&output.out)? {
        Some(folder) => files(folder),
        None => Ok(()),
    }
}
