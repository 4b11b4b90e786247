//! A demonstrated joint trajectory, `t,q1..qn` rows, and the checks that refuse bad ones.

use nalgebra::DMatrix;

/// Samples of one demonstration: times (s, strictly increasing) and joint positions,
/// one column per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstration {
    /// Where it came from, for messages.
    pub source: String,
    /// Sample times from the start, s.
    pub times: Vec<f64>,
    /// dof × samples.
    pub positions: DMatrix<f64>,
}

/// Why a demonstration could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemonstrationError {
    /// A line of the file is not a sample.
    #[error("{file}: line {line}: {reason}")]
    Line {
        /// The file.
        file: String,
        /// The line, from 1.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The file as a whole is not a demonstration.
    #[error("{file}: {reason}")]
    File {
        /// The file.
        file: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A demonstration has another number of joints than the first.
    #[error("{file} has {got} joints where {first} has {expected}")]
    JointCount {
        /// The demonstration's file.
        file: String,
        /// Its joints.
        got: usize,
        /// The first demonstration's file.
        first: String,
        /// Its joints.
        expected: usize,
    },
    /// No demonstration was given.
    #[error("no demonstrations")]
    Empty,
}

/// What a demonstration may hold: joint angles (a few turns at most), times (a clock's
/// seconds) at least a µs apart, and a duration from a millisecond to a minute.
const MAX_ANGLE: f64 = 20.0;
const MAX_TIME: f64 = 1e6;
const MIN_STEP: f64 = 1e-6;
const MIN_DURATION: f64 = 1e-3;
const MAX_DURATION: f64 = 60.0;

impl Demonstration {
    /// Parses CSV text with a header `t,q1,...,qn` and one sample per line.
    pub fn parse_csv(text: &str, source: &str) -> Result<Self, DemonstrationError> {
        let file_error = |reason: String| DemonstrationError::File {
            file: source.to_owned(),
            reason,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or_else(|| file_error("is empty".into()))?;
        let columns: Vec<&str> = header.split(',').map(str::trim).collect();
        if columns.first() != Some(&"t") || columns.len() < 2 {
            return Err(line_error(
                source,
                1,
                format!("the header must be `t,q1,...,qn`, got `{header}`"),
            ));
        }
        let dof = columns.len() - 1;
        let mut times: Vec<f64> = Vec::new();
        let mut values = Vec::new();
        for (index, line) in lines {
            let number = index + 1;
            let row = parse_row(line, &columns).map_err(|e| line_error(source, number, e))?;
            if let Some(&last) = times.last() {
                check_step(last, row[0]).map_err(|e| line_error(source, number, e))?;
            }
            times.push(row[0]);
            values.extend_from_slice(&row[1..]);
        }
        if times.len() < 2 {
            return Err(file_error("has fewer than two samples".into()));
        }
        let duration = times[times.len() - 1] - times[0];
        if !(MIN_DURATION..=MAX_DURATION).contains(&duration) {
            return Err(file_error(format!(
                "lasts {duration} s; a demonstration lasts {MIN_DURATION} to {MAX_DURATION} s"
            )));
        }
        let positions = DMatrix::from_column_slice(dof, times.len(), &values);
        Ok(Self {
            source: source.to_owned(),
            times,
            positions,
        })
    }

    /// The demonstration as CSV text, the form `parse_csv` reads.
    pub fn to_csv(&self) -> String {
        let dof = self.dof();
        let mut text = String::from("t");
        for j in 1..=dof {
            text.push_str(&format!(",q{j}"));
        }
        text.push('\n');
        for (k, t) in self.times.iter().enumerate() {
            text.push_str(&format!("{t:.4}"));
            for j in 0..dof {
                text.push_str(&format!(",{:.7}", self.positions[(j, k)]));
            }
            text.push('\n');
        }
        text
    }

    /// Joints of the demonstration.
    pub fn dof(&self) -> usize {
        self.positions.nrows()
    }

    /// Its duration, the last sample's time, s.
    pub fn duration(&self) -> f64 {
        self.times[self.times.len() - 1] - self.times[0]
    }

    /// The phase zₖ = (tₖ − t₀)/duration of every sample.
    pub fn phases(&self) -> impl Iterator<Item = f64> + '_ {
        let (t0, duration) = (self.times[0], self.duration());
        self.times.iter().map(move |t| (t - t0) / duration)
    }
}

/// Refuses a set whose demonstrations differ in joint count (or that is empty).
pub fn check_consistent(demos: &[Demonstration]) -> Result<usize, DemonstrationError> {
    let first = demos.first().ok_or(DemonstrationError::Empty)?;
    for demo in demos {
        if demo.dof() != first.dof() {
            return Err(DemonstrationError::JointCount {
                file: demo.source.clone(),
                got: demo.dof(),
                first: first.source.clone(),
                expected: first.dof(),
            });
        }
    }
    Ok(first.dof())
}

fn line_error(file: &str, line: usize, reason: String) -> DemonstrationError {
    DemonstrationError::Line {
        file: file.to_owned(),
        line,
        reason,
    }
}

/// One sample line: as many finite numbers as `columns`, the time within ±MAX_TIME s
/// and the angles within ±MAX_ANGLE rad.
fn parse_row(line: &str, columns: &[&str]) -> Result<Vec<f64>, String> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.len() != columns.len() {
        return Err(format!(
            "{} values where the header has {}",
            fields.len(),
            columns.len()
        ));
    }
    let mut row = Vec::with_capacity(columns.len());
    for (field, name) in fields.iter().zip(columns) {
        let value: f64 = field
            .parse()
            .map_err(|_| format!("{name} = `{field}` is not a number"))?;
        if !value.is_finite() {
            return Err(format!("{name} = {value} is not finite"));
        }
        let (limit, unit) = if *name == "t" {
            (MAX_TIME, "s")
        } else {
            (MAX_ANGLE, "rad")
        };
        if value.abs() > limit {
            return Err(format!(
                "{name} = {} is beyond ±{limit} {unit}",
                crate::check::number(value)
            ));
        }
        row.push(value);
    }
    Ok(row)
}

