//! A sweep split over machines: `--shard I/N` runs every N-th of an experiment's
//! (parameter, seed) runs — or (learner, seed), or (noise, γ, seed) — from the I-th, each exactly as the whole sweep runs it (a run
//! depends only on its own spec), and `rally exp merge` joins the shards' JSON lines back
//! into what the whole sweep prints.

use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Context, anyhow};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::learning::{self, RunOutcome, RunSpec};
use rally_program::failure::Failure;

/// Shard `index` (from 0) of `count`: the runs k with k mod count = index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Shard {
    /// The items of this shard, in their order.
    pub fn select<T>(&self, items: Vec<T>) -> Vec<T> {
        items
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % self.count == self.index)
            .map(|(_, item)| item)
            .collect()
    }
}

impl FromStr for Shard {
    type Err = String;

    /// "I/N" with 1 ≤ I ≤ N, as a user counts shards (docs/sweeps.md turns Slurm's and Kubernetes'
    /// array indices into them).
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let wanted = || format!("want I/N with 1 ≤ I ≤ N, e.g. 2/4: got '{text}'");
        let (i, n) = text.split_once('/').ok_or_else(wanted)?;
        let (i, n): (usize, usize) = (
            i.trim().parse().map_err(|_| wanted())?,
            n.trim().parse().map_err(|_| wanted())?,
        );
        if i == 0 || i > n {
            return Err(wanted());
        }
        Ok(Self {
            index: i - 1,
            count: n,
        })
    }
}

// The option of an experiment that shards (a plain comment: clap would take a doc
// comment for the help of every experiment it is flattened into).
#[derive(Debug, Default, clap::Args)]
pub struct ShardArgs {
    /// Run only shard I of N of the sweep's (parameter, seed) runs; its JSON lines are
    /// the whole sweep's lines for those runs, and `rally exp merge` joins the shards'.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
}

/// Where an experiment's runs come from.
pub enum Source<'a> {
    /// Run them here: all of them, or one shard's.
    Run(Option<Shard>),
    /// Read them from these shards' `--json` output.
    Merge(&'a [PathBuf]),
}

/// An experiment's runs and what they came to.
pub struct Gathered<R, O = Vec<RunOutcome>> {
    /// One row per run, in the sweep's order (a shard's: its own runs).
    pub rows: Vec<R>,
    /// What the runs learnt here left besides their rows; None when merged (the
    /// learning curves stay in each shard's own `--out` folder).
    pub outcomes: Option<O>,
    /// The shards' JSON lines as read, when merged.
    lines: Option<Vec<String>>,
}

impl<R: Serialize, O> Gathered<R, O> {
    /// One JSON line per run on stdout: the rows', or when merged the shards' own lines,
    /// so that the merged output is theirs digit for digit.
    pub fn print_json(&self) -> Result<(), Failure> {
        match &self.lines {
            Some(lines) => {
                lines
                    .iter()
                    .for_each(|line| rally_program::outln!("{line}"));
                Ok(())
            }
            None => learning::print_json_lines(&self.rows),
        }
    }
}

/// The runs of the sweep `specs` from `source`: `learn` runs the specs given it (all, or
/// a shard's) and makes a row of each; merging reads the rows from the shards' lines,
/// each run known by `swept(spec)` and its seed as `key_of(row)` names it.
pub fn gather<R: DeserializeOwned>(
    source: &Source,
    specs: Vec<RunSpec>,
    swept: impl Fn(&RunSpec) -> f64,
    key_of: impl Fn(&R) -> RunKey,
    learn: impl FnOnce(&[RunSpec]) -> Result<(Vec<R>, Vec<RunOutcome>), Failure>,
) -> Result<Gathered<R>, Failure> {
    gather_by(source, specs, |s| key(swept(s), s.seed), key_of, learn)
}

