//! `scale-bench`: how the controller stage and its parts scale with the number of agents
//! (issue 12, item 7).
//!
//! ```text
//! cargo build --release -p bench --bin scale-bench
//! target/release/scale-bench [--sizes 77,300,1000,3000,10000] [--threads 1,2] [--ticks 5]
//!                            [--max-seconds 120] [--json FILE] [--scenario FILE] [--set KEY=VALUE]...
//! ```
//!
//! Always a release build (`cargo build --release`): a debug build's times mean nothing.
//!
//! # The cases
//! One case per (N, threads). Each runs in a child process of this executable (`--one N`, hidden)
//! with `RAYON_NUM_THREADS` set to the thread count, because the thread pool and the peak memory
//! are per process. The child prints one JSON line; the parent prints one markdown table and
//! writes the JSON lines to `--json FILE` (one per case, appended as each case ends).
//!
//! # The scenario
//! `config/cw1000_perfect.toml` (CW relative motion, perfect information, receding-horizon iLQR,
//! horizon 10, `init = "assignment"`) made N agents by overrides: `initial.random.count = N`,
//! `desired.pattern_count = N` and `initial.random.position_box = [-h, h]` with
//! `h = 3.6037 sqrt(N / 1000)` m (the same density as the file's 1000 agents and CW-77's 77 in
//! [-1, 1]). `--set` overrides are applied before these.
//!
//! # What is timed (wall clock, `std::time::Instant`, ms)
//! - **step from box**: `ControllerStage::step(k, &estimate)` alone, for ticks `k = 0..K`
//!   (`--ticks K`), with the swarm starting in the box. Between ticks the true swarm is advanced
//!   as the in-process loop (`rfs::run::closed_loop::run_in_process`) does: the perfect-information
//!   estimator turns the truth into the estimate, and the plant steps with the stage's controls
//!   (under perfect information component `i` is agent `i`, so agent `i` applies control `i`,
//!   which is what `assign_controls` gives; it is not called, because it costs O(N^2) and is not
//!   what is measured). Estimator and plant are not timed. Median and p99 over the ticks taken.
//! - **step formed**: the same, with the swarm starting on the star and moving with it: agent `i`
//!   at the desired mixture's mean `i` at t = 0, moved by a deterministic offset in [-0.05, 0.05] m
//!   on each planar axis, with the pattern's own velocity there (a central difference of the
//!   desired means over 1 s). This is the steady state of a formed swarm.
//! - **assign box / assign formed**: one `rfs::metrics::assign_points` (`PointCost::Distance`) of
//!   the N positions (box; formed) to the N star points at t = 0.
//! - **value_grad / hess_blocks**: one `PositionCost::value_grad` and one `hess_blocks` of a
//!   `DistanceCost` as the controller stage builds it (`ControllerStage::distance_cost`: the
//!   scenario's spec, the log term normalised, its `q_cut`) between the box swarm's position
//!   marginal and the desired mixture at t = 0, at the box positions. The construction is timed
//!   too and is in the JSON (`dist_new_ms`).
//! - **step, max_iter = 1**: one `ControllerStage::step(0, ..)` from the box with
//!   `controller.max_iter = 1`: the receding solve's whole tick (horizon-10 cost construction, the
//!   assignment-tracking warm start, one iLQR iteration), i.e. the cost of one iteration plus the
//!   per-tick fixed cost; nothing is subtracted.
//! - **peak MiB**: the child's `VmHWM` (/proc/self/status) at its end: the peak over all of the
//!   above.
//!
//! Warm-up: nothing is discarded (tick 0, which has no shifted plan to start from, is in the
//! median); the table gives the number of ticks each median is over. A step cell reads
//! `median / p99 (ticks, iterations)`: the iLQR iterations are summed over the ticks taken (a
//! tick stops at `controller.max_iter`, 30 in the file, or on convergence), and `budget` marks a
//! series the time budget cut short. With a handful of ticks the p99 is the slowest tick.
//!
//! # Time budget
//! `--max-seconds S` per case: each of the two tick series stops taking ticks once it has run
//! S / 2 seconds (it always takes at least one tick), and the table reports the ticks it took.
//! The single measurements always run once. At 10,000 agents one step can take a minute or more.
//! Progress goes to stderr.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rfs::cost::PositionCost;
use rfs::metrics::{PointCost, assign_points};
use rfs::mixture::Mixture;
use rfs::scenario::Scenario;
use rfs::stages::build::{
    controller as build_controller, estimator as build_estimator, plant as build_plant,
};
use serde_json::{Value, json};

