//! The layer table of docs/ARCHITECTURE.md, enforced: no stage crate depends on asfm-io,
//! asfm-pipeline or the CLI, and asfm-types and asfm-io depend on no other asfm crate but types.

use std::path::Path;

fn dependencies(manifest: &str) -> Vec<String> {
    let table: toml::Table = toml::from_str(manifest).expect("Cargo.toml parses");
    let mut names = vec![];
    for section in ["dependencies", "build-dependencies"] {
        if let Some(deps) = table.get(section).and_then(|d| d.as_table()) {
            names.extend(deps.keys().cloned());
        }
    }
    names
}

#[test]
fn stage_crates_never_depend_on_io_pipeline_or_cli() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let stages = [
        "sim",
        "factor",
        "screen",
        "rayspace",
        "segment",
        "rigid",
        "merge",
        "chain",
        "articulate",
        "metrics",
        "plot",
    ];
    let forbidden = ["asfm-io", "asfm-pipeline", "asfm"];
    let mut checked = 0;
    for stage in stages {
        let path = crates.join(stage).join("Cargo.toml");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for dep in dependencies(&text) {
            assert!(
                !forbidden.contains(&dep.as_str()),
                "crates/{stage} depends on {dep}: stage crates must stay pure (docs/ARCHITECTURE.md)"
            );
        }
        checked += 1;
    }
    assert_eq!(checked, stages.len());
    for (krate, allowed) in [("types", &[][..]), ("io", &["asfm-types"][..])] {
        let text = std::fs::read_to_string(crates.join(krate).join("Cargo.toml")).unwrap();
        for dep in dependencies(&text)
            .into_iter()
            .filter(|d| d.starts_with("asfm"))
        {
            assert!(
                allowed.contains(&dep.as_str()),
                "crates/{krate} depends on {dep}, which is above it"
            );
        }
    }
}

#[test]
fn the_python_binding_is_a_top_layer_beside_the_cli() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python =
        std::fs::read_to_string(root.join("python/Cargo.toml")).expect("python/Cargo.toml");
    let deps = dependencies(&python);
    assert!(
        deps.iter().any(|d| d == "asfm-pipeline"),
        "python/ binds the library: {deps:?}"
    );
    assert!(
        !deps.iter().any(|d| d == "asfm"),
        "python/ depends on the CLI; it must call the library crates"
    );
    for entry in std::fs::read_dir(root.join("crates")).unwrap() {
        let manifest = entry.unwrap().path().join("Cargo.toml");
        if let Ok(text) = std::fs::read_to_string(&manifest) {
            assert!(
                !dependencies(&text).iter().any(|d| d == "asfm-python"),
                "{} depends on the Python binding, which is above it",
                manifest.display()
            );
        }
    }
}
