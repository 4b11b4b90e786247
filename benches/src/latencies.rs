//! Latency summaries from hdrhistograms, the same fields in every benchmark's JSON.

use hdrhistogram::Histogram;
use serde::Serialize;

/// The median of `values` (the mean of the middle two for an even count; NaN for none):
/// how every benchmark that runs in rounds reports a percentile over them.
pub fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

/// A histogram of nanoseconds from 1 ns to 10 s at 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds")
}

/// Percentiles of one latency, µs.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Latencies {
    pub samples: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl Latencies {
    pub fn of(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1e3;
        Self {
            samples: h.len(),
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        }
    }

    /// Rounds of one latency together: each percentile the median over rounds, the
    /// samples their sum, the maximum the largest.
    pub fn over_rounds<'a>(rounds: impl IntoIterator<Item = &'a Latencies>) -> Self {
        let rounds: Vec<&Latencies> = rounds.into_iter().collect();
        let median_of = |f: fn(&Latencies) -> f64| median(rounds.iter().map(|l| f(l)).collect());
        Self {
            samples: rounds.iter().map(|l| l.samples).sum(),
            p50_us: median_of(|l| l.p50_us),
            p99_us: median_of(|l| l.p99_us),
            p999_us: median_of(|l| l.p999_us),
            max_us: rounds.iter().map(|l| l.max_us).fold(0.0, f64::max),
        }
    }

    /// One table row: `name | samples | p50 | p99 | p99.9 | max`.
    pub fn row(&self, name: &str) -> String {
        format!(
            "{name:<34} {:>9} {:>9.1} {:>9.1} {:>9.1} {:>10.1}",
            self.samples, self.p50_us, self.p99_us, self.p999_us, self.max_us
        )
    }

    pub fn header() -> String {
        format!(
            "{:<34} {:>9} {:>9} {:>9} {:>9} {:>10}",
            "µs", "samples", "p50", "p99", "p99.9", "max"
        )
    }
}
