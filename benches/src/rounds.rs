//! How long a benchmark of rallyd's loop runs, as its command line says.

/// `--seconds` of loop in `--rounds` rounds (each percentile is the median over the
/// rounds), and `--json` for one JSON object on stdout instead of the table.
#[derive(Clone, Copy, Debug, clap::Args)]
pub struct Rounds {
    /// How long each loop runs, s, in all rounds together.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Rounds per loop: the percentiles reported are their medians.
    #[arg(long, default_value_t = 6)]
    pub rounds: usize,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

impl Rounds {
    /// Exits with status 2, naming `bench` and the option, when the runs cannot be made.
    pub fn check(&self, bench: &str) {
        if self.rounds == 0 || !(self.seconds > 0.0 && self.seconds.is_finite()) {
            eprintln!("{bench}: --rounds must be at least 1 and --seconds a number > 0");
            std::process::exit(2);
        }
    }
}
