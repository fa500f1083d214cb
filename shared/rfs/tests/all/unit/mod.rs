//! The unit tests of rfs's modules, one file per module (`unit/linalg/fixed.rs` tests
//! `rfs::linalg::fixed`). They live here, not in `src/`, so that `cargo test` compiles `rfs` once.

pub(crate) mod test_rng;

/// `rfs`'s library is built with `test = false`, so a `#[cfg(test)]` item in `src/` would never be
/// compiled or run: its tests belong here.
#[test]
fn no_test_code_in_src() {
    fn walk(dir: &std::path::Path, found: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, found);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                if text.contains("#[cfg(test)]") {
                    found.push(p.display().to_string());
                }
            }
        }
    }
    let mut found = Vec::new();
    walk(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
        &mut found,
    );
    assert!(
        found.is_empty(),
        "#[cfg(test)] in rfs's src/ is never compiled (its lib has test = false): move it to tests/all/unit/: {found:?}"
    );
}

mod control;
mod distance;
mod dynamics;
mod gaussian;
mod linalg;
mod lmb;
mod metrics;
mod mixture;
mod phd;
mod rng;
mod run;
mod safety;
mod scenario;
mod stages;
