//! CPU time the hypervisor took from this VM during a measurement (the `steal` column of
//! /proc/stat): on a shared VM it, not rally, sets the latency tails, so every timing
//! benchmark reports it beside its figures.

/// The machine's cumulative CPU time at one moment, in clock ticks.
#[derive(Clone, Copy, Debug)]
pub struct CpuTimes {
    steal: u64,
    total: u64,
}

impl CpuTimes {
    /// Now; zeros where /proc/stat cannot be read (not Linux).
    pub fn now() -> Self {
        let line = std::fs::read_to_string("/proc/stat")
            .ok()
            .and_then(|s| s.lines().next().map(str::to_owned))
            .unwrap_or_default();
        // cpu user nice system idle iowait irq softirq steal guest guest_nice
        let fields: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .filter_map(|f| f.parse().ok())
            .collect();
        Self {
            steal: fields.get(7).copied().unwrap_or(0),
            total: fields.iter().take(8).sum(),
        }
    }

    /// The share of all CPU time since `self` that was stolen, %.
    pub fn steal_percent_since(&self) -> f64 {
        let now = Self::now();
        let total = now.total.saturating_sub(self.total);
        if total == 0 {
            return 0.0;
        }
        100.0 * now.steal.saturating_sub(self.steal) as f64 / total as f64
    }
}
