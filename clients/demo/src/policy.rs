//! Which policy the demo plays: the one given, or one learned for this very setup and
//! cached, or one learned now (and cached for the next run).

use std::path::{Path, PathBuf};

use rally_core::policy::GaussianPolicy;

use rally_learner::{self as learn, config::LearnConfig};
use rally_program::failure::Failure;

/// The policy and where it came from, for the demo to say.
pub struct Chosen {
    pub policy: GaussianPolicy,
    pub source: String,
}

/// The policy `given`, or the prior's fitted with the learner's config `learn_config`
/// (relative to `root`, or absolute).
pub fn choose(
    given: Option<&Path>,
    root: &Path,
    learn_config: &str,
    quiet: bool,
) -> Result<Chosen, Failure> {
    if let Some(path) = given {
        return Ok(Chosen {
            policy: rally_program::policy_file::read(path)?,
            source: format!("given: {}", path.display()),
        });
    }
    // Its files are relative to its folder, so they resolve from wherever we run.
    let config = LearnConfig::load(Some(&root.join(learn_config)))?;
    let args = learn_args(cache_path(&config)?);
    if let Ok(text) = std::fs::read_to_string(&args.out)
        && let Ok(policy) = GaussianPolicy::from_json(&text)
    {
        return Ok(Chosen {
            policy,
            source: format!("cached: {} (delete it to learn afresh)", args.out.display()),
        });
    }
    rally_program::errln!(
        "rally demo: no policy given and none cached for this setup: fitting the \
         contact-aware prior's strokes on {} features …",
        args.features()
    );
    let args = learn::Args { quiet, ..args };
    let learned = learn::learn(&args, &config)?;
    Ok(Chosen {
        source: format!(
            "learned now in {:.0} s (fast evaluation: {:.1} % hit, {:.1} % returned), cached at {}",
            learned.seconds,
            100.0 * learned.evaluation.hit_rate,
            100.0 * learned.evaluation.return_rate,
            args.out.display()
        ),
        policy: learned.policy,
    })
}

/// The contact-aware prior fitted on the most features rallyd takes (`rally learn --algo
/// model --features 1024`), writing to `out`: on the fast task PPO from it returns as
/// many balls but lands them further from τ_des (docs/learning.md).
fn learn_args(out: PathBuf) -> learn::Args {
    let features = rally_core::hitting::MAX_FEATURES.to_string();
    let mut args = <learn::Args as clap::Parser>::parse_from([
        "rally-learn",
        "--out",
        "-",
        "--algo",
        "model",
        "--features",
        &features,
    ]);
    args.out = out;
    args
}

/// The user's cache (`$XDG_CACHE_HOME/rally` or `~/.cache/rally`, else target/), one
/// file per setup: its name hashes every input the learning reads and the rally binary,
/// so a changed config, ProMP, robot or build learns anew.
fn cache_path(config: &LearnConfig) -> Result<PathBuf, Failure> {
    let dir = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .map(|d| d.join("rally"))
        .unwrap_or_else(|| PathBuf::from("target/rally-cache"));
    let mut key = Fnv::default();
    key.write(
        toml::to_string(config)
            .map_err(|e| Failure::Failed(e.into()))?
            .as_bytes(),
    );
    for file in [&config.files.urdf, &config.files.promp, &config.files.sim] {
        key.write(&std::fs::read(file).unwrap_or_default());
    }
    // And the learner itself: a rebuilt rally may learn differently.
    if let Ok(exe) = std::env::current_exe() {
        key.write(&std::fs::read(exe).unwrap_or_default());
    }
    Ok(dir.join(format!("policy-{:016x}.json", key.0)))
}

/// FNV-1a, 64 bit: a stable hash for cache keys (std's hasher may change between
/// releases, and a cache key needs nothing stronger).
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demo_fits_the_prior_on_the_most_features_rallyd_takes() {
        let args = learn_args(PathBuf::from("p.json"));
        assert_eq!(args.algo, learn::config::AlgorithmName::Model);
        assert_eq!(args.features(), rally_core::hitting::MAX_FEATURES);
        assert_eq!((args.gamma, args.out), (0.0, PathBuf::from("p.json")));
    }
}
