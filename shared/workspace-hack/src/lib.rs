//! No code: this crate only unifies the features of the main job's dependencies with the
//! workspace's (see its Cargo.toml).
