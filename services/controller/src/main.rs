//! The standalone controller stage binary (for `supervisor run --attach`); `supervisor run` starts the
//! same code as `supervisor stage controller`.

fn main() -> std::process::ExitCode {
    // A SIGINT or SIGTERM ends a long solve within milliseconds (rfs::stop).
    rfs::stop::set_check(|| wire::signals::stop_signal().is_some());
    wire::stage::standalone_main(wire::StageId::Controller, controller::run)
}
