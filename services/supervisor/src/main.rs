//! The rfs-swarm supervisor: runs scenarios, tracks recorded scans, simulates scans, plots runs.

mod affinity;
mod capacity;
mod columnar;
mod pipeline;
mod pipeline_dirs;
mod plot;
mod recorder;
mod rerun_log;
mod run_columns;
mod scene;
mod soak;
mod table;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use rfs::scenario::Scenario;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "supervisor",
    version,
    about = "rfs-swarm: random-finite-set swarm estimation and control"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

// Parsed once per process: the size of `Run`'s options costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario and write its run directory.
    Run {
        /// Scenario TOML file (see config/README.md).
        scenario: PathBuf,
        /// Run directory to write (replaced if it holds a previous run).
        #[arg(long)]
        out: PathBuf,
        /// Run the loop in this process instead of the multi-process pipeline.
        #[arg(long)]
        in_process: bool,
        /// Override a scenario value: dotted key = TOML value (repeatable), e.g. --set controller.kind=ilqr.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// File format of the tables (ticks, agents, estimates, targets, timing): csv, or parquet
        /// for large runs (the same columns and values; the digest does not depend on it).
        #[arg(long, value_enum, default_value_t = columnar::Format::Csv)]
        format: columnar::Format,
        /// Pipeline: wait for stage processes started by hand (prints their commands) instead of spawning them.
        #[arg(long)]
        attach: bool,
        /// Pipeline: restarts allowed per stage before the run stops with an error naming the stage [default: 3].
        #[arg(long, allow_negative_numbers = true, value_parser = whole_number::<u32>)]
        max_restarts: Option<u32>,
        /// Pipeline: a stage without heartbeat for this long while a tick waits on it is stalled (killed, restarted)
        /// [default: 700; at least 1].
        #[arg(long, allow_negative_numbers = true, value_parser = positive_ms)]
        stall_timeout_ms: Option<u64>,
        /// Pipeline: CPU for the supervisor and its stages: auto (one CPU, chosen by run id), off, or a CPU number
        /// [default: auto]. One tick is a serial chain of wake-ups; on one CPU each is a local context switch.
        #[arg(long)]
        cpu: Option<affinity::Placement>,
        /// Pipeline: ticks the stages may run ahead of what the supervisor has collected, 1-16 (1: strict lock-step)
        /// [default: 1].
        #[arg(long, allow_negative_numbers = true, value_parser = clap::value_parser!(u64).range(1..=16))]
        window: Option<u64>,
        /// Pipeline: use this run id (16 hex digits) instead of a fresh one.
        #[arg(long, hide = true)]
        run_id: Option<String>,
        /// Pipeline fault injection (tests): SIGKILL STAGE right after step TICK is sent (repeatable).
        #[arg(long, hide = true, value_name = "STAGE:TICK")]
        kill_at: Vec<String>,
        /// Pipeline fault injection (tests): SIGSTOP STAGE right after step TICK is sent (repeatable).
        #[arg(long, hide = true, value_name = "STAGE:TICK")]
        stall_at: Vec<String>,
        /// Pipeline fault injection (tests): STAGE's main thread blocks for good inside tick TICK while its heartbeat thread runs on (first start only; repeatable).
        #[arg(long, hide = true, value_name = "STAGE:TICK")]
        hang_at: Vec<String>,
        /// Pipeline test hook: sleep this many milliseconds before every tick.
        #[arg(long, hide = true)]
        tick_delay_ms: Option<u64>,
        /// Pipeline: relay the run over Zenoh, listening on ENDPOINT (repeatable), e.g. tcp/0.0.0.0:7447;
        /// monitors and --remote stages on other hosts connect with `bridge serve` (README, "Across hosts").
        #[arg(long, value_name = "ENDPOINT")]
        zenoh: Vec<String>,
        /// Pipeline: with --zenoh, connect to this Zenoh endpoint too (repeatable), e.g. when only this host can dial out.
        #[arg(long, value_name = "ENDPOINT")]
        zenoh_connect: Vec<String>,
        /// Pipeline: with --zenoh, a Zenoh configuration file (JSON5: TLS, authentication).
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// Pipeline: run STAGE on another host (`bridge serve --stage STAGE` there); needs --zenoh.
        #[arg(long, value_name = "STAGE")]
        remote: Option<wire::StageId>,
        /// Pipeline: with --remote, how long the stage's bridge here waits for the other host's
        /// `bridge serve` (at the start and after each restart) before the stage counts as failed.
        #[arg(long, value_name = "SECS", value_parser = clap::value_parser!(u64).range(1..=3600))]
        remote_wait: Option<u64>,
        #[command(flatten)]
        rerun: rerun_log::RerunArgs,
    },
    /// Simulate recorded data from a scenario: DIR/scans.jsonl and DIR/truth.jsonl.
    Scans {
        /// Scenario TOML file with [sensor] (and [plant] births/deaths).
        scenario: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Seed (overrides the scenario's).
        #[arg(long, allow_negative_numbers = true, value_parser = whole_number::<u64>)]
        seed: Option<u64>,
        /// Override a scenario value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run the scenario's GM-PHD filter over recorded scans: DIR/estimates.jsonl and DIR/summary.json.
    Track {
        /// Scenario TOML file with [filter] and [sensor].
        scenario: PathBuf,
        /// Scans, JSON lines: {"k": 0, "t": 0.0, "z": [[x, y], ...]}.
        #[arg(long)]
        scans: PathBuf,
        /// Truth, JSON lines: {"k": 0, "t": 0.0, "x": [[...], ...]}; adds OSPA, GOSPA and cardinality error.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Override a scenario value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run the scenario's loop over and over (laps) for a long time, optionally killing stages;
    /// record rate, restarts, memory, /dev/shm and file descriptors; judge them flat or growing.
    Soak(soak::SoakArgs),
    /// Write PNG and SVG figures of a run (or soak) directory to DIR/figures/.
    Plot {
        /// Run directory.
        dir: PathBuf,
    },
    /// Export a run directory: `--rerun FILE.rrd` writes a Rerun recording of its ticks
    /// (`--rerun-connect` streams them to a viewer).
    Export {
        /// Run directory.
        dir: PathBuf,
        #[command(flatten)]
        rerun: rerun_log::RerunArgs,
    },
    /// Remove the leftovers of crashed pipeline runs (shared memory, iceoryx2 files, stage
    /// scenario directories of runs whose processes are all gone); `run` does it as it starts.
    Clean {
        /// Only list what would be removed.
        #[arg(long)]
        dry_run: bool,
    },
    /// Print a shell completion script, e.g. `supervisor completions bash > ~/.local/share/bash-completion/completions/supervisor`.
    Completions {
        /// The shell to complete for.
        shell: clap_complete::Shell,
    },
    /// Run one stage process of a pipeline (what `supervisor run` starts; `--attach` prints these commands).
    #[command(hide = true)]
    Stage {
        /// The stage to run.
        stage: wire::StageId,
        #[command(flatten)]
        args: wire::stage::StageArgs,
    },
}

/// Logs, iceoryx2's among them (target `iceoryx2`, default `error`): `RUST_LOG` (default `info`,
/// `warn` with `--quiet`) to stderr, colour only on a terminal
/// (and never with `NO_COLOR`); lines and the progress bar share stderr through tracing-indicatif,
/// so neither garbles the other.
fn init_tracing(quiet: bool) {
    use tracing_subscriber::layer::{Layer, SubscriberExt};
    use tracing_subscriber::util::SubscriberInitExt;
    let default = if quiet { "warn" } else { "info" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(wire::logs::default_filter(default))
    });
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    let bars = tracing_indicatif::IndicatifLayer::new().with_span_field_formatter(
        tracing_indicatif::filter::hide_indicatif_span_fields(
            tracing_subscriber::fmt::format::DefaultFields::new(),
        ),
    );
    tracing_subscriber::registry()
        .with(filter)
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(bars.get_stderr_writer())
                .with_ansi(ansi)
                .with_target(false),
        )
        .with(bars.with_filter(tracing_indicatif::filter::IndicatifFilter::new(false)))
        .init();
    wire::iceoryx_logs_to_tracing();
}

