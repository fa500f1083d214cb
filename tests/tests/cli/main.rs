//! The command lines as a user meets them: arguments, errors naming the file, key or value, run
//! directories, figures and formats. One test binary (each binary links iceoryx2 and the
//! workspace again): a module per concern, run one with
//! `cargo test --workspace --release --test cli -- MODULE::` (`--workspace`, not
//! `-p rfs-tests`, which would build the dependencies again with other features).
//! - logs: iceoryx2's messages go through tracing (`RUST_LOG`);
//! - monitor: `monitor`'s arguments, its live view and `--json`;
//! - output_dirs: `--out` never overwrites a user's directory, a failed run leaves none;
//! - parquet: `--format parquet` run directories;
//! - plot_figures: `supervisor plot`'s figures;
//! - scenario_errors, tracking_errors: errors name the file and the key;
//! - soak: `supervisor soak`.

mod logs;
mod monitor;
mod output_dirs;
mod parquet;
mod plot_figures;
mod scenario_errors;
mod soak;
mod tracking_errors;
