//! Rewrites the tables of docs/results/benchmarks.md from a run of benches/run-all: criterion's
//! estimates (target/criterion), and the JSON the commit, IPC, latency and jitter
//! benchmarks wrote into `--results`. Each table sits between `<!-- run-all:NAME -->` and
//! `<!-- /run-all:NAME -->`; everything outside them is left as written. With `--json`,
//! one object of the headline figures on stdout.
//! `target/release/bench-report --results target/bench-results [--docs docs/results/benchmarks.md] [--json]`

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Parser;
use serde_json::{Value, json};

#[derive(Debug, Parser)]
#[command(about = "rewrites docs/results/benchmarks.md from benches/run-all's results")]
struct Args {
    /// Where run-all put commit.json, ipc.json, latency.json and jitter.json.
    #[arg(long)]
    results: PathBuf,
    /// criterion's output folder.
    #[arg(long, default_value = "target/criterion")]
    criterion: PathBuf,
    #[arg(long, default_value = "docs/results/benchmarks.md")]
    docs: PathBuf,
    /// Print the headline figures as one JSON object.
    #[arg(long)]
    json: bool,
    /// What the run was, for the stamp (`quick` or `full`).
    #[arg(long, default_value = "full")]
    kind: String,
}

fn main() -> std::process::ExitCode {
    match run(&Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench-report: {e}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    let read = |name: &str| -> Result<Value, String> {
        let path = args.results.join(name);
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    };
    let (commit, ipc, latency, jitter) = (
        read("commit.json")?,
        read("ipc.json")?,
        read("latency.json")?,
        read("jitter.json")?,
    );
    let micro = criterion_estimates(&args.criterion)?;
    let stamp = format!(
        "{} run of {}, commit {}",
        args.kind,
        shell(&["date", "-u", "+%Y-%m-%d %H:%M UTC"]),
        shell(&["git", "describe", "--always", "--dirty"]),
    );
    let mut docs =
        std::fs::read_to_string(&args.docs).map_err(|e| format!("{}: {e}", args.docs.display()))?;
    for (name, table) in [
        ("machine", machine(&stamp)),
        ("micro", micro_table(&micro)),
        ("commit", commit_table(&commit)),
        ("ipc", ipc_table(&ipc)),
        ("latency", latency_table(&latency)),
        ("jitter", jitter_table(&jitter)),
    ] {
        docs = replace_block(&docs, name, &table)?;
    }
    std::fs::write(&args.docs, docs).map_err(|e| format!("{}: {e}", args.docs.display()))?;
    if args.json {
        let headline = json!({
            "iceoryx2_oneway_p50_us": ipc["iceoryx2_oneway_p50_us"],
            "uds_oneway_p50_us": ipc["uds_oneway_p50_us"],
            "pipe_oneway_p50_us": ipc["pipe_oneway_p50_us"],
            "uds_over_iceoryx2": ipc["uds_over_iceoryx2"],
            "obs_to_cmd_p99_us": latency["obs_to_cmd_p99_us"],
            "state_to_cmd_p99_us": latency["state_to_cmd_p99_us"],
            "commit_p99_us": commit["p99_us"],
            "loop_p99_us": jitter["loop_p99_us"],
            "bare_loop_p99_us": jitter["bare_loop_p99_us"],
            "loop_overruns": jitter["loop_overruns"],
            "bare_loop_overruns": jitter["bare_loop_overruns"],
            "ticks": jitter["ticks"],
            "run": stamp,
        });
        println!("{headline}");
    }
    Ok(())
}

/// A command's first line of output, or "unknown".
fn shell(command: &[&str]) -> String {
    std::process::Command::new(command[0])
        .args(&command[1..])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.lines().next().map(str::to_owned))
        .unwrap_or_else(|| "unknown".into())
}

/// `text` with the block NAME replaced by `table`.
fn replace_block(text: &str, name: &str, table: &str) -> Result<String, String> {
    let (open, close) = (
        format!("<!-- run-all:{name} -->"),
        format!("<!-- /run-all:{name} -->"),
    );
    let start = text
        .find(&open)
        .ok_or_else(|| format!("no {open} in the docs"))?
        + open.len();
    let end = text[start..]
        .find(&close)
        .ok_or_else(|| format!("no {close} after {open}"))?
        + start;
    Ok(format!("{}\n{}{}", &text[..start], table, &text[end..]))
}

fn machine(stamp: &str) -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|k| k.trim().to_owned())
        .unwrap_or_else(|_| "unknown".into());
    format!(
        "| machine | |\n|---|---|\n| CPU | {cpu} |\n| cores | {cores} |\n| kernel | Linux {kernel} |\n| figures | {stamp} |\n"
    )
}

/// One criterion benchmark: its title and median with the 95 % interval, ns.
struct Estimate {
    title: String,
    median: f64,
    lower: f64,
    upper: f64,
}

fn criterion_estimates(root: &Path) -> Result<Vec<Estimate>, String> {
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.ends_with("new/benchmark.json") {
                let parse = |p: &Path| -> Option<Value> {
                    serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()
                };
                let (Some(id), Some(e)) =
                    (parse(&path), parse(&path.with_file_name("estimates.json")))
                else {
                    continue;
                };
                let median = &e["median"];
                found.push(Estimate {
                    title: id["title"].as_str().unwrap_or("?").to_owned(),
                    median: median["point_estimate"].as_f64().unwrap_or(f64::NAN),
                    lower: median["confidence_interval"]["lower_bound"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                    upper: median["confidence_interval"]["upper_bound"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                });
            }
        }
    }
    if found.is_empty() {
        return Err(format!(
            "no criterion results under {}: run cargo bench -p rally-benches",
            root.display()
        ));
    }
    found.sort_by(|a, b| a.title.cmp(&b.title));
    Ok(found)
}