/// The file's own half-width at 1000 agents (sqrt(1000 / 77) m: CW-77's density).
const BOX_HALF_WIDTH_1000: f64 = 3.6037;
/// Largest offset of a formed agent from its star point, per planar axis, m.
const FORMED_OFFSET: f64 = 0.05;

/// Scale benchmark of the controller stage, the assignment and the distance derivatives on the
/// CW star scenario (config/cw1000_perfect.toml) at N agents. One child process per (N, threads)
/// case; prints one markdown table. Use a release build.
#[derive(clap::Parser)]
#[command(name = "scale-bench", version)]
struct Args {
    /// Comma-separated agent counts, one table row per count and thread count.
    #[arg(long, value_delimiter = ',', default_value = "77,300,1000,3000,10000")]
    sizes: Vec<usize>,
    /// Comma-separated thread counts (RAYON_NUM_THREADS of each case's process).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Ticks per step series (k = 0..K).
    #[arg(long, default_value_t = 5)]
    ticks: u64,
    /// Time budget per case, s: each of the two step series stops after half of it (at least one
    /// tick each).
    #[arg(long, default_value_t = 120.0)]
    max_seconds: f64,
    /// Also write the cases' JSON lines to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The scenario (default: config/cw1000_perfect.toml of the current directory, else of the
    /// workspace this was built from).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Extra scenario overrides (key=value), applied before the size overrides.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Run one case with N agents in this process and print its JSON line (used by the parent).
    #[arg(long, hide = true, value_name = "N")]
    one: Option<usize>,
    /// With `--one`: only the formed step series (for profiling one phase).
    #[arg(long, hide = true)]
    formed_only: bool,
}

fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("scale-bench: {msg}");
    std::process::exit(1)
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The scenario's overrides that make it `n` agents (after the user's `extra`).
fn size_overrides(n: usize, extra: &[String]) -> Vec<String> {
    let h = BOX_HALF_WIDTH_1000 * (n as f64 / 1000.0).sqrt();
    let mut o = extra.to_vec();
    o.push(format!("initial.random.count={n}"));
    o.push(format!("desired.pattern_count={n}"));
    o.push(format!("initial.random.position_box=[{:?}, {:?}]", -h, h));
    o
}

fn load(path: &Path, overrides: &[String]) -> Scenario {
    Scenario::load(path, overrides).unwrap_or_else(|e| fail(e))
}

/// Deterministic offset in [-FORMED_OFFSET, FORMED_OFFSET] for agent `i`, axis `a` (splitmix64).
fn offset(i: usize, a: usize) -> f64 {
    let mut z = (i as u64)
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(a as u64 + 1)
        .wrapping_add(0x632b_e59b_d9b4_e019);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    let u = (z >> 11) as f64 / (1u64 << 53) as f64;
    FORMED_OFFSET * (2.0 * u - 1.0)
}

/// `s` with its initial agents replaced by a formed swarm: on the star points at t = 0, offset,
/// moving with the pattern (its velocity by a central difference over 1 s), so that a formed swarm
/// stays formed without control.
fn formed(s: &Scenario) -> Scenario {
    let desired = s
        .desired()
        .unwrap_or_else(|| fail("the scenario has no [desired]"));
    let stars = desired.points_at(0.0);
    let (before, after) = (desired.points_at(-0.5), desired.points_at(0.5));
    let m = &s.model;
    let nx = m.nx();
    let mut initial = Mixture::new(nx).unwrap_or_else(|e| fail(e));
    for (i, p) in stars.iter().enumerate() {
        let mut x = vec![0.0; nx];
        for (a, &pi) in m.position_indices.iter().enumerate() {
            x[pi] = p[a] + if a < 2 { offset(i, a) } else { 0.0 };
        }
        for (a, &vi) in m.velocity_indices.iter().enumerate() {
            x[vi] = after[i][a] - before[i][a];
        }
        let cov = s.initial.cov(i.min(s.initial.len() - 1)).to_vec();
        initial.push(1.0, &x, &cov).unwrap_or_else(|e| fail(e));
    }
    let mut f = s.clone();
    f.initial = initial;
    f
}

