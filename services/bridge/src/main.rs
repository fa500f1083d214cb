//! `bridge`: relays a run's topics between iceoryx2 and Zenoh, so a monitor or a stage can run
//! on another host (README, "Across hosts").
//!
//! ```text
//! bridge serve --connect tcp/HOST_A:7447 --stage controller     # host B: runs the controller
//! bridge serve --connect tcp/HOST_A:7447 --run ID --monitor     # host C: `monitor` works here
//! bridge export --run ID --scenario FILE --listen tcp/0.0.0.0:7447 [--stage S] [--monitor]
//!                                   # host A: what `supervisor run --zenoh ...` starts itself
//! ```

mod common;
mod export;
mod net;
mod relay;
mod serve;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "bridge",
    version,
    about = "rfs-swarm bridge: relays a run between iceoryx2 and Zenoh, so a monitor or a stage can run on another host"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// On a remote host: connect to the run's host and run a stage here, or relay the monitor topics here.
    Serve(serve::ServeArgs),
    /// On the run's host (started by `supervisor run --zenoh`): relay the run out, standing in for a remote stage.
    Export(export::ExportArgs),
    /// Run one stage process (what `bridge serve --stage` starts).
    #[command(hide = true)]
    Stage {
        /// The stage to run.
        stage: wire::StageId,
        #[command(flatten)]
        args: wire::stage::StageArgs,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let exporting = matches!(cli.cmd, Cmd::Export(_));
    let result = match cli.cmd {
        Cmd::Stage { stage, args } => {
            return match stage {
                wire::StageId::Plant => plant::run(args),
                wire::StageId::Sensor => sensor::run(args),
                wire::StageId::Filter => filter::run(args),
                wire::StageId::Controller => controller::run(args),
            };
        }
        Cmd::Serve(a) => {
            common::init_logs();
            serve::run(a)
        }
        Cmd::Export(a) => {
            common::init_logs();
            export::run(a)
        }
    };
    match result {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            eprintln!("bridge: error: {e:#}");
            // Standing in for a remote stage, a bad configuration is what a restart would
            // repeat: the supervisor stops the run instead of retrying it.
            if exporting && e.is::<net::BadConfig>() {
                std::process::ExitCode::from(wire::stage::EXIT_DETERMINISTIC)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}
