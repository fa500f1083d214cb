//! The integration tests of `rfs`, in one test binary (issue 28: each file under `tests/` was a
//! binary of its own, each linked with `rfs` and proptest again). Each former file is a module,
//! so a test is named by its file: `cargo test -p rfs --test all phd_vo::` runs one of them.

mod support;
mod unit;

mod assignment_pairing;
mod assignment_scale;
mod capacity;
mod control_cases;
mod control_warm_start;
mod distance_properties;
mod formations;
mod metrics_ospa;
mod normalise_log;
mod phd_grid;
mod phd_io;
mod phd_parts;
mod phd_vo;
mod safety;
mod scale_transit;
mod scenario_checks;
mod star_pattern;
mod tracking_input;
mod tracking_models;
mod tracking_stepper;
