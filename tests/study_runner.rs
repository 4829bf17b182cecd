//! Reference: `afem study` must run each variant exactly as `afem run CASE --set name=<variant>
//! --set …` would (the same `history.csv` byte for byte but the wall-time column: the path of a
//! run does not depend on what runs beside it, DESIGN.md's determinism), and its
//! `comparison.md` must be the `afem compare` table of the variants' folders. Physics check on
//! the way: the cross-ply strip of `assets/cross_ply_strip.toml` has every mechanism off, so
//! halving U_max halves the peak (linear elasticity, to 1e-3).
//!
//! Bad studies are refused before any run starts (exit code 2, no run folder written), with a
//! message naming the study file and the field, or the variant and its override.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::history_without_wall_time;

fn asset(name: &str) -> PathBuf {
    afem::source_root().join("assets").join(name)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("study_runner").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_study(dir: &Path, body: &str) -> PathBuf {
    let case = asset("cross_ply_strip.toml");
    let text = format!("case = {:?}\n{body}", case.to_str().unwrap());
    let p = dir.join("study.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn afem(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_afem")).args(args).output().unwrap()
}

#[test]
fn a_study_runs_each_variant_as_run_would_and_compares_them() {
    let dir = tmp_dir("two_strips");
    let study = write_study(
        &dir,
        r#"name = "strips"
jobs = 2
threads = 1
set = ["load.increments=4"]

[[variants]]
name = "full"

[[variants]]
name = "half"
set = ["load.max_displacement=0.01"]
"#,
    );
    let out = dir.join("out");
    let o = afem(&["study", study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Each variant equals its own `afem run` with the same overrides.
    let alone = dir.join("alone");
    for (name, extra) in [("full", None), ("half", Some("load.max_displacement=0.01"))] {
        let d = alone.join(name);
        let case = asset("cross_ply_strip.toml");
        let mut args = vec!["run", case.to_str().unwrap(), "--quiet", "--no-rerun", "--threads", "1"];
        let set_name = format!("name=\"{name}\"");
        args.extend(["--set", &set_name, "--set", "load.increments=4"]);
        if let Some(e) = extra {
            args.extend(["--set", e]);
        }
        args.extend(["--out", d.to_str().unwrap()]);
        let r = afem(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert_eq!(
            history_without_wall_time(&out.join(name)),
            history_without_wall_time(&d),
            "variant {name}"
        );
        let case_toml = std::fs::read_to_string(out.join(name).join("case.toml")).unwrap();
        assert_eq!(case_toml, std::fs::read_to_string(d.join("case.toml")).unwrap());
    }

    // comparison.md is the compare table of the variants' folders, in the study's order.
    let runs: Vec<_> = ["full", "half"]
        .iter()
        .map(|n| afem::compare::read_run(&out.join(n)).unwrap())
        .collect();
    let table = std::fs::read_to_string(out.join("comparison.md")).unwrap();
    // The wall time is each run's own; the rest of the table must be the same.
    assert_eq!(table, afem::compare::markdown(&runs));
    assert_eq!(runs[0].case, "full");
    assert!(
        (runs[1].peak_mpa / runs[0].peak_mpa - 0.5).abs() < 1e-3,
        "half the load"
    );

    // study.csv: one row per variant, exit code 0.
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2);
    assert!(rows[0].starts_with("full,0,\"reached U_max"), "{}", rows[0]);
    assert!(rows[1].starts_with("half,0,\"reached U_max"), "{}", rows[1]);
    assert!(out.join("full.log").exists());
}

#[test]
fn bad_studies_are_refused_before_any_run() {
    let cases: [(&str, &str, &[&str]); 6] = [
        (
            "unknown_field",
            "name = \"s\"\njobz = 2\n[[variants]]\nname = \"a\"\n",
            &["study.toml", "jobz"],
        ),
        (
            "zero_jobs",
            "name = \"s\"\njobs = 0\n[[variants]]\nname = \"a\"\n",
            &["study.toml", "`jobs` = 0", "1 to 64"],
        ),
        ("no_variants", "name = \"s\"\nvariants = []\n", &["`variants`", "at least one"]),
        (
            "duplicate_names",
            "name = \"s\"\n[[variants]]\nname = \"a\"\n[[variants]]\nname = \"a\"\n",
            &["`variants[1].name` = \"a\"", "no earlier variant"],
        ),
        (
            "folder_name",
            "name = \"s\"\n[[variants]]\nname = \"../a\"\n",
            &["`variants[0].name`", "letters, digits"],
        ),
        (
            "bad_override",
            "name = \"s\"\n[[variants]]\nname = \"a\"\n[[variants]]\nname = \"b\"\nset = [\"load.max_displacement=-1\"]\n",
            &["study.toml", "variants[1] `b`", "load.max_displacement"],
        ),
    ];
    for (label, body, expect) in cases {
        let dir = tmp_dir(label);
        let study = write_study(&dir, body);
        let out = dir.join("out");
        let o = afem(&["study", study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{label}: {err}");
        for e in expect {
            assert!(err.contains(e), "{label}: expected `{e}` in: {err}");
        }
        assert!(!out.exists(), "{label}: a run started");
    }
}

/// The shipped studies load: every variant's case validates (the runs themselves take minutes
/// to hours; the README's study sections give their results).
#[test]
fn shipped_studies_load() {
    let dir = asset("studies");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let s = afem::study::Study::load(&p).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.cases.len(), s.config.variants.len());
            for (c, v) in s.cases.iter().zip(&s.config.variants) {
                assert_eq!(c.name, v.name);
            }
            n += 1;
        }
    }
    assert!(n >= 3, "{n} studies in {}", dir.display());
}