/// [`gather`] for any sweep: its runs `specs`, each known by `id_of_spec` as its row
/// is by `id_of_row` (the two must agree).
pub fn gather_by<S, R: DeserializeOwned, K: PartialEq + Display, O>(
    source: &Source,
    specs: Vec<S>,
    id_of_spec: impl Fn(&S) -> K,
    id_of_row: impl Fn(&R) -> K,
    learn: impl FnOnce(&[S]) -> Result<(Vec<R>, O), Failure>,
) -> Result<Gathered<R, O>, Failure> {
    match source {
        Source::Run(shard) => {
            let specs = match shard {
                Some(shard) => shard.select(specs),
                None => specs,
            };
            let (rows, outcomes) = learn(&specs)?;
            Ok(Gathered {
                rows,
                outcomes: Some(outcomes),
                lines: None,
            })
        }
        Source::Merge(files) => {
            let wanted: Vec<K> = specs.iter().map(id_of_spec).collect();
            let (lines, rows) = assemble(files, &wanted, id_of_row)?.into_iter().unzip();
            Ok(Gathered {
                rows,
                outcomes: None,
                lines: Some(lines),
            })
        }
    }
}

/// A run's identity in a sweep of one parameter: the parameter (by its bits, as the
/// runs' own values are compared) and the seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunKey {
    parameter: u64,
    seed: u64,
}

impl Display for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parameter = f64::from_bits(self.parameter);
        write!(f, "parameter {parameter}, seed {}", self.seed)
    }
}

pub fn key(parameter: f64, seed: u64) -> RunKey {
    RunKey {
        parameter: parameter.to_bits(),
        seed,
    }
}

/// The shards' JSON lines of every run in `wanted` (the whole sweep's runs, in its
/// order), each as read and parsed, in that order. Refuses a run no shard has, a run two
/// shards have, and a line that is no run of this sweep.
fn assemble<R: DeserializeOwned, K: PartialEq + Display>(
    files: &[PathBuf],
    wanted: &[K],
    id_of: impl Fn(&R) -> K,
) -> Result<Vec<(String, R)>, Failure> {
    let mut found: Vec<Option<(String, R)>> = wanted.iter().map(|_| None).collect();
    for file in files {
        for (number, line) in lines(file)?.into_iter().enumerate() {
            let at = || format!("{} line {}", file.display(), number + 1);
            let row: R = serde_json::from_str(&line)
                .with_context(|| format!("{}: not a JSON line of this experiment", at()))
                .map_err(Failure::BadInput)?;
            let id = id_of(&row);
            let slot = wanted
                .iter()
                .position(|k| *k == id)
                .ok_or_else(|| {
                    anyhow!(
                        "{}: the run with {id} is not one of this sweep's (were the shards run \
                         with other options?)",
                        at(),
                    )
                })
                .map_err(Failure::BadInput)?;
            if found[slot].is_some() {
                return Err(Failure::BadInput(anyhow!(
                    "{}: the run with {id} is in the shards' output twice",
                    at(),
                )));
            }
            found[slot] = Some((line, row));
        }
    }
    found
        .into_iter()
        .zip(wanted)
        .map(|(run, id)| {
            run.ok_or_else(|| {
                Failure::BadInput(anyhow!(
                    "no shard has the run with {id}: give every shard's output"
                ))
            })
        })
        .collect()
}

/// The non-empty lines of `file`.
fn lines(file: &Path) -> Result<Vec<String>, Failure> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("reading the shard output {}", file.display()))
        .map_err(Failure::BadInput)?;
    Ok(text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_owned)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_runs_in_their_order() {
        let runs: Vec<usize> = (0..10).collect();
        let mut all: Vec<usize> = (1..=4)
            .flat_map(|i| {
                format!("{i}/4")
                    .parse::<Shard>()
                    .unwrap()
                    .select(runs.clone())
            })
            .collect();
        assert_eq!(
            "2/4".parse::<Shard>().unwrap().select(runs.clone()),
            [1, 5, 9]
        );
        all.sort();
        assert_eq!(all, runs);
    }

    #[test]
    fn bad_shards_say_what_is_wanted() {
        for bad in ["0/4", "5/4", "1", "a/b", "1/0", "-1/4"] {
            let err = bad.parse::<Shard>().unwrap_err();
            assert!(err.contains("I/N") && err.contains(bad), "{bad}: {err}");
        }
    }
}
