//! `pipeline-bench`: the per-tick overhead of the pipeline over the in-process loop.
//!
//! ```text
//! cargo build --release --workspace --bins
//! target/release/pipeline-bench [--ticks N] [--components 4,1000] [--repeat R] [--window W]
//! ```
//! For each component count it writes a scenario (4: Case 1, QN-MPC, perfect information; n > 4:
//! the same model and controller with n agents drawn in a box), then
//! 1. runs the in-process loop (`rfs::stages::Stages::tick` and `record_of`, as
//!    `rfs::run::run_in_process` does, with a clock around every tick, records written through the
//!    same `RunRecorder`);
//! 2. runs `supervisor run` (the pipeline; the binary next to this one) on the same scenario, whose
//!    summary reports `pipeline.tick_us` (step(k) sent to step(k+1) sent) and
//!    `pipeline.round_trip_us` (step(k) sent to every done(k) in);
//! 3. checks both digests are equal and prints median and p99 of both, and their differences
//!    (the overhead).
//!
//! The first 5 % of in-process ticks are skipped (warm-up).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use rfs::run::closed_loop::{OspaSettings, RunRecorder, record_of};
use rfs::scenario::Scenario;
use serde_json::json;

fn scenario_text(n: usize, ticks: u64) -> String {
    let initial = if n == 4 {
        "components = [\n  { mean = [1.5, 1.5, 2.0, 2.0] },\n  { mean = [-1.5, 1.5, -2.0, 2.0] },\n  { mean = [-1.5, -1.5, -2.0, -2.0] },\n  { mean = [1.5, -1.5, 2.0, -2.0] },\n]".to_string()
    } else {
        format!("random = {{ count = {n}, position_box = [-3.0, 3.0] }}")
    };
    format!(
        r#"name = "bench_{n}"
seed = 3
dt = 0.008
steps = {ticks}

[model]
kind = "double_integrator"

[initial]
cov = 0.25
{initial}

[desired]
cov = 0.25
points = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]

[distance]
kind = "l2"
self_weight = 600.0
alpha = 0.0

[controller]
kind = "qn_mpc"
r = 8e-7
horizon = 1
warm_start = "zero"
max_iter = 2
"#
    )
}

fn stats(v: &[f64]) -> (f64, f64) {
    let skip = v.len() / 20;
    rfs::run::summary::median_p99(&v[skip..])
}

/// The in-process loop of `rfs::run::run_in_process` with a clock around each tick (us).
fn in_process(s: &Scenario, out: &Path) -> (Vec<f64>, String) {
    let mut st = rfs::stages::build::stages(s).expect("stages");
    let tracking = (!st.estimator.is_perfect()).then(|| OspaSettings::of(s));
    let mut rec = RunRecorder::new(s, out, tracking).expect("recorder");
    let steps = s.spec.steps as u64;
    let mut times = Vec::with_capacity(steps as usize + 1);
    for k in 0..=steps {
        let t = Instant::now();
        let tick = st.tick(k).expect("tick");
        rec.record(record_of(s, &tick, tracking).expect("record"))
            .expect("write");
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let o = rec.finish(s, "in-process", 0.0, json!({})).expect("finish");
    (times, o.digest)
}

/// Per-tick overhead of the pipeline over the in-process loop, on generated CW scenarios.
#[derive(clap::Parser)]
#[command(name = "pipeline-bench", version)]
struct Args {
    /// Ticks per run (runs with more than 100 components use a twentieth, at least 200).
    #[arg(long, default_value_t = 20_000)]
    ticks: u64,
    /// Comma-separated component counts, one table row each.
    #[arg(long, value_delimiter = ',', default_values_t = [4usize, 1000])]
    components: Vec<usize>,
    /// Runs per component count.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// The pipeline's `--window` (ticks the stages may run ahead), 1-16.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=16))]
    window: u64,
}

fn main() {
    let Args {
        ticks,
        components: comps,
        repeat,
        window,
    } = clap::Parser::parse();
    let exe = std::env::current_exe().expect("own path");
    let dir = exe.parent().expect("directory");
    let supervisor = dir.join("supervisor");
    assert!(
        supervisor.is_file(),
        "{} is not built (cargo build --release --workspace --bins)",
        supervisor.display()
    );
    let tmp = std::env::temp_dir().join(format!("rfs-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    println!(
        "| components | ticks | in-process median / p99 / mean (us) | pipeline tick median / p99 / mean (us) | overhead median / p99 / mean (us) | round trip median / p99 (us) |"
    );
    println!("|---:|---:|---|---|---|---|");
    for &n in &comps {
        // Fewer ticks for big mixtures (each tick is milliseconds of control).
        let t = if n > 100 {
            (ticks / 20).max(200)
        } else {
            ticks
        };
        let file: PathBuf = tmp.join(format!("bench_{n}.toml"));
        std::fs::write(&file, scenario_text(n, t)).unwrap();
        for _ in 0..repeat {
            let s = Scenario::load(&file, &[]).expect("scenario");
            let (times, d_in) = in_process(&s, &tmp.join("in"));
            let out = tmp.join("pipe");
            let o = Command::new(&supervisor)
                .args([
                    "run",
                    file.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                    "--quiet",
                    "--window",
                    &window.to_string(),
                ])
                .output()
                .expect("supervisor");
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let summary: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                    .unwrap();
            assert_eq!(
                summary["digest"].as_str(),
                Some(d_in.as_str()),
                "digests differ"
            );
            let p = &summary["pipeline"];
            let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
            let (pm, pp) = (f(&p["tick_us"]["median"]), f(&p["tick_us"]["p99"]));
            let pa = f(&p["tick_us"]["mean"]);
            let (rm, rp) = (
                f(&p["round_trip_us"]["median"]),
                f(&p["round_trip_us"]["p99"]),
            );
            let (im, ip) = stats(&times);
            let ia = times.iter().sum::<f64>() / times.len() as f64;
            println!(
                "| {n} | {} | {im:.1} / {ip:.1} / {ia:.1} | {pm:.1} / {pp:.1} / {pa:.1} | {:.1} / {:.1} / {:.1} | {rm:.1} / {rp:.1} |",
                t + 1,
                pm - im,
                pp - ip,
                pa - ia
            );
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
