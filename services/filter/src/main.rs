//! The standalone filter stage binary (for `supervisor run --attach`); `supervisor run` starts the
//! same code as `supervisor stage filter`.

fn main() -> std::process::ExitCode {
    wire::stage::standalone_main(wire::StageId::Filter, filter::run)
}
