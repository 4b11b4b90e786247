//! Recorded ball tracks as CSV: a header `t,x,y,z`, then one observation per line in
//! seconds and metres, time strictly increasing. A missing frame is simply absent.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use rally_core::tracking::Observation;
use thiserror::Error;

pub const HEADER: [&str; 4] = ["t", "x", "y", "z"];

#[derive(Debug, Error)]
pub enum TrackError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    Malformed {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{path}: the track has no observations")]
    Empty { path: PathBuf },
}

/// Reads a track, refusing the first bad line with its number.
pub fn read_track(path: &Path) -> Result<Vec<Observation>, TrackError> {
    let malformed = |line: u64, message: String| TrackError::Malformed {
        path: path.to_owned(),
        line,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .map_err(|e| match e.into_kind() {
            csv::ErrorKind::Io(source) => TrackError::Io {
                path: path.to_owned(),
                source,
            },
            other => malformed(1, format!("{other:?}")),
        })?;
    let mut records = reader.records();
    let line_of = |record: &csv::StringRecord| record.position().map_or(0, |p| p.line());

    let header = match records.next() {
        None => {
            return Err(TrackError::Empty {
                path: path.to_owned(),
            });
        }
        Some(record) => record.map_err(|e| malformed(1, e.to_string()))?,
    };
    if header.iter().ne(HEADER) {
        let found = header.iter().collect::<Vec<_>>().join(",");
        return Err(malformed(
            line_of(&header),
            format!("expected the header `t,x,y,z`, found `{found}`"),
        ));
    }

    let mut track: Vec<Observation> = Vec::new();
    for record in records {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            malformed(line, e.to_string())
        })?;
        let line = line_of(&record);
        let values = numbers(&record).map_err(|message| malformed(line, message))?;
        let [t, x, y, z] = values;
        if let Some(previous) = track.last()
            && t <= previous.t
        {
            return Err(malformed(
                line,
                format!("t = {t} is not after the previous t = {}", previous.t),
            ));
        }
        track.push(Observation::new(t, Vector3::new(x, y, z)));
    }
    if track.is_empty() {
        return Err(TrackError::Empty {
            path: path.to_owned(),
        });
    }
    Ok(track)
}

/// A record's four cells as finite numbers.
fn numbers(record: &csv::StringRecord) -> Result<[f64; 4], String> {
    if record.len() != HEADER.len() {
        return Err(format!(
            "expected 4 columns (t,x,y,z), found {}",
            record.len()
        ));
    }
    let mut values = [0.0; 4];
    for (value, (cell, column)) in values.iter_mut().zip(record.iter().zip(HEADER)) {
        *value = cell
            .parse::<f64>()
            .map_err(|_| format!("column `{column}`: `{cell}` is not a number"))?;
        if !value.is_finite() {
            return Err(format!("column `{column}`: `{cell}` is not finite"));
        }
    }
    Ok(values)
}
