//! Invalid Ramberg–Osgood parameters are input errors (DESIGN.md 3.4, 6: configuration validated
//! once on load, typed errors, no panics).
//!
//! Reference: the allowed ranges of `[MATERIAL.shear_nonlinearity]` documented in src/config.rs
//! (τ0 > 0 MPa, α ≥ 0, 1 ≤ n ≤ 100). Through the binary, `afem check CASE.toml` with τ0 = 0,
//! α = −1 or n = 0.5 — in a material card named by `material_files` and, separately, in an inline
//! `[materials.NAME]` table — must exit with code 2 (invalid input), print a message on stderr that
//! names the field (`shear_nonlinearity.tau0`, `.alpha`, `.n`), its value and the file that holds
//! it, and must not panic. Exact (string) checks; the valid card passes with exit code 0.

use std::path::{Path, PathBuf};
use std::process::Command;

const CARD_OK: &str = r#"
[glass]
e1 = 43900.0
e2 = 15400.0
nu12 = 0.3
g12 = 4340.0

[glass.shear_nonlinearity]
tau0 = TAU0
alpha = ALPHA
n = EXPONENT
"#;

fn case_text(material: &str) -> String {
    format!(
        r#"
name = "bad_material"
{material}

[geometry]
kind = "strip"
length = 2.0
width = 1.0

[mesh]
element_size = 0.5

[[plies]]
angle_deg = 45.0
thickness = 0.127
material = "glass"

[mechanisms]
delamination = false
intra_ply_cracking = false
fibre_rupture = false

[load]
max_displacement = 0.01
increments = 2

[output]
rerun = false
"#
    )
}

fn card(tau0: &str, alpha: &str, n: &str) -> String {
    CARD_OK
        .replace("TAU0", tau0)
        .replace("ALPHA", alpha)
        .replace("EXPONENT", n)
}

fn dir(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bad_material_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `afem check` on a case; returns (exit code, stdout, stderr).
fn check(case: &Path) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_afem"))
        .arg("check")
        .arg(case)
        .output()
        .expect("afem runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The three invalid parameter sets: (tag, τ0, α, n, field, value as printed).
const BAD: [(&str, &str, &str, &str, &str, &str); 3] = [
    ("tau0", "0.0", "0.01", "6.8", "tau0", "0"),
    ("alpha", "30.0", "-1.0", "6.8", "alpha", "-1"),
    ("n", "30.0", "0.01", "0.5", "n", "0.5"),
];

fn assert_rejected(code: Option<i32>, stderr: &str, field: &str, value: &str, file: &Path) {
    println!("{field}: exit {code:?}: {}", stderr.trim());
    assert_eq!(code, Some(2), "exit code for bad `{field}`; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let named = format!("materials.glass.shear_nonlinearity.{field}`");
    assert!(stderr.contains(&named), "message does not name `{named}: {stderr}");
    assert!(
        stderr.contains(&format!("= {value} ")),
        "message does not give the value {value}: {stderr}"
    );
    let fname = file.file_name().unwrap().to_string_lossy();
    assert!(
        stderr.contains(&*fname),
        "message does not name the file {fname}: {stderr}"
    );
}

#[test]
fn valid_card_passes() {
    let d = dir("ok");
    std::fs::write(d.join("glass.toml"), card("30.0", "0.01", "6.8")).unwrap();
    let case = d.join("case.toml");
    std::fs::write(&case, case_text(r#"material_files = ["glass.toml"]"#)).unwrap();
    let (code, stdout, stderr) = check(&case);
    assert_eq!(code, Some(0), "stdout {stdout} stderr {stderr}");
    assert!(stdout.contains("case bad_material"), "{stdout}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_parameters_in_a_material_card_exit_2_naming_the_field() {
    for (tag, tau0, alpha, n, field, value) in BAD {
        let d = dir(&format!("card_{tag}"));
        let card_path = d.join("glass.toml");
        std::fs::write(&card_path, card(tau0, alpha, n)).unwrap();
        let case = d.join("case.toml");
        std::fs::write(&case, case_text(r#"material_files = ["glass.toml"]"#)).unwrap();
        let (code, _, stderr) = check(&case);
        assert_rejected(code, &stderr, field, value, &card_path);
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn bad_parameters_inline_exit_2_naming_the_field() {
    for (tag, tau0, alpha, n, field, value) in BAD {
        let d = dir(&format!("inline_{tag}"));
        // The card's tables as inline `[materials.glass]` tables of the case.
        let inline = card(tau0, alpha, n)
            .replace("[glass]", "[materials.glass]")
            .replace("[glass.", "[materials.glass.");
        let case = d.join("case.toml");
        // Inline tables must come after the top-level keys: append them at the end.
        std::fs::write(&case, format!("{}\n{inline}", case_text(""))).unwrap();
        let (code, _, stderr) = check(&case);
        assert_rejected(code, &stderr, field, value, &case);
        let _ = std::fs::remove_dir_all(&d);
    }
}
