//! Reference: DESIGN.md 6 ("Configuration is plain serde data (TOML), validated once on load";
//! typed errors that name the file, field, value and allowed range) and the contract of
//! `CaseConfig::with_overrides` / `CaseConfig::effective_toml` (src/config.rs): an override
//! changes exactly the field it names; the effective case a run writes as `case.toml` loads back
//! to the same case; a bad override is an error that names it, never a panic.
//!
//! Tolerance: none. Every comparison is exact (equality of the parsed configuration, bit for bit
//! in its floats; exact substrings of the messages; the history of a rerun from `case.toml`
//! equal byte for byte but the wall-time column).

use std::path::{Path, PathBuf};
use std::process::Command;

use afem::config::{CaseConfig, ConfigError};

fn asset(name: &str) -> PathBuf {
    afem::source_root().join("assets").join(name)
}

fn baseline() -> CaseConfig {
    CaseConfig::load(&asset("dnt_baseline.toml")).expect("the shipped baseline loads")
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("case_overrides").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sets(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

#[test]
fn effective_toml_loads_back_to_the_same_case() {
    for name in ["dnt_baseline.toml", "dnt_fine.toml", "cross_ply_strip.toml"] {
        let case = CaseConfig::load(&asset(name)).unwrap();
        let text = case.effective_toml().unwrap();
        assert!(!text.contains("material_files"), "{name}: materials are inline");
        // Written elsewhere: nothing may depend on the original folder.
        let dir = tmp_dir(&format!("roundtrip_{name}"));
        let path = dir.join("case.toml");
        std::fs::write(&path, &text).unwrap();
        let mut back = CaseConfig::load(&path).unwrap();
        let mut expected = case.clone();
        expected.material_files.clear();
        back.source = expected.source.clone();
        assert_eq!(back, expected, "{name}: case.toml must load back to the case");
    }
}

#[test]
fn an_override_changes_only_its_field() {
    let base = baseline();
    let c = base
        .with_overrides(&sets(&[
            "materials.e_glass_913.cohesive.g_ic=0.275",
            "plies[0].cracking=false",
            "load.max_displacement=2",
            "name=dnt_gic_high",
            "solver.path_following=dissipation",
        ]))
        .unwrap();
    let mut expected = base.clone();
    expected
        .materials
        .get_mut("e_glass_913")
        .unwrap()
        .cohesive
        .as_mut()
        .unwrap()
        .g_ic = 0.275;
    expected.plies[0].cracking = false;
    expected.load.max_displacement = 2.0; // an integer TOML value into a float field
    expected.name = "dnt_gic_high".into();
    assert_eq!(c, expected);
    assert_ne!(c, base);
    // An optional field left at its default can be set.
    let k = base.with_overrides(&sets(&["interface.stiffness=6e4"])).unwrap();
    assert_eq!(k.interface.stiffness, Some(6e4));
    // No override: the same case.
    assert_eq!(base.with_overrides(&[]).unwrap(), base);
}

#[test]
fn bad_overrides_are_errors_that_name_them() {
    let base = baseline();
    let cases: &[(&str, &[&str])] = &[
        (
            "materail.e_glass_913.e1=1",
            &["materail.e_glass_913.e1", "no `materail`"],
        ),
        (
            "plies[5].thickness=0.1",
            &["plies[5].thickness", "index 5 out of range", "2 entries"],
        ),
        ("plies.x[=1", &["an index is written"]),
        ("mesh.element_sise=0.1", &["element_sise", "unknown field"]),
        ("mesh.element_size=true", &["mesh.element_size", "expected f64"]),
        ("mesh=3", &["`mesh` is a table"]),
        ("load.max_displacement", &["expected KEY=VALUE"]),
        ("mesh.element_size.x=1", &["`mesh.element_size` is a value"]),
    ];
    for (set, needles) in cases {
        let e = base.with_overrides(&sets(&[set])).expect_err(set);
        assert!(matches!(e, ConfigError::Override { .. }), "{set}: {e:?}");
        let msg = e.to_string();
        assert!(msg.contains("dnt_baseline.toml"), "{set}: names the file: {msg}");
        for n in *needles {
            assert!(msg.contains(n), "{set}: `{n}` not in {msg}");
        }
    }
    // A value out of its range is caught by the same validation as a file's.
    let e = base
        .with_overrides(&sets(&["materials.e_glass_913.cohesive.g_ic=-1"]))
        .unwrap_err();
    match &e {
        ConfigError::Invalid { field, value, .. } => {
            assert!(field.contains("g_ic"), "{e}");
            assert_eq!(value, "-1");
        }
        other => panic!("expected an Invalid error, got {other:?}"),
    }
}

#[test]
fn a_run_writes_case_toml_and_running_it_again_gives_the_same_history() {
    let exe = env!("CARGO_BIN_EXE_afem");
    let dir = tmp_dir("rerun");
    let first = dir.join("first");
    let out = Command::new(exe)
        .args([
            "run",
            asset("cross_ply_strip.toml").to_str().unwrap(),
            "--quiet",
            "--no-rerun",
            "--threads",
            "1",
        ])
        .args(["--set", "load.increments=3", "--set", "name=strip_set"])
        .arg("--out")
        .arg(&first)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let written = first.join("case.toml");
    let case = CaseConfig::load(&written).expect("case.toml loads");
    assert_eq!(case.name, "strip_set");
    assert_eq!(case.load.increments, 3);
    let second = dir.join("second");
    let out = Command::new(exe)
        .args([
            "run",
            written.to_str().unwrap(),
            "--quiet",
            "--no-rerun",
            "--threads",
            "1",
        ])
        .arg("--out")
        .arg(&second)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let strip_wall = |p: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(p.join("history.csv")).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let wall = header
            .iter()
            .position(|h| h.starts_with("wall"))
            .expect("a wall-time column");
        std::iter::once(header.join(","))
            .chain(lines.map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(wall);
                f.join(",")
            }))
            .collect()
    };
    let (a, b) = (strip_wall(&first), strip_wall(&second));
    assert!(a.len() > 3, "three increments logged");
    assert_eq!(a, b, "the run of case.toml repeats the run it records");
}

#[test]
fn the_cli_reports_a_bad_override_with_exit_code_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_afem"))
        .args([
            "run",
            asset("cross_ply_strip.toml").to_str().unwrap(),
            "--quiet",
            "--no-rerun",
        ])
        .args(["--set", "materials.e_glass_913.cohesive.sigma_n=0"])
        .arg("--out")
        .arg(tmp_dir("cli_bad"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("sigma_n") && err.contains("= 0"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
