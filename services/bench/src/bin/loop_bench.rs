//! `loop-bench`: the whole loop at 77, 1,000 and 10,000 agents, in process and as a pipeline.
//!
//! ```text
//! cargo build --release --workspace --bins
//! target/release/loop-bench [--scenario config/cw77_perfect.toml ...] [--steps N] [--keep DIR]
//! ```
//! For each scenario it runs `supervisor run` twice (`--in-process`, then as a pipeline), each a
//! child process whose peak memory (`VmHWM` of the supervisor and of every stage process, read from
//! `/proc` every 50 ms) it records; checks that the two digests are equal; reads from each
//! summary.json the wall time and the per-stage time per tick (`timing.stage_ms`), and from the
//! pipeline's the loop's mean period (`pipeline.tick_us.mean`, start-up excluded; in process the
//! wall time per tick stands in for it) and the recorder's lag
//! (`pipeline.recorder_lag_ms`); measures the run directory's size and times `supervisor plot` on
//! it. It prints one markdown table (the whole-loop table of BENCHMARKS.md).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The whole loop at 77, 1,000 and 10,000 agents.
#[derive(clap::Parser)]
#[command(name = "loop-bench", version)]
struct Args {
    /// Scenario files, one pair of rows each (default: the CW scenarios at 77, 1,000 and 10,000).
    #[arg(long = "scenario")]
    scenarios: Vec<PathBuf>,
    /// Overrides every scenario's number of steps (`--set steps=N`).
    #[arg(long)]
    steps: Option<u64>,
    /// Keeps the run directories under DIR (default: a temporary directory, removed at the end).
    #[arg(long)]
    keep: Option<PathBuf>,
    /// Instead of the runs: the size and cost of each stage's snapshot after tick 0 of each
    /// scenario (in process; the pipeline publishes one per stage and tick).
    #[arg(long)]
    snapshots: bool,
}

/// Median of `f` over 5 calls, ms.
fn time_ms(mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[2]
}

/// Size, encoding and decoding time of every stage's snapshot after tick 0 of `scenario`.
fn snapshot_rows(scenario: &Path) {
    use rfs::stages::snapshot::*;
    let s = rfs::scenario::Scenario::load(scenario, &[]).expect("scenario");
    let mut st = rfs::stages::build::stages(&s).expect("stages");
    st.tick(0).expect("tick 0");
    let name = &s.name;
    let plant = st.plant.snapshot();
    let est = st.estimator.snapshot();
    let ctrl = st.controller.snapshot();
    let rows: [(&str, Vec<u8>, f64, f64); 3] = [
        {
            let b = encode_plant(&plant);
            let e = time_ms(|| drop(encode_plant(&plant)));
            let d = time_ms(|| drop(decode_plant(&b).expect("decode")));
            ("plant", b, e, d)
        },
        {
            let b = encode_estimator(&est);
            let e = time_ms(|| drop(encode_estimator(&est)));
            let d = time_ms(|| drop(decode_estimator(&b).expect("decode")));
            ("filter", b, e, d)
        },
        {
            let b = encode_controller(&ctrl);
            let e = time_ms(|| drop(encode_controller(&ctrl)));
            let d = time_ms(|| drop(decode_controller(&b).expect("decode")));
            ("controller", b, e, d)
        },
    ];
    for (stage, b, e, d) in rows {
        println!(
            "| {name} | {stage} | {:.2} | {} | {} |",
            b.len() as f64 / 1e6,
            ms(e),
            ms(d)
        );
    }
}

