//! What the loop computes, end to end through the supervisor: the paper's cases, the 77 and
//! 1,000 spacecraft, tracking, births and deaths. One test binary (each binary links iceoryx2 and
//! the workspace again): a module per concern, run one with
//! `cargo test --workspace --release --test results -- MODULE::` (`--workspace`, not
//! `-p rfs-tests`, which would build the dependencies again with other features).

mod closed_loop;
mod cw77;
mod linear_model;
mod paper_cases;
mod scale;
mod tracking;
