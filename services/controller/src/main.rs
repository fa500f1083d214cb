//! The standalone controller stage binary (for `supervisor run --attach`); `supervisor run` starts the
//! same code as `supervisor stage controller`.

fn main() -> std::process::ExitCode {
    wire::stage::standalone_main(wire::StageId::Controller, controller::run)
}
