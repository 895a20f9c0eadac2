//! Scenario files from the library (issue 30, 6): `Scenario::from_toml_str` and
//! `Scenario::from_path` read the files the command reads, with its checks and messages.

use std::path::{Path, PathBuf};

use nereis_metrics::{MetricsError, Scenario, ScenarioFileError};

fn shipped() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// Every scenario file the README shows loads, and is the file's text parsed and checked.
#[test]
fn the_shipped_scenario_files_load() {
    let files = shipped();
    assert!(files.len() >= 5, "{files:?}");
    for f in files {
        let s = Scenario::from_path(&f).unwrap_or_else(|e| panic!("{e}"));
        let text = std::fs::read_to_string(&f).unwrap();
        assert_eq!(
            Scenario::from_toml_str(&text).unwrap(),
            s,
            "{}",
            f.display()
        );
        // The file's own values, not defaults: the robot and gait as written.
        let raw: toml::Table = toml::from_str(&text).unwrap();
        if let Some(a) = raw["gait"].get("amplitude_deg").and_then(|v| v.as_float()) {
            assert_eq!(s.gait.amplitude_deg, a, "{}", f.display());
        }
    }
}

/// A bad file's error names its line and column, the dotted key and the allowed keys; a value
/// out of range names the key and the range; the path starts every message of `from_path`.
#[test]
fn a_bad_file_names_its_line_and_what_is_allowed() {
    let text = "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n[gait]\n\
                amplitude_deg = 30.0\n[simulation]\ntolerence = 1e-6\n";
    let e = Scenario::from_toml_str(text).unwrap_err();
    match &e {
        ScenarioFileError::Toml {
            file: None,
            line: Some(6),
            column: Some(1),
            key: Some(key),
            message,
        } => {
            assert_eq!(key, "simulation.tolerence");
            for allowed in ["`tolerance`", "`max_cycles`", "`gravity_m_per_s2`"] {
                assert!(message.contains(allowed), "{allowed} in {message}");
            }
        }
        other => panic!("{other:?}"),
    }
    assert!(
        e.to_string()
            .starts_with("line 6, column 1: unknown field `tolerence`"),
        "{e}"
    );

    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("scenario_file");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    let e = Scenario::from_path(&bad).unwrap_err();
    assert!(
        e.to_string()
            .starts_with(&format!("{}:6:1: unknown field `tolerence`", bad.display())),
        "{e}"
    );

    let range = dir.join("range.toml");
    std::fs::write(
        &range,
        "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n[gait]\namplitude_deg = 300.0\n",
    )
    .unwrap();
    let e = Scenario::from_path(&range).unwrap_err();
    assert!(
        matches!(
            &e,
            ScenarioFileError::Invalid {
                source: MetricsError::OutOfRange { .. },
                ..
            }
        ),
        "{e:?}"
    );
    let m = e.to_string();
    assert!(
        m.starts_with(&format!("{}: gait.amplitude_deg", range.display())),
        "{m}"
    );

    // Not a regular file, and a missing one.
    assert!(matches!(
        Scenario::from_path(&dir),
        Err(ScenarioFileError::NotRegular { .. })
    ));
    assert!(matches!(
        Scenario::from_path(dir.join("missing.toml")),
        Err(ScenarioFileError::Read { .. })
    ));
}