/// ns in the unit that reads best.
fn duration(ns: f64) -> String {
    if ns >= 1e6 {
        format!("{:.2} ms", ns / 1e6)
    } else if ns >= 1e3 {
        format!("{:.2} µs", ns / 1e3)
    } else {
        format!("{ns:.0} ns")
    }
}

fn micro_table(estimates: &[Estimate]) -> String {
    let mut t = String::from("| benchmark | median | 95 % interval |\n|---|---|---|\n");
    for e in estimates {
        let _ = writeln!(
            t,
            "| {} | {} | [{}, {}] |",
            e.title,
            duration(e.median),
            duration(e.lower),
            duration(e.upper)
        );
    }
    t
}

fn number(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// `| name | samples | p50 | p99 | p99.9 | max |` from a `Latencies` object.
fn latency_row(name: &str, l: &Value) -> String {
    format!(
        "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
        l["samples"],
        number(&l["p50_us"]),
        number(&l["p99_us"]),
        number(&l["p999_us"]),
        number(&l["max_us"])
    )
}

const LATENCY_HEADER: &str =
    "| µs | samples | p50 | p99 | p99.9 | max |\n|---|---|---|---|---|---|\n";

fn commit_table(commit: &Value) -> String {
    format!(
        "{LATENCY_HEADER}{}",
        latency_row("commit (prediction, policy, ρ, conditioning)", commit)
    )
}

fn ipc_table(ipc: &Value) -> String {
    format!(
        "{LATENCY_HEADER}{}{}{}\nUnix socket / iceoryx2 at p50: **{:.1}×**; {} round trips of {} bytes each; the host stole {:.1} % of the CPU time.\n",
        latency_row("iceoryx2, one way", &ipc["iceoryx2"]),
        latency_row("Unix domain socket, one way", &ipc["uds"]),
        latency_row("pipe, one way", &ipc["pipe"]),
        number(&ipc["uds_over_iceoryx2"]),
        ipc["round_trips"],
        ipc["message_bytes"],
        number(&ipc["steal_percent"]),
    )
}

fn latency_table(latency: &Value) -> String {
    let mut t = String::from(LATENCY_HEADER);
    for (key, name) in [
        ("own_timer", "rallyd's own timer"),
        ("clocked_by_backend", "clocked by the backend"),
    ] {
        let run = &latency[key];
        t += &latency_row(
            &format!("{name}: observation → command"),
            &run["obs_to_cmd"],
        );
        t += &latency_row(&format!("{name}: state → command"), &run["state_to_cmd"]);
    }
    let _ = write!(
        t,
        "\n{} s per run, tracker at {} Hz (jittered ±50 %); rallyd played {} and {} episodes meanwhile; the host stole {:.1} % and {:.1} % of the CPU time.\n",
        latency["seconds"],
        latency["observation_hz"],
        latency["own_timer"]["episodes"],
        latency["clocked_by_backend"]["episodes"],
        number(&latency["own_timer"]["steal_percent"]),
        number(&latency["clocked_by_backend"]["steal_percent"]),
    );
    t
}

fn jitter_table(jitter: &Value) -> String {
    let mut t = String::from(
        "| load | loop | p50 | p99 | p99.9 | max | overruns | steal | rallyd p99 / bare p99 |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in jitter["conditions"].as_array().into_iter().flatten() {
        for (loop_name, key) in [("bare", "bare"), ("rallyd", "rallyd")] {
            let l = &c[key]["lateness"];
            let ratio = if key == "rallyd" {
                format!("{:.2}", number(&c["ratio_p99"]))
            } else {
                String::new()
            };
            let _ = writeln!(
                t,
                "| {} | {loop_name} | {:.2} | {:.2} | {:.1} | {:.1} | {} | {:.1} % | {ratio} |",
                c["load"].as_str().unwrap_or("?"),
                number(&l["p50_us"]),
                number(&l["p99_us"]),
                number(&l["p999_us"]),
                number(&l["max_us"]),
                c[key]["overruns"],
                number(&c[key]["steal_percent"]),
            );
        }
    }
    let _ = write!(
        t,
        "\nTick-start lateness, µs; {} s per loop and load ({} ticks) in {} rounds, the percentiles medians over rounds.\n",
        jitter["seconds"], jitter["ticks"], jitter["rounds"]
    );
    for w in jitter["warnings"].as_array().into_iter().flatten() {
        let _ = writeln!(t, "Warning: {}", w.as_str().unwrap_or("?"));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::replace_block;

    #[test]
    fn a_block_is_replaced_and_everything_around_it_kept() {
        let docs = "intro\n<!-- run-all:ipc -->\nold\n<!-- /run-all:ipc -->\nprose\n";
        let new = replace_block(docs, "ipc", "| new |\n").unwrap();
        assert_eq!(
            new,
            "intro\n<!-- run-all:ipc -->\n| new |\n<!-- /run-all:ipc -->\nprose\n"
        );
        // Again: the same text, nothing accumulates.
        assert_eq!(replace_block(&new, "ipc", "| new |\n").unwrap(), new);
    }

    #[test]
    fn a_missing_marker_is_named() {
        let error = replace_block("no markers", "jitter", "").unwrap_err();
        assert!(error.contains("<!-- run-all:jitter -->"), "{error}");
    }
}
