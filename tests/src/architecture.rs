//! ARCHITECTURE.md's crate table against the manifests: the workspace crates a row's "may use"
//! names in backticks are exactly that crate's workspace dependencies, and every workspace member
//! has a row.

use std::collections::BTreeSet;
use std::path::Path;

/// The workspace's members (the root manifest's `members`), as directories relative to the root.
fn members(root: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let t: toml::Table = text.parse().unwrap();
    t["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap().to_string())
        .collect()
}

/// A member's package name and the workspace packages among its `[dependencies]`.
fn manifest(root: &Path, dir: &str, workspace: &BTreeSet<String>) -> (String, BTreeSet<String>) {
    let text = std::fs::read_to_string(root.join(dir).join("Cargo.toml")).unwrap();
    let t: toml::Table = text.parse().unwrap();
    let name = t["package"]["name"].as_str().unwrap().to_string();
    let deps = t
        .get("dependencies")
        .and_then(|d| d.as_table())
        .map(|d| {
            d.keys()
                .filter(|k| workspace.contains(*k))
                .cloned()
                .collect()
        })
        .unwrap_or_default();
    (name, deps)
}

/// The words in backticks of a table cell, each cut at its first `::`.
fn ticked(cell: &str) -> Vec<String> {
    cell.split('`')
        .skip(1)
        .step_by(2)
        .map(|w| w.split("::").next().unwrap().to_string())
        .collect()
}

/// The rows of ARCHITECTURE.md's crate table: the member directories of a row (`services/plant`,
/// `sensor`: siblings of the first) and the cell "may use".
fn rows(root: &Path) -> Vec<(Vec<String>, String)> {
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).unwrap();
    let table = text
        .split("| crate | holds | may use |")
        .nth(1)
        .expect("ARCHITECTURE.md has the crate table");
    table
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cells: Vec<&str> = l.split(" | ").collect();
            let names = ticked(cells[0].trim_start_matches("| "));
            let first = names[0].trim_end_matches('/').to_string();
            let parent = Path::new(&first).parent().unwrap().to_path_buf();
            let mut dirs = vec![first];
            for n in &names[1..] {
                dirs.push(parent.join(n).display().to_string());
            }
            (
                dirs,
                cells.last().unwrap().trim_end_matches(" |").to_string(),
            )
        })
        .collect()
}

#[test]
fn the_crate_table_matches_the_manifests() {
    let root = crate::workspace_root();
    let members = members(&root);
    let names: BTreeSet<String> = members
        .iter()
        .map(|d| manifest(&root, d, &BTreeSet::new()).0)
        .collect();
    let mut seen = BTreeSet::new();
    let mut wrong = Vec::new();
    for (dirs, may_use) in rows(&root) {
        let named: BTreeSet<String> = ticked(&may_use)
            .into_iter()
            .filter(|w| names.contains(w))
            .collect();
        for dir in dirs {
            let (name, deps) = manifest(&root, &dir, &names);
            if deps != named {
                wrong.push(format!(
                    "{dir} ({name}): the table names {named:?}, Cargo.toml depends on {deps:?}"
                ));
            }
            seen.insert(dir);
        }
    }
    let missing: Vec<&String> = members.iter().filter(|m| !seen.contains(*m)).collect();
    assert!(
        wrong.is_empty() && missing.is_empty(),
        "ARCHITECTURE.md's crate table is out of date: {wrong:#?}; members without a row: {missing:?}"
    );
}