/// Positions (the model's position coordinates) of the scenario's initial agents.
fn positions(s: &Scenario) -> Vec<Vec<f64>> {
    (0..s.initial.len())
        .map(|i| {
            let x = s.initial.mean(i);
            s.model.position_indices.iter().map(|&k| x[k]).collect()
        })
        .collect()
}

/// Times `ControllerStage::step` over ticks 0..ticks of the closed loop from the scenario's initial
/// agents, for at most `budget` (at least one tick).
fn step_series(label: &str, s: &Scenario, ticks: u64, budget: Duration) -> Value {
    let mut plant = build_plant(s).unwrap_or_else(|e| fail(e));
    let mut est = build_estimator(s).unwrap_or_else(|e| fail(e));
    if !est.is_perfect() {
        fail("the scenario must have perfect information (no [filter] or kind = \"perfect\")");
    }
    let mut ctrl = build_controller(s).unwrap_or_else(|e| fail(e));
    let nu = s.model.nu();
    let n = plant.agents().len();
    let started = Instant::now();
    let (mut times, mut iters, mut dists) = (vec![], vec![], vec![]);
    let mut prev: Vec<f64> = Vec::new();
    let mut stopped_by_budget = false;
    for k in 0..ticks {
        if k > 0 && started.elapsed() >= budget {
            stopped_by_budget = true;
            break;
        }
        let truth = plant.agents().to_vec();
        let e = est.step(k, &truth, &[], &prev).unwrap_or_else(|e| fail(e));
        let t = Instant::now();
        let c = ctrl.step(k, &e.mixture).unwrap_or_else(|e| fail(e));
        let dt = ms(t.elapsed());
        eprintln!(
            "scale-bench: N={n} {label} tick {k}: {dt:.1} ms, {} iterations, distance {:.6e}",
            c.iterations, c.distance
        );
        times.push(dt);
        iters.push(c.iterations);
        dists.push(c.distance);
        // Perfect information: component i is agent i, so agent i applies control i.
        let u: Vec<Vec<f64>> = c.controls.chunks(nu).map(<[f64]>::to_vec).collect();
        plant.step(k, &u).unwrap_or_else(|e| fail(e));
        prev = c.controls;
    }
    let (median, p99) = rfs::run::summary::median_p99(&times);
    json!({
        "ticks": times.len(),
        "stopped_by_budget": stopped_by_budget,
        "median_ms": median,
        "p99_ms": p99,
        "ms": times,
        "iterations": iters,
        "distance": dists,
    })
}

