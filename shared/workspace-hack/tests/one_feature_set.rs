//! `cargo build --workspace` and `cargo test --workspace` resolve every dependency they share
//! with the same features, so neither rebuilds what the other built.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

/// Each package of the workspace's graph with `edges` (the `--edges` kinds), and the feature
/// sets it is built with: one per instance (a build dependency is built apart from the same
/// crate as a normal one).
fn feature_sets(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let output = Command::new(env!("CARGO"))
        .args(["tree", "--workspace", "--offline", "--prefix", "none", "--format", "{p}|{f}"])
        .args(["--edges", &format!("features,{edges}")])
        .current_dir(&workspace)
        .output()
        .expect("cargo runs");
    assert!(output.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&output.stderr));
    let mut packages = BTreeMap::<String, BTreeSet<String>>::new();
    for line in String::from_utf8(output.stdout).expect("cargo tree prints UTF-8").lines() {
        // Feature nodes print as `name feature "f"`, packages as `name vX.Y.Z [(path)]|f,g [(*)]`.
        if line.contains(" feature \"") {
            continue;
        }
        let Some((package, features)) = line.trim_end_matches(" (*)").split_once('|') else { continue };
        packages.entry(package.to_owned()).or_default().insert(features.to_owned());
    }
    packages
}

#[test]
fn building_and_testing_the_workspace_resolve_every_shared_dependency_alike() {
    let build = feature_sets("normal,build");
    let test = feature_sets("normal,build,dev");
    let changed: Vec<String> = build
        .iter()
        .filter_map(|(package, built)| {
            let tested = &test[package];
            (tested != built).then(|| format!("{package}: built with {built:?}, tested with {tested:?}"))
        })
        .collect();
    assert!(
        changed.is_empty(),
        "add these features to shared/workspace-hack/Cargo.toml, or `cargo build` after `cargo test` rebuilds them:\n{}",
        changed.join("\n")
    );
}
