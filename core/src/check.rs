//! One way to check what a user or another process hands rally — configuration files,
//! policies, models, demonstrations: every number finite and in its physical range,
//! every range ordered, every dimension the one that uses it expects. A refusal names
//! the key (or field), the value, and what would be accepted:
//! `control.period = 1e-12: must be in [0.0005, 0.1] s`.
//!
//! Types that can be checked implement [`Validate`]; [`from_toml`] parses a TOML text
//! and checks it in one go, with the line of a syntax error.

use std::fmt::Display;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A value refused: which, what it was, what would be accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {expected}")]
pub struct Invalid {
    /// The key, with its section (`task.horizon`, `arm.stiffness[2]`).
    pub key: String,
    /// The value given, as written back.
    pub value: String,
    /// What it must be instead.
    pub expected: String,
}

impl Invalid {
    /// `key` = `value` is wrong: it must be `expected`.
    pub fn new(key: impl Into<String>, value: impl Display, expected: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }

    /// The same refusal with its key inside `section` (`section.key`).
    pub fn within(mut self, section: &str) -> Self {
        self.key = format!("{section}.{}", self.key);
        self
    }
}

/// The result of a [`Validate::validate`]: the first wrong value, named.
pub type Checked = Result<(), Invalid>;

/// A type whose values can be wrong in ways its type does not say.
pub trait Validate {
    /// The first value that is wrong, named by its key.
    fn validate(&self) -> Checked;
}

/// A configuration text that did not make a valid value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML.
    #[error("line {line}: {message}")]
    Syntax {
        /// The line of the text the parser stopped at.
        line: usize,
        /// What the parser said.
        message: String,
    },
    /// TOML, but a value is wrong.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// Refused by the type's own check, which says why.
    #[error("{0}")]
    Refused(String),
}

/// Parses `text` as TOML into `T` (unknown keys refused where `T` says
/// `deny_unknown_fields`) and checks it.
pub fn from_toml<T: DeserializeOwned + Validate>(text: &str) -> Result<T, ConfigError> {
    let value: T = toml::from_str(text).map_err(syntax(text))?;
    value.validate()?;
    Ok(value)
}

/// A TOML syntax error in `text`, with its line.
fn syntax(text: &str) -> impl Fn(toml::de::Error) -> ConfigError + '_ {
    move |e| ConfigError::Syntax {
        line: e.span().map_or(0, |span| {
            text[..span.start.min(text.len())].lines().count().max(1)
        }),
        message: e.message().to_owned(),
    }
}

/// A config file that could not be used: unreadable, or not a valid config.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why not.
        source: std::io::Error,
    },
    /// The file's text is not a valid config.
    #[error("{}: {source}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong in it.
        source: ConfigError,
    },
}