/// VmHWM of this process, MiB.
fn peak_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// One case in this process: its JSON line.
fn run_one(n: usize, args: &Args, scenario: &Path) -> Value {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_default();
    let case_start = Instant::now();
    let overrides = size_overrides(n, &args.set);
    let s = load(scenario, &overrides);
    let f = formed(&s);
    if args.formed_only {
        let ticks = args.ticks.min(s.spec.steps as u64);
        let budget = Duration::from_secs_f64(args.max_seconds.max(0.0));
        return json!({ "n": n, "threads": threads, "step_formed": step_series("formed", &f, ticks, budget) });
    }
    let desired = s
        .desired()
        .unwrap_or_else(|| fail("the scenario has no [desired]"));
    let stars = desired.points_at(0.0);
    eprintln!(
        "scale-bench: N={n} threads={threads}: {} agents, {} star points",
        s.initial.len(),
        stars.len()
    );

    // Distance derivatives at the box positions, the cost the controller stage optimises.
    let stage = build_controller(&s).unwrap_or_else(|e| fail(e));
    let pos = s
        .initial
        .marginal(&s.model.position_indices)
        .unwrap_or_else(|e| fail(e));
    let g = desired.mixture_at(0.0);
    let t = Instant::now();
    let cost = stage.distance_cost(&pos, &g).unwrap_or_else(|e| fail(e));
    let dist_new_ms = ms(t.elapsed());
    let mut grad = vec![0.0; pos.means().len()];
    let t = Instant::now();
    let value = cost.value_grad(pos.means(), &mut grad);
    let value_grad_ms = ms(t.elapsed());
    let d = pos.dim();
    let mut blocks = vec![0.0; pos.len() * d * d];
    let t = Instant::now();
    cost.hess_blocks(pos.means(), &mut blocks);
    let hess_blocks_ms = ms(t.elapsed());
    drop((cost, grad, blocks));
    eprintln!(
        "scale-bench: N={n} distance: new {dist_new_ms:.1} ms, value_grad {value_grad_ms:.1} ms, hess_blocks {hess_blocks_ms:.1} ms"
    );

    // Assignments to the star points.
    let all: Vec<usize> = (0..d).collect();
    let assign = |what: &str, pts: &[Vec<f64>]| {
        let t = Instant::now();
        let a = assign_points(pts, &stars, &all, PointCost::Distance).unwrap_or_else(|e| fail(e));
        let dt = ms(t.elapsed());
        eprintln!("scale-bench: N={n} assign {what}: {dt:.1} ms");
        (dt, a.cost / pts.len().max(1) as f64)
    };
    let (assign_box_ms, assign_box_mean) = assign("box", &positions(&s));
    let (assign_formed_ms, assign_formed_mean) = assign("formed", &positions(&f));

    // One receding tick with max_iter = 1.
    let mut one = overrides.clone();
    one.push("controller.max_iter=1".into());
    let s1 = load(scenario, &one);
    let mut est = build_estimator(&s1).unwrap_or_else(|e| fail(e));
    let plant = build_plant(&s1).unwrap_or_else(|e| fail(e));
    let e = est
        .step(0, plant.agents(), &[], &[])
        .unwrap_or_else(|e| fail(e));
    let mut ctrl = build_controller(&s1).unwrap_or_else(|e| fail(e));
    let t = Instant::now();
    let c = ctrl.step(0, &e.mixture).unwrap_or_else(|e| fail(e));
    let iter1_ms = ms(t.elapsed());
    drop((ctrl, e, est, plant, s1));
    eprintln!(
        "scale-bench: N={n} step with max_iter=1: {iter1_ms:.1} ms ({} iterations)",
        c.iterations
    );

    // The closed-loop step series.
    let half = Duration::from_secs_f64((args.max_seconds / 2.0).max(0.0));
    let ticks = args.ticks.min(s.spec.steps as u64);
    let from_box = step_series("box", &s, ticks, half);
    let formed_steps = step_series("formed", &f, ticks, half);

    json!({
        "n": n,
        "threads": threads,
        "scenario": s.file,
        "overrides": overrides,
        "ticks_requested": ticks,
        "max_seconds": args.max_seconds,
        "step_box": from_box,
        "step_formed": formed_steps,
        "assign_box_ms": assign_box_ms,
        "assign_box_mean_m": assign_box_mean,
        "assign_formed_ms": assign_formed_ms,
        "assign_formed_mean_m": assign_formed_mean,
        "dist_new_ms": dist_new_ms,
        "value_grad_ms": value_grad_ms,
        "hess_blocks_ms": hess_blocks_ms,
        "distance_value": value,
        "step_max_iter1_ms": iter1_ms,
        "step_max_iter1_iterations": c.iterations,
        "peak_mib": peak_mib(),
        "wall_s": case_start.elapsed().as_secs_f64(),
    })
}

/// Runs one case in a child process; its JSON line or why there is none.
fn run_child(
    exe: &Path,
    n: usize,
    threads: usize,
    args: &Args,
    scenario: &Path,
) -> Result<Value, String> {
    let mut cmd = Command::new(exe);
    cmd.arg("--one")
        .arg(n.to_string())
        .arg("--ticks")
        .arg(args.ticks.to_string())
        .arg("--max-seconds")
        .arg(args.max_seconds.to_string())
        .arg("--scenario")
        .arg(scenario);
    for o in &args.set {
        cmd.arg("--set").arg(o);
    }
    let out = cmd
        .env("RAYON_NUM_THREADS", threads.to_string())
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .output()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    if !out.status.success() {
        return Err(format!("the case process failed ({})", out.status));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .ok_or("the case process printed no JSON line")?;
    serde_json::from_str(line).map_err(|e| format!("bad JSON from the case process: {e}"))
}

fn num(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() => {
            if x >= 100.0 {
                format!("{x:.0}")
            } else if x >= 10.0 {
                format!("{x:.1}")
            } else {
                format!("{x:.2}")
            }
        }
        _ => "-".into(),
    }
}