/// A sample's time after the previous one's: increasing, by at least MIN_STEP.
fn check_step(last: f64, time: f64) -> Result<(), String> {
    if time <= last {
        return Err(format!("time {time} does not increase (previous {last})"));
    }
    if time - last < MIN_STEP {
        return Err(format!(
            "time {} is less than {} s after the previous {last}",
            crate::check::number(time),
            crate::check::number(MIN_STEP)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_csv() {
        let text = "t,q1,q2\n0,0.1,0.2\n0.002,0.15,0.25\n0.004,0.2,0.3\n";
        let demo = Demonstration::parse_csv(text, "a.csv").unwrap();
        assert_eq!(demo.dof(), 2);
        assert_eq!(demo.positions[(1, 2)], 0.3);
        let again = Demonstration::parse_csv(&demo.to_csv(), "a.csv").unwrap();
        assert_eq!(again.times, demo.times);
    }

    #[test]
    fn bad_rows_name_the_file_and_line() {
        let cases = [
            ("t,q1\n0,1\n0.1,nan\n", "line 3", "not finite"),
            ("t,q1\n0,1\n0.1,x\n", "line 3", "not a number"),
            ("t,q1\n0,1\n0,2\n", "line 3", "does not increase"),
            ("t,q1\n0,1\n0.1,2,3\n", "line 3", "3 values"),
            ("x,q1\n0,1\n", "line 1", "header"),
        ];
        for (text, line, reason) in cases {
            let message = Demonstration::parse_csv(text, "d.csv")
                .unwrap_err()
                .to_string();
            assert!(
                message.contains("d.csv") && message.contains(line) && message.contains(reason),
                "{message}"
            );
        }
    }

    #[test]
    fn mixed_joint_counts_are_refused() {
        let a = Demonstration::parse_csv("t,q1\n0,1\n1,2\n", "a.csv").unwrap();
        let b = Demonstration::parse_csv("t,q1,q2\n0,1,1\n1,2,2\n", "b.csv").unwrap();
        let message = check_consistent(&[a, b]).unwrap_err().to_string();
        assert!(
            message.contains("b.csv") && message.contains("a.csv"),
            "{message}"
        );
    }
}
