//! The standalone sensor stage binary (for `supervisor run --attach`); `supervisor run` starts the
//! same code as `supervisor stage sensor`.

fn main() -> std::process::ExitCode {
    wire::stage::standalone_main(wire::StageId::Sensor, sensor::run)
}