fn series_cell(v: &Value) -> String {
    let more = if v["stopped_by_budget"].as_bool() == Some(true) {
        ", budget"
    } else {
        ""
    };
    let iterations: u64 = v["iterations"]
        .as_array()
        .map_or(0, |a| a.iter().filter_map(Value::as_u64).sum());
    format!(
        "{} / {} ({} ticks, {iterations} it{more})",
        num(&v["median_ms"]),
        num(&v["p99_ms"]),
        v["ticks"]
    )
}

fn table(rows: &[(usize, usize, Result<Value, String>)]) -> String {
    let mut t = String::new();
    t.push_str(
        "| N | threads | step from box, median / p99 ms (ticks, iLQR iterations) \
         | step formed, median / p99 ms (ticks, iLQR iterations) \
         | assign box (ms) | assign formed (ms) | value_grad (ms) | hess_blocks (ms) \
         | iLQR iteration: one step at max_iter = 1 (ms) | peak (MiB) |\n",
    );
    t.push_str("|---:|---:|---|---|---:|---:|---:|---:|---:|---:|\n");
    for (n, threads, r) in rows {
        match r {
            Ok(v) => t.push_str(&format!(
                "| {n} | {threads} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                series_cell(&v["step_box"]),
                series_cell(&v["step_formed"]),
                num(&v["assign_box_ms"]),
                num(&v["assign_formed_ms"]),
                num(&v["value_grad_ms"]),
                num(&v["hess_blocks_ms"]),
                num(&v["step_max_iter1_ms"]),
                num(&v["peak_mib"]),
            )),
            Err(e) => t.push_str(&format!("| {n} | {threads} | {e} | | | | | | | |\n")),
        }
    }
    t
}

fn default_scenario() -> PathBuf {
    let local = PathBuf::from("config/cw1000_perfect.toml");
    if local.is_file() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cw1000_perfect.toml")
}

fn main() {
    let args: Args = clap::Parser::parse();
    // RUST_LOG=rfs::stages=debug shows the phases of every control step.
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let scenario = args.scenario.clone().unwrap_or_else(default_scenario);
    if !scenario.is_file() {
        fail(format!("no scenario at {}", scenario.display()));
    }
    if !(args.max_seconds.is_finite() && args.max_seconds >= 0.0) {
        fail("--max-seconds must be a non-negative number");
    }
    if args.ticks == 0 {
        fail("--ticks must be at least 1");
    }
    if let Some(n) = args.one {
        if n == 0 {
            fail("N must be at least 1");
        }
        let line = run_one(n, &args, &scenario);
        println!("{line}");
        return;
    }
    if args.sizes.is_empty() || args.sizes.contains(&0) {
        fail("--sizes needs counts of at least 1");
    }
    if args.threads.is_empty() || args.threads.contains(&0) {
        fail("--threads needs counts of at least 1");
    }
    if cfg!(debug_assertions) {
        eprintln!("scale-bench: warning: a debug build; use --release for meaningful times");
    }
    let exe = std::env::current_exe().unwrap_or_else(|e| fail(format!("own path: {e}")));
    let mut json_out = args.json.as_ref().map(|p| {
        std::fs::File::create(p).unwrap_or_else(|e| fail(format!("{}: {e}", p.display())))
    });
    let mut rows = Vec::new();
    let mut failed = false;
    for &n in &args.sizes {
        for &threads in &args.threads {
            eprintln!("scale-bench: case N={n} threads={threads}");
            let r = run_child(&exe, n, threads, &args, &scenario);
            match &r {
                Ok(v) => {
                    if let Some(file) = json_out.as_mut() {
                        writeln!(file, "{v}").unwrap_or_else(|e| fail(format!("--json: {e}")));
                    }
                }
                Err(e) => {
                    eprintln!("scale-bench: case N={n} threads={threads}: {e}");
                    failed = true;
                }
            }
            rows.push((n, threads, r));
        }
    }
    print!("{}", table(&rows));
    if failed {
        std::process::exit(1);
    }
}
