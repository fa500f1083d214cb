//! The standalone plant stage binary (for `supervisor run --attach`); `supervisor run` starts the
//! same code as `supervisor stage plant`.

fn main() -> std::process::ExitCode {
    wire::stage::standalone_main(wire::StageId::Plant, plant::run)
}
