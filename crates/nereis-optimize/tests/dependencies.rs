//! The crate's dependency graph, read from the workspace's `Cargo.lock`: one `nalgebra`.
//!
//! `levenberg-marquardt` 0.15 (the newest) is built on nalgebra 0.34 while the workspace (and
//! `nereis::nalgebra`) is on 0.35, so the crate carried two nalgebra versions (issue 30). The
//! lock file lists every package of the workspace's build with its dependencies; walking them
//! from `nereis-optimize` gives what `cargo tree -p nereis-optimize` shows (dev-dependencies
//! included), without running cargo.

use std::collections::{BTreeMap, BTreeSet};

/// Every `(name, version)` reachable from the package `root` in the lock file `lock`.
fn closure(lock: &str, root: &str) -> BTreeSet<(String, String)> {
    let value: toml::Value = toml::from_str(lock).expect("Cargo.lock is TOML");
    let packages = value["package"].as_array().expect("[[package]] entries");
    // name -> versions, and (name, version) -> dependency specs ("name" or "name version").
    let mut versions: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut deps: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    for p in packages {
        let name = p["name"].as_str().unwrap().to_owned();
        let version = p["version"].as_str().unwrap().to_owned();
        versions
            .entry(name.clone())
            .or_default()
            .push(version.clone());
        let list = p
            .get("dependencies")
            .and_then(|d| d.as_array())
            .map(|d| d.iter().map(|s| s.as_str().unwrap().to_owned()).collect())
            .unwrap_or_default();
        deps.insert((name, version), list);
    }
    let resolve = |spec: &str| -> (String, String) {
        let mut words = spec.split_whitespace();
        let name = words.next().unwrap().to_owned();
        let version = match words.next() {
            Some(v) => v.to_owned(),
            None => {
                let v = &versions[&name];
                assert_eq!(v.len(), 1, "`{spec}` names one of several versions");
                v[0].clone()
            }
        };
        (name, version)
    };
    let mut seen = BTreeSet::new();
    let mut todo = vec![resolve(root)];
    while let Some(p) = todo.pop() {
        if seen.insert(p.clone()) {
            todo.extend(deps[&p].iter().map(|s| resolve(s)));
        }
    }
    seen
}

fn lock() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock");
    std::fs::read_to_string(path).expect("the workspace's Cargo.lock")
}

#[test]
fn nereis_optimize_depends_on_one_nalgebra() {
    let all = closure(&lock(), "nereis-optimize");
    let nalgebra: Vec<&String> = all
        .iter()
        .filter(|(n, _)| n == "nalgebra")
        .map(|(_, v)| v)
        .collect();
    assert_eq!(nalgebra.len(), 1, "nalgebra versions: {nalgebra:?}");
    // The one the facade re-exports (`nereis::nalgebra`) and the rest of the workspace uses.
    let facade = closure(&lock(), "nereis");
    assert!(
        facade.contains(&("nalgebra".to_owned(), nalgebra[0].clone())),
        "{nalgebra:?}"
    );
}

/// The walk itself, on a lock file written by hand: a second version of a package reached
/// through another dependency is found, one outside the root's graph is not.
#[test]
fn the_walk_finds_every_version_reachable_from_the_root() {
    let lock = r#"
version = 4

[[package]]
name = "root"
version = "0.1.0"
dependencies = ["a", "nalgebra 0.35.0"]

[[package]]
name = "a"
version = "1.0.0"
dependencies = ["nalgebra 0.34.2"]

[[package]]
name = "nalgebra"
version = "0.34.2"

[[package]]
name = "nalgebra"
version = "0.35.0"

[[package]]
name = "other"
version = "2.0.0"
dependencies = ["b"]

[[package]]
name = "b"
version = "0.1.0"
"#;
    let all = closure(lock, "root");
    let names: Vec<String> = all.iter().map(|(n, v)| format!("{n} {v}")).collect();
    assert_eq!(
        names,
        [
            "a 1.0.0",
            "nalgebra 0.34.2",
            "nalgebra 0.35.0",
            "root 0.1.0"
        ]
    );
}