/// Progress: a bar on a terminal (a tracing-indicatif span, so log lines print above it), a
/// tracing line every few seconds otherwise; nothing when quiet.
struct Progress {
    bar: Option<tracing::Span>,
    quiet: bool,
    started: Instant,
    last_log: Instant,
}

impl Progress {
    fn new(quiet: bool, total: u64) -> Self {
        use tracing_indicatif::span_ext::IndicatifSpanExt;
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let span = tracing::info_span!("run", indicatif.pb_show = tracing::field::Empty);
            span.pb_set_style(
                &tracing_indicatif::style::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40}] tick {pos}/{len} ({per_sec}, eta {eta})",
                )
                .expect("static template")
                .progress_chars("=> "),
            );
            span.pb_set_length(total + 1);
            span.pb_start();
            span
        });
        let now = Instant::now();
        Self {
            bar,
            quiet,
            started: now,
            last_log: now,
        }
    }

    fn tick(&mut self, k: u64, steps: u64) {
        use tracing_indicatif::span_ext::IndicatifSpanExt;
        if let Some(b) = &self.bar {
            b.pb_set_position(k + 1);
        } else if !self.quiet && self.last_log.elapsed() > Duration::from_secs(2) {
            self.last_log = Instant::now();
            let secs = self.started.elapsed().as_secs_f64();
            tracing::info!(
                "tick {}/{} ({})",
                k + 1,
                steps + 1,
                pace(k + 1, steps + 1, secs)
            );
        }
    }

    fn done(&mut self) {
        // Dropping the span removes its bar.
        self.bar = None;
    }
}

