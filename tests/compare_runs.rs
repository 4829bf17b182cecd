//! Reference: the measures of DESIGN.md 5.1 as `afem validate` reads them (src/validate.rs), and
//! linear elasticity for the check of the change column: the cross-ply strip of
//! `assets/cross_ply_strip.toml` has every mechanism off, so its nominal stress is proportional
//! to U, and halving U_max halves the peak.
//!
//! `afem compare` must report each run's numbers as its own files give them (equality to the
//! printed digits: the table rounds the stress to 0.1 MPa), compute the secant ratio at the peak
//! as (σ_peak/U_peak)/(σ_1/U_1) from `history.csv` (linear: 1 to 1e-3), give the change of the
//! half-load run as −50 % (to the printed 1 %), and reject a folder without a run with exit code 2
//! and a message naming the missing file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn asset(name: &str) -> PathBuf {
    afem::source_root().join("assets").join(name)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("compare_runs").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run_strip(out: &Path, sets: &[&str]) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_afem"));
    cmd.args([
        "run",
        asset("cross_ply_strip.toml").to_str().unwrap(),
        "--quiet",
        "--no-rerun",
        "--threads",
        "1",
    ]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let o = cmd.arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn compare_reports_each_runs_own_numbers_and_the_change() {
    let dir = tmp_dir("two_strips");
    let (a, b) = (dir.join("full"), dir.join("half"));
    run_strip(&a, &["name=strip_full"]);
    run_strip(&b, &["name=strip_half", "load.max_displacement=0.01"]);

    let ra = afem::compare::read_run(&a).unwrap();
    let rb = afem::compare::read_run(&b).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(ra.case, "strip_full");
    assert_eq!(ra.peak_mpa, summary["ultimate_strength_mpa"].as_f64().unwrap());
    assert_eq!(ra.increments, summary["increments"].as_f64().unwrap());
    // The peak row of history.csv, read independently.
    let text = std::fs::read_to_string(a.join("history.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    let (is, iu) = (col("nominal_stress_mpa"), col("applied_displacement_mm"));
    let peak = rows.iter().max_by(|x, y| x[is].total_cmp(&y[is])).unwrap();
    assert_eq!(ra.displacement_at_peak_mm, peak[iu]);
    let secant = (peak[is] / peak[iu]) / (rows[0][is] / rows[0][iu]);
    assert!((ra.secant_ratio - secant).abs() < 1e-12);
    assert!(
        (ra.secant_ratio - 1.0).abs() < 1e-3,
        "linear strip: secant ratio {}",
        ra.secant_ratio
    );
    assert!(
        (rb.peak_mpa / ra.peak_mpa - 0.5).abs() < 1e-3,
        "half the load: {} / {}",
        rb.peak_mpa,
        ra.peak_mpa
    );

    let out = tmp_dir("table").join("table.md");
    let o = Command::new(env!("CARGO_BIN_EXE_afem"))
        .args([
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    assert_eq!(
        table,
        std::fs::read_to_string(&out).unwrap(),
        "--out writes what is printed"
    );
    let row_a = table
        .lines()
        .find(|l| l.starts_with("| strip_full |"))
        .expect("a row per run");
    assert!(
        row_a.contains(&format!("| {:.1} at {:.3} |", ra.peak_mpa, ra.displacement_at_peak_mm)),
        "{row_a}"
    );
    let change = table
        .lines()
        .skip_while(|l| !l.starts_with("Change against `strip_full`"))
        .find(|l| l.starts_with("| strip_half |"))
        .expect("a change row for the second run");
    assert!(change.starts_with("| strip_half | -50 % |"), "{change}");
}

#[test]
fn compare_rejects_a_folder_without_a_run() {
    let empty = tmp_dir("empty");
    let o = Command::new(env!("CARGO_BIN_EXE_afem"))
        .args(["compare", empty.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("summary.json"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