/// Peak resident memory (kB) of a process and of its children, by name.
fn peak_memory(
    child: &mut std::process::Child,
) -> (std::process::ExitStatus, BTreeMap<String, u64>) {
    let mut peak: BTreeMap<String, u64> = BTreeMap::new();
    let root = child.id();
    loop {
        let mut pids = vec![root];
        if let Ok(kids) = std::fs::read_to_string(format!("/proc/{root}/task/{root}/children")) {
            pids.extend(
                kids.split_whitespace()
                    .filter_map(|p| p.parse::<u32>().ok()),
            );
        }
        for pid in pids {
            let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
                continue;
            };
            let args: Vec<String> = cmd
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let name = match args.get(1).map(String::as_str) {
                Some("stage") => args.get(2).cloned().unwrap_or_default(),
                _ => "supervisor".to_string(),
            };
            let hwm = std::fs::read_to_string(format!("/proc/{pid}/status"))
                .ok()
                .and_then(|s| {
                    s.lines()
                        .find(|l| l.starts_with("VmHWM:"))
                        .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
                });
            if let Some(h) = hwm {
                let e = peak.entry(name).or_default();
                *e = (*e).max(h);
            }
        }
        if let Some(status) = child.try_wait().expect("waiting for the supervisor") {
            return (status, peak);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Bytes of the files of run directory `dir` (figures excluded).
fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|it| {
            it.filter_map(|e| e.ok())
                .filter_map(|e| e.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

struct Run {
    summary: Value,
    memory: BTreeMap<String, u64>,
    bytes: u64,
    plot_s: f64,
}

fn run(
    supervisor: &Path,
    scenario: &Path,
    out: &Path,
    in_process: bool,
    steps: Option<u64>,
) -> Run {
    let _ = std::fs::remove_dir_all(out);
    let mut cmd = Command::new(supervisor);
    cmd.arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    if in_process {
        cmd.arg("--in-process");
    }
    if let Some(n) = steps {
        cmd.arg("--set").arg(format!("steps={n}"));
    }
    let mut child = cmd.spawn().expect("starting the supervisor");
    let (status, memory) = peak_memory(&mut child);
    assert!(status.success(), "{} failed: {status}", scenario.display());
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    )
    .expect("summary.json is JSON");
    let bytes = dir_bytes(out);
    let t = Instant::now();
    let plot = Command::new(supervisor)
        .arg("plot")
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .expect("supervisor plot");
    assert!(plot.success(), "plot failed");
    Run {
        summary,
        memory,
        bytes,
        plot_s: t.elapsed().as_secs_f64(),
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// `median / p99` of a stage's time per tick, ms ("-" when the stage did not run).
fn stage(summary: &Value, name: &str) -> String {
    let s = &summary["timing"]["stage_ms"][name];
    if s.is_object() {
        format!("{} / {}", ms(f(&s["median"])), ms(f(&s["p99"])))
    } else {
        "-".into()
    }
}

/// Milliseconds with three significant digits.
fn ms(v: f64) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn main() {
    let args: Args = clap::Parser::parse();
    let exe = std::env::current_exe().expect("own path");
    let supervisor = exe.parent().expect("directory").join("supervisor");
    assert!(
        supervisor.is_file(),
        "{} is not built (cargo build --release --workspace --bins)",
        supervisor.display()
    );
    let scenarios = if args.scenarios.is_empty() {
        [
            "cw77_perfect",
            "cw77_imperfect",
            "cw1000_perfect",
            "cw1000_imperfect",
            "cw10000_perfect",
        ]
        .iter()
        .map(|n| PathBuf::from(format!("config/{n}.toml")))
        .collect()
    } else {
        args.scenarios.clone()
    };
    if args.snapshots {
        println!("| scenario | stage | snapshot (MB) | encode (ms) | decode (ms) |");
        println!("|---|---|---:|---:|---:|");
        for sc in &scenarios {
            snapshot_rows(sc);
        }
        return;
    }
    let base = args.keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("rfs-loop-bench-{}", std::process::id()))
    });
    std::fs::create_dir_all(&base).expect("creating the output directory");
    println!(
        "| scenario | mode | ticks | wall (s) | per tick (ms) | plant | sensor | filter | controller | record | recorder lag median / max (ms) | peak memory (MB) | run dir (MB) | plot (s) |"
    );
    println!("|---|---|---:|---:|---:|---|---|---|---|---|---|---|---:|---:|");
    for sc in &scenarios {
        let stem = sc
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into());
        let runs: Vec<(&str, Run)> = [("in process", true), ("pipeline", false)]
            .into_iter()
            .map(|(mode, ip)| {
                let out = base.join(format!("{stem}-{}", if ip { "in" } else { "pipe" }));
                (mode, run(&supervisor, sc, &out, ip, args.steps))
            })
            .collect();
        let digests: Vec<&str> = runs
            .iter()
            .map(|(_, r)| r.summary["digest"].as_str().unwrap_or("?"))
            .collect();
        assert_eq!(
            digests[0], digests[1],
            "{stem}: pipeline and in-process digests differ"
        );
        for (mode, r) in &runs {
            let s = &r.summary;
            let ticks = s["ticks"].as_u64().unwrap_or(0) + 1;
            let wall = f(&s["timing"]["wall_s"]);
            // The loop's period: as a pipeline from the first step to the last tick collected
            // (start-up excluded); in process the whole run, stage building included.
            let per_tick = match s["pipeline"]["tick_us"]["mean"].as_f64() {
                Some(us) => us * 1e-3,
                None => wall * 1e3 / ticks as f64,
            };
            let lag = &s["pipeline"]["recorder_lag_ms"];
            let lag = if lag.is_object() {
                format!("{} / {}", ms(f(&lag["median"])), ms(f(&lag["max"])))
            } else {
                "-".into()
            };
            let mem: Vec<String> = r
                .memory
                .iter()
                .map(|(n, kb)| format!("{n} {:.0}", *kb as f64 / 1024.0))
                .collect();
            println!(
                "| {stem} | {mode} | {ticks} | {wall:.1} | {} | {} | {} | {} | {} | {} | {lag} | {} | {:.1} | {:.2} |",
                ms(per_tick),
                stage(s, "plant"),
                stage(s, "sensor"),
                stage(s, "filter"),
                stage(s, "controller"),
                stage(s, "record"),
                mem.join(", "),
                r.bytes as f64 / 1e6,
                r.plot_s
            );
        }
        eprintln!(
            "{stem}: digest {} in both modes",
            &digests[0][..16.min(digests[0].len())]
        );
    }
    if args.keep.is_none() {
        let _ = std::fs::remove_dir_all(&base);
    }
}