/// A whole number of 0 or more, with a message that says so (clap's own suggests `-- -1`).
fn whole_number<T: std::str::FromStr>(v: &str) -> Result<T, String> {
    v.trim()
        .parse()
        .map_err(|_| format!("`{v}` is not a whole number of 0 or more"))
}

/// `--stall-timeout-ms`: at least 1 (0 would call every stage stalled at once).
fn positive_ms(v: &str) -> Result<u64, String> {
    match whole_number::<u64>(v)? {
        0 => Err("0 ms would call every stage stalled at once: give at least 1".into()),
        n => Ok(n),
    }
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    // SIGINT and SIGTERM end a long solve or loop within milliseconds (rfs::stop): the
    // solvers ask wire's signal flag, which wire::signals::install sets.
    rfs::stop::set_check(|| wire::signals::stop_signal().is_some());
    if let Cmd::Stage { stage, args } = cli.cmd {
        return match stage {
            wire::StageId::Plant => plant::run(args),
            wire::StageId::Sensor => sensor::run(args),
            wire::StageId::Filter => filter::run(args),
            wire::StageId::Controller => controller::run(args),
        };
    }
    let quiet = matches!(cli.cmd, Cmd::Run { quiet: true, .. });
    init_tracing(quiet);
    match real_main(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // Stopped by a signal: the shell's convention, 128 + the signal's number.
            // A failure a restart would repeat: the stage's own status (3), so that a service
            // manager or a script does not start the run again for nothing.
            match wire::signals::stop_signal() {
                Some(s) => std::process::ExitCode::from(s.exit_code()),
                None if e.chain().any(|c| c.is::<pipeline::NotRetried>()) => {
                    std::process::ExitCode::from(wire::stage::EXIT_DETERMINISTIC)
                }
                None => std::process::ExitCode::FAILURE,
            }
        }
    }
}