/// The config `parse` makes of the file at `path`, whose reading gave `text` (the
/// caller reads: this crate does no I/O); either error names the file.
pub fn config_file<T>(
    path: &Path,
    text: std::io::Result<String>,
    parse: impl FnOnce(&str) -> Result<T, ConfigError>,
) -> Result<T, LoadError> {
    let text = text.map_err(|source| LoadError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse(&text).map_err(|source| LoadError::Config {
        path: path.to_owned(),
        source,
    })
}

/// Makes `path`, if relative, relative to `folder` (a config file's) instead of the
/// working folder.
pub fn relative_to(folder: &Path, path: &mut PathBuf) {
    if path.is_relative() {
        *path = folder.join(&*path);
    }
}

/// Parses `text` as TOML laid over `defaults`, key by key (a file names only what it
/// changes, a section only some of its keys), refuses unknown keys where `T` says
/// `deny_unknown_fields`, and checks the result.
pub fn from_toml_over<T>(text: &str, defaults: &T) -> Result<T, ConfigError>
where
    T: DeserializeOwned + serde::Serialize + Validate,
{
    let top: toml::Table = toml::from_str(text).map_err(syntax(text))?;
    let mut base = toml::Table::try_from(defaults)
        .map_err(|e| ConfigError::Refused(format!("the defaults do not serialise: {e}")))?;
    overlay(&mut base, top);
    // A key the type does not know (the text's: the defaults know theirs).
    let value: T = base
        .try_into()
        .map_err(|e: toml::de::Error| ConfigError::Refused(e.message().to_owned()))?;
    value.validate()?;
    Ok(value)
}

/// Lays `top` over `base`, key by key, recursing into tables.
pub fn overlay(base: &mut toml::Table, top: toml::Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(top_inner)) => {
                overlay(inner, top_inner)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// A number as a message shows it: plainly, or with an exponent when it is very large or
/// very small (1e308, not three hundred digits).
pub fn number(value: f64) -> String {
    let magnitude = value.abs();
    if value != 0.0 && value.is_finite() && !(1e-4..1e6).contains(&magnitude) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// `Ok` when `holds`, else the refusal `refuse` makes (its message formatted only then).
fn require(holds: bool, refuse: impl FnOnce() -> Invalid) -> Checked {
    if holds { Ok(()) } else { Err(refuse()) }
}

/// `value` is a number (not NaN, not infinite).
pub fn finite(key: &str, value: f64) -> Checked {
    require(value.is_finite(), || {
        Invalid::new(key, number(value), "must be a finite number")
    })
}

/// Every value of `values` is finite.
pub fn all_finite(key: &str, values: &[f64]) -> Checked {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        // The key names the element only when it is refused.
        Some(i) => finite(&format!("{key}[{i}]"), values[i]),
    }
}

/// `value` lies in `range` (`unit` names its unit in the message).
pub fn within(key: &str, value: f64, range: RangeInclusive<f64>, unit: &str) -> Checked {
    require(value.is_finite() && range.contains(&value), || {
        let (lo, hi) = (number(*range.start()), number(*range.end()));
        let expected = format!("must be in [{lo}, {hi}]{}", with_space(unit));
        Invalid::new(key, number(value), expected)
    })
}

/// Every value of `values` lies in `range`.
pub fn all_within(key: &str, values: &[f64], range: RangeInclusive<f64>, unit: &str) -> Checked {
    match values
        .iter()
        .position(|v| !(v.is_finite() && range.contains(v)))
    {
        None => Ok(()),
        Some(i) => within(&format!("{key}[{i}]"), values[i], range, unit),
    }
}

/// `value` is finite and above zero, at most `max`.
pub fn positive(key: &str, value: f64, max: f64, unit: &str) -> Checked {
    require(value.is_finite() && value > 0.0 && value <= max, || {
        let expected = format!(
            "must be above 0 and at most {}{}",
            number(max),
            with_space(unit)
        );
        Invalid::new(key, number(value), expected)
    })
}

/// `range` is [min, max] with both finite, min ≤ max, both inside `bounds`.
pub fn ordered(key: &str, range: [f64; 2], bounds: RangeInclusive<f64>, unit: &str) -> Checked {
    let [lo, hi] = range;
    let inside = |x: f64| x.is_finite() && bounds.contains(&x);
    require(inside(lo) && inside(hi) && lo <= hi, || {
        let (min, max) = (number(*bounds.start()), number(*bounds.end()));
        Invalid::new(
            key,
            format!("[{}, {}]", number(lo), number(hi)),
            format!(
                "must be [min, max] with min ≤ max, both in [{min}, {max}]{}",
                with_space(unit)
            ),
        )
    })
}

/// `got` items where `want` are needed.
pub fn count(key: &str, got: usize, want: usize, what: &str) -> Checked {
    require(got == want, || {
        Invalid::new(
            key,
            format!("{got} {what}"),
            format!("must have {want} {what}"),
        )
    })
}

fn with_space(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_name_the_key_the_value_and_what_would_do() {
        let e = within("control.period", 1e-12, 0.0005..=0.1, "s").unwrap_err();
        assert_eq!(
            e.to_string(),
            "control.period = 1e-12: must be in [0.0005, 0.1] s"
        );
        assert_eq!(number(1e308), "1e308");
        assert_eq!(number(0.002), "0.002");
        let e = ordered("hitting.horizon", [0.6, f64::INFINITY], 0.05..=5.0, "s").unwrap_err();
        assert!(
            e.to_string().starts_with("hitting.horizon = [0.6, inf]"),
            "{e}"
        );
        let e = all_finite("mount", &[0.0, f64::NAN, 1.0]).unwrap_err();
        assert_eq!(e.key, "mount[1]");
        assert!(ordered("r", [0.7, 0.6], 0.0..=1.0, "").is_err());
        assert!(positive("p", 0.0, 1.0, "").is_err() && positive("p", 1.0, 1.0, "").is_ok());
        assert_eq!(
            count("rest", 6, 7, "angles").unwrap_err().to_string(),
            "rest = 6 angles: must have 7 angles"
        );
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Tiny {
        period: f64,
    }

    impl Validate for Tiny {
        fn validate(&self) -> Checked {
            within("period", self.period, 0.0005..=0.1, "s")
        }
    }

    #[test]
    fn toml_syntax_errors_give_the_line_and_values_are_checked() {
        let e = from_toml::<Tiny>("\n\nperiod = = 2\n").unwrap_err();
        assert!(matches!(e, ConfigError::Syntax { line: 3, .. }), "{e}");
        let e = from_toml::<Tiny>("periodd = 0.002\n").unwrap_err();
        assert!(e.to_string().contains("periodd"), "{e}");
        let e = from_toml::<Tiny>("period = 5.0\n").unwrap_err();
        assert!(matches!(e, ConfigError::Invalid(_)), "{e}");
        assert_eq!(from_toml::<Tiny>("period = 0.002\n").unwrap().period, 0.002);
    }
}
