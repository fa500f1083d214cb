//! The command lines as a user meets them: arguments, errors naming the file, key or value, run
//! directories, figures and formats. One test binary (each binary links iceoryx2 and the
//! workspace again): a module per concern, run one with
//! `cargo test --workspace --release --test cli -- MODULE::` (`--workspace`, not
//! `-p rfs-tests`, which would build the dependencies again with other features).
//! - bad_inputs: the corpus of bad scenarios, scans and truth in `tests/data/bad/`, each
//!   refused with the message its first line gives;
//! - input_files: FIFOs and devices refused, `plot` of a `track` directory, a user without
//!   access to iceoryx2's directory;
//! - logs: iceoryx2's messages go through tracing (`RUST_LOG`);
//! - monitor: `monitor`'s arguments, its live view and `--json`;
//! - output_dirs: `--out` never overwrites a user's directory, a failed run leaves none;
//! - parquet: `--format parquet` run directories;
//! - plot_figures: `supervisor plot`'s figures;
//! - run_flags: flags that do nothing in a mode are errors, flag and `--set` values in words,
//!   size checks of `scans` and of clutter;
//! - rerun_export: `--rerun` and `export` (the SDK itself is behind the supervisor's `rerun`
//!   feature; without it the options say how to build it);
//! - scenario_errors, tracking_errors: errors name the file and the key;
//! - soak: `supervisor soak`;
//! - stop_signals: SIGTERM within a second inside a long tick (in process, pipeline), `scans`
//!   and `track`;
//! - track_only: a scenario of a model, a sensor and a filter alone.

mod bad_inputs;
mod input_files;
mod logs;
mod monitor;
mod output_dirs;
mod parquet;
mod plot_figures;
mod rerun_export;
mod run_flags;
mod scenario_errors;
mod soak;
mod stop_signals;
mod track_only;
mod tracking_errors;