fn real_main(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Run {
            scenario,
            out,
            in_process,
            set,
            quiet,
            format,
            attach,
            max_restarts,
            stall_timeout_ms,
            run_id,
            kill_at,
            stall_at,
            hang_at,
            tick_delay_ms,
            cpu,
            window,
            zenoh,
            zenoh_connect,
            zenoh_config,
            remote,
            remote_wait,
            rerun,
        } => {
            let relayed = !zenoh.is_empty() || !zenoh_connect.is_empty() || zenoh_config.is_some();
            if remote.is_some() && !relayed {
                anyhow::bail!(
                    "--remote needs --zenoh ENDPOINT (where the remote host's bridge connects)"
                );
            }
            if remote_wait.is_some() && remote.is_none() {
                anyhow::bail!(
                    "--remote-wait needs --remote STAGE (it bounds the wait for that stage's host)"
                );
            }
            // The endpoints in the user's words before anything starts.
            for (flag, list) in [("--zenoh", &zenoh), ("--zenoh-connect", &zenoh_connect)] {
                for e in list {
                    wire::endpoint::parse(e).map_err(|why| anyhow::anyhow!("{flag}: {why}"))?;
                }
            }
            if let Some(f) = &zenoh_config {
                std::fs::File::open(f).with_context(|| {
                    format!(
                        "--zenoh-config: reading the Zenoh configuration {}",
                        f.display()
                    )
                })?;
            }
            if relayed && (in_process || attach) {
                anyhow::bail!(
                    "--zenoh relays a pipeline run that spawns its stages: not with --in-process or --attach"
                );
            }
            if in_process {
                // Flags of the pipeline do nothing in process: an error, not a silent no-op.
                let given = [
                    ("--attach", attach),
                    ("--max-restarts", max_restarts.is_some()),
                    ("--stall-timeout-ms", stall_timeout_ms.is_some()),
                    ("--cpu", cpu.is_some()),
                    ("--window", window.is_some()),
                    ("--run-id", run_id.is_some()),
                    ("--kill-at", !kill_at.is_empty()),
                    ("--stall-at", !stall_at.is_empty()),
                    ("--hang-at", !hang_at.is_empty()),
                    ("--tick-delay-ms", tick_delay_ms.is_some()),
                ];
                if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
                    anyhow::bail!(
                        "{flag} is an option of the pipeline: it does nothing with --in-process (drop one of them)"
                    );
                }
            }
            let remote = relayed.then(|| pipeline::Remote {
                stage: remote,
                listen: zenoh,
                connect: zenoh_connect,
                config: zenoh_config,
                wait: remote_wait.unwrap_or(60),
            });
            let s = Scenario::load(&scenario, &set)?;
            s.require_swarm()?;
            // Before anything starts: `out` may be replaced, and its filesystem has room.
            rfs::run::output_dir::check_run_output(&s, &out)?;
            if in_process {
                // And the run fits in memory (the pipeline checks its buffers as it starts).
                capacity::check_in_process(&s)?;
            } else {
                pipeline_dirs::check()?;
            }
            tracing::info!(
                "running {} ({} ticks of {} s) into {}{}",
                s.name,
                s.spec.steps,
                rfs::scenario::num(s.spec.dt),
                out.display(),
                if in_process {
                    ", in process"
                } else {
                    " as a pipeline"
                }
            );
            // Opened before the run, so a bad path or an absent viewer fails it at once.
            let observer = rerun_log::observer(&rerun, &s)?;
            let mut progress = Progress::new(quiet, s.spec.steps as u64);
            let outcome = if in_process {
                // SIGINT/SIGTERM end the loop at the next tick; the partial directory is removed.
                wire::signals::install();
                let stop =
                    || wire::signals::stop_signal().map(|g| format!("stopped by {}", g.name()));
                rfs::run::run_in_process_as(
                    &s,
                    &out,
                    format.tables(),
                    &mut |k, n| progress.tick(k, n),
                    &stop,
                    observer,
                )
                .inspect_err(|_| progress.done())?
            } else {
                let opts = pipeline::Options {
                    attach,
                    max_restarts: max_restarts.unwrap_or(3),
                    stall_timeout: Duration::from_millis(stall_timeout_ms.unwrap_or(700)),
                    run_id: run_id.map(|r| wire::RunId::parse(&r)).transpose()?,
                    kill_at: kill_at
                        .iter()
                        .map(|f| pipeline::parse_fault(f))
                        .collect::<Result<_>>()?,
                    stall_at: stall_at
                        .iter()
                        .map(|f| pipeline::parse_fault(f))
                        .collect::<Result<_>>()?,
                    hang_at: hang_at
                        .iter()
                        .map(|f| pipeline::parse_fault(f))
                        .collect::<Result<_>>()?,
                    tick_delay: Duration::from_millis(tick_delay_ms.unwrap_or(0)),
                    cpu: cpu.unwrap_or(affinity::Placement::Auto),
                    window: Some(window.unwrap_or(1)),
                    tables: format.tables(),
                    remote,
                };
                pipeline::run_pipeline(&s, &out, &opts, &mut |k, n| progress.tick(k, n), observer)
                    .inspect_err(|_| progress.done())?
            };
            progress.done();
            let f = &outcome.summary["final"];
            tracing::info!(
                "done in {:.2} s: {} agents, final distance {}, digest {}",
                outcome.summary["timing"]["wall_s"]
                    .as_f64()
                    .unwrap_or(f64::NAN),
                f["agents"],
                f["distance"],
                &outcome.digest[..16]
            );
            println!("{}", out.display());
            Ok(())
        }
        Cmd::Scans {
            scenario,
            out,
            seed,
            mut set,
        } => {
            if let Some(seed) = seed {
                set.push(format!("seed={seed}"));
            }
            let s = Scenario::load(&scenario, &set)?;
            s.require_swarm()?;
            capacity::check_scans(&s)?;
            // SIGINT/SIGTERM end the simulation at the next step; nothing is left behind.
            wire::signals::install();
            let dir = rfs::run::tracking::write_scans(&s, &out).map_err(stopped)?;
            tracing::info!("wrote {} steps of scans and truth", s.spec.steps + 1);
            println!("{}", dir.display());
            Ok(())
        }
        Cmd::Track {
            scenario,
            scans,
            truth,
            out,
            set,
        } => {
            let s = Scenario::load(&scenario, &set)?;
            capacity::check_track(&s, &scans)?;
            wire::signals::install();
            let nz = s.model.position_indices.len();
            let scans = rfs::phd::io::read_scans_recorded(&scans, Some(nz)).map_err(stopped)?;
            let truth = match truth {
                Some(t) => Some(
                    rfs::phd::io::read_truth_recorded(&t, Some(s.model.nx())).map_err(stopped)?,
                ),
                None => None,
            };
            let summary = rfs::run::tracking::track_recorded(&s, &scans, truth.as_ref(), &out)
                .map_err(stopped)?;
            tracing::info!(
                "{} scans: OSPA mean {}, cardinality MAE {}, {} ms per step (median)",
                summary["scans"],
                summary["tracking"]["ospa_mean"],
                summary["tracking"]["cardinality_mae"],
                summary["timing"]["filter_step_ms"]["median"]
            );
            println!("{}", out.display());
            Ok(())
        }
        Cmd::Clean { dry_run } => {
            let removed = wire::cleanup::remove_stale(dry_run)?;
            for r in &removed {
                println!(
                    "{} run {:016x}: {} files",
                    if dry_run { "stale" } else { "removed" },
                    r.run.0,
                    r.files
                );
            }
            if removed.is_empty() {
                println!("no stale runs");
            }
            Ok(())
        }
        Cmd::Completions { shell } => {
            use clap::CommandFactory;
            clap_complete::generate(
                shell,
                &mut Cli::command(),
                "supervisor",
                &mut std::io::stdout(),
            );
            Ok(())
        }
        Cmd::Soak(args) => soak::run(args),
        Cmd::Stage { .. } => anyhow::bail!("`supervisor stage` runs before logging starts (main)"),
        Cmd::Export { dir, rerun } => rerun_log::export(&dir, &rerun),
        Cmd::Plot { dir } => {
            // A soak directory (soak.csv) gets the soak's figures, a run directory the run's.
            let files = if dir.join("soak.csv").is_file() {
                soak::plot_soak(&dir)
            } else if dir.join("estimates.jsonl").is_file() && !dir.join("ticks.csv").exists() {
                Err(anyhow::anyhow!(
                    "{} is a `supervisor track` directory (estimates.jsonl): `supervisor plot` draws the directories of `supervisor run` and `supervisor soak`",
                    dir.display()
                ))
            } else {
                plot::plot_run(&dir)
            }
            .with_context(|| format!("plotting {}", dir.display()))?;
            for f in files {
                println!("{}", f.display());
            }
            Ok(())
        }
    }
}

/// An error of `scans` or `track`, which a SIGINT or SIGTERM ends: the signal, and that
/// nothing was written (their output directory is written whole or not at all).
fn stopped(e: rfs::RfsError) -> anyhow::Error {
    match (&e, wire::signals::stop_signal()) {
        (rfs::RfsError::Stopped { .. }, Some(s)) => anyhow::anyhow!(
            "stopped by {}: no output directory was written and its temporary directory was removed",
            s.name()
        ),
        _ => e.into(),
    }
}

/// The progress line's pace after `done` of `total` ticks in `secs`: ticks per second, or
/// seconds per tick when slower than one a second, and the time left.
fn pace(done: u64, total: u64, secs: f64) -> String {
    let rate = done as f64 / secs.max(1e-9);
    let left = total.saturating_sub(done) as f64 / rate;
    let left = if left >= 120.0 {
        format!("{:.0} min left", left / 60.0)
    } else {
        format!("{left:.0} s left")
    };
    if rate >= 1.0 {
        format!("{rate:.1} ticks/s, {left}")
    } else {
        format!("{:.1} s/tick, {left}", 1.0 / rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pace_reads_in_the_unit_that_keeps_digits() {
        assert_eq!(pace(10, 81, 1.25), "8.0 ticks/s, 9 s left");
        assert_eq!(pace(43, 81, 180.6), "4.2 s/tick, 3 min left");
    }
}
