//! Reference: DESIGN.md 6 ("Configuration is plain serde data (TOML), validated once on load";
//! "Fallible operations return typed errors ... never a panic") and the CLI contract of
//! src/main.rs (exit code 2 = invalid input).
//!
//! Each case file below differs from a valid strip case by one error. `afem check` (and
//! `afem run` for some) must exit with code 2, must not panic (no "panicked" on stderr), and the
//! message must name the offending field or file. The unmodified base case must pass `check`
//! (exit 0), so the test fails if everything were rejected. Exact match of exit codes and
//! substrings; no numeric tolerance.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad_input").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn material_card() -> String {
    // Absolute path: `material_files` are resolved relative to the case file.
    afem::source_root()
        .join("assets/materials/e_glass_913.toml")
        .display()
        .to_string()
}

fn base_strip() -> String {
    format!(
        r#"name = "bad_input_base"
material_files = ["{card}"]

[geometry]
kind = "strip"
length = 4.0
width = 1.0

[mesh]
element_size = 0.25

[[plies]]
angle_deg = 90.0
thickness = 0.127
material = "e_glass_913"

[[plies]]
angle_deg = 0.0
thickness = 0.127
material = "e_glass_913"

[mechanisms]
delamination = false
intra_ply_cracking = false
shear_nonlinearity = false
fibre_rupture = false

[load]
max_displacement = 0.004
increments = 1

[output]
rerun = false
"#,
        card = material_card()
    )
}

fn base_dnt() -> String {
    format!(
        r#"name = "bad_input_dnt"
material_files = ["{card}"]

[geometry]
kind = "dnt"
width = 20.0
length = 100.0
notch_depth = 5.0
notch_angle_deg = 60.0

[mesh]
element_size = 0.5

[[plies]]
angle_deg = 90.0
thickness = 0.127
material = "e_glass_913"

[[plies]]
angle_deg = 0.0
thickness = 0.127
material = "e_glass_913"

[load]
max_displacement = 0.1
increments = 2
"#,
        card = material_card()
    )
}

/// Replaces exactly one occurrence of `from` (which must be present).
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(
        text.matches(from).count(),
        1,
        "`{from}` must occur exactly once in the base case"
    );
    text.replacen(from, to, 1)
}

fn write_case(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("case.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn afem(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_afem"))
        .args(args)
        .output()
        .expect("cannot start the afem binary")
}

/// Asserts exit code 2, no panic, and that stderr names every `needles` entry.
fn assert_rejected(what: &str, out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{what}: exit {:?}, stderr: {}", out.status.code(), stderr.trim());
    assert!(!stderr.contains("panicked"), "{what}: the program panicked:\n{stderr}");
    assert_eq!(
        out.status.code(),
        Some(2),
        "{what}: expected exit code 2, stderr:\n{stderr}"
    );
    for n in needles {
        assert!(stderr.contains(n), "{what}: the message does not name `{n}`:\n{stderr}");
    }
}

fn check_case(name: &str, text: &str, needles: &[&str]) {
    let dir = tmp_dir(name);
    let case = write_case(&dir, text);
    let out = afem(&["check", case.to_str().unwrap()]);
    assert_rejected(&format!("check {name}"), &out, needles);
}

#[test]
fn base_cases_are_valid() {
    for (name, text) in [("base_strip", base_strip()), ("base_dnt", base_dnt())] {
        let dir = tmp_dir(name);
        let case = write_case(&dir, &text);
        let out = afem(&["check", case.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{name} must be valid:\n{stderr}");
    }
}

#[test]
fn misspelled_key() {
    let text = edit(&base_strip(), "element_size = 0.25", "elemnt_size = 0.25");
    check_case("misspelled_key", &text, &["elemnt_size"]);
}

#[test]
fn negative_ply_thickness() {
    let text = edit(
        &base_strip(),
        "angle_deg = 90.0\nthickness = 0.127",
        "angle_deg = 90.0\nthickness = -0.127",
    );
    check_case("negative_thickness", &text, &["plies[0].thickness", "-0.127"]);
}

#[test]
fn negative_ply_thickness_run() {
    let text = edit(
        &base_strip(),
        "angle_deg = 90.0\nthickness = 0.127",
        "angle_deg = 90.0\nthickness = -0.127",
    );
    let dir = tmp_dir("negative_thickness_run");
    let case = write_case(&dir, &text);
    let out_dir = dir.join("out");
    let out = afem(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--quiet",
        "--no-rerun",
        "--threads",
        "1",
    ]);
    assert_rejected("run negative_thickness", &out, &["plies[0].thickness"]);
    assert!(
        !out_dir.join("history.csv").exists(),
        "an invalid case must not start a run"
    );
}

#[test]
fn poisson_ratio_not_positive_definite() {
    // ν12² ≥ E1/E2 (2.0² = 4 > 43900/15400 = 2.85): the ply stiffness is not positive definite.
    let text = edit(
        &base_strip(),
        "[geometry]",
        "[materials.bad_glass]\ne1 = 43900.0\ne2 = 15400.0\nnu12 = 2.0\ng12 = 4340.0\n\n[geometry]",
    );
    let text = edit(
        &text,
        "angle_deg = 0.0\nthickness = 0.127\nmaterial = \"e_glass_913\"",
        "angle_deg = 0.0\nthickness = 0.127\nmaterial = \"bad_glass\"",
    );
    check_case("nu12", &text, &["nu12", "bad_glass"]);
}

#[test]
fn notch_deeper_than_half_width() {
    let text = edit(&base_dnt(), "notch_depth = 5.0", "notch_depth = 12.0");
    check_case("notch_depth", &text, &["notch_depth", "12"]);
}

#[test]
fn unknown_material_name() {
    let text = edit(
        &base_strip(),
        "angle_deg = 90.0\nthickness = 0.127\nmaterial = \"e_glass_913\"",
        "angle_deg = 90.0\nthickness = 0.127\nmaterial = \"carbon_im7\"",
    );
    check_case("unknown_material", &text, &["plies[0].material", "carbon_im7"]);
}

#[test]
fn missing_material_key() {
    let text = edit(
        &base_strip(),
        "angle_deg = 90.0\nthickness = 0.127\nmaterial = \"e_glass_913\"\n",
        "angle_deg = 90.0\nthickness = 0.127\n",
    );
    check_case("missing_material_key", &text, &["material"]);
}

#[test]
fn missing_case_file() {
    let dir = tmp_dir("missing_file");
    let missing = dir.join("no_such_case.toml");
    let out = afem(&["check", missing.to_str().unwrap()]);
    assert_rejected("check missing file", &out, &["no_such_case.toml"]);
    let out = afem(&[
        "run",
        missing.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
        "--quiet",
    ]);
    assert_rejected("run missing file", &out, &["no_such_case.toml"]);
}

#[test]
fn missing_material_file() {
    let text = edit(
        &base_strip(),
        &format!("material_files = [\"{}\"]", material_card()),
        "material_files = [\"materials/no_such_card.toml\"]",
    );
    check_case("missing_material_file", &text, &["no_such_card.toml"]);
}

#[test]
fn invalid_command_line_override() {
    let dir = tmp_dir("override");
    let case = write_case(&dir, &base_strip());
    for (flag, value, field) in [
        ("--element-size", "-0.1", "mesh.element_size"),
        ("--increments", "0", "load.increments"),
        ("--max-displacement", "-1", "load.max_displacement"),
    ] {
        let out = afem(&[
            "run",
            case.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
            "--quiet",
            "--no-rerun",
            &format!("{flag}={value}"), // `=`: a leading '-' would read as a flag
        ]);
        assert_rejected(&format!("run {flag} {value}"), &out, &[field]);
    }
}

/// An element size too small for the mesh limit names `mesh.element_size`, its value, the
/// element count it would give and the limit (`afem check --set`, the same overrides as `run`);
/// the same override with a usable size passes `check`, so the rejection is the size's.
#[test]
fn element_size_beyond_the_mesh_limit() {
    let dir = tmp_dir("too_many_elements");
    let case = write_case(&dir, &base_dnt());
    let path = case.to_str().unwrap();
    let out = afem(&["check", path, "--set", "mesh.element_size=1e-5"]);
    assert_rejected(
        "check --set mesh.element_size=1e-5",
        &out,
        &[
            "mesh.element_size",
            "1e-5",
            "elements or more",
            "at most 5000000 elements",
        ],
    );
    let ok = afem(&["check", path, "--set", "mesh.element_size=0.4"]);
    let stderr = String::from_utf8_lossy(&ok.stderr);
    assert_eq!(
        ok.status.code(),
        Some(0),
        "check --set mesh.element_size=0.4:\n{stderr}"
    );
    let bad_key = afem(&["check", path, "--set", "mesh.elemnt_size=0.4"]);
    assert_rejected("check --set mesh.elemnt_size=0.4", &bad_key, &["elemnt_size"]);
}

/// Tolerances of the solver outside (0, 1) are refused naming the field, the value and the
/// range (`afem check --set`); a value inside passes, so the rejection is the value's.
#[test]
fn solver_tolerances_out_of_range() {
    let dir = tmp_dir("solver_tolerances");
    let case = write_case(&dir, &base_strip());
    for (field, value) in [
        ("solver.cascade_tolerance", "1.5"),
        ("solver.cascade_tolerance", "0"),
        ("solver.stall_tolerance", "-0.001"),
    ] {
        let out = afem(&["check", case.to_str().unwrap(), "--set", &format!("{field}={value}")]);
        assert_rejected(&format!("check --set {field}={value}"), &out, &[field, value, "(0, 1)"]);
    }
    // The dissipation-step sizes are positive energies (mJ).
    for field in ["solver.max_dissipation_step", "solver.dissipation_step"] {
        let out = afem(&["check", case.to_str().unwrap(), "--set", &format!("{field}=0")]);
        assert_rejected(&format!("check --set {field}=0"), &out, &[field, "0", "(0, "]);
        let out = afem(&["check", case.to_str().unwrap(), "--set", &format!("{field}=0.2")]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{field} = 0.2 must be valid:\n{stderr}");
    }
    for field in ["solver.cascade_tolerance", "solver.stall_tolerance"] {
        let out = afem(&["check", case.to_str().unwrap(), "--set", &format!("{field}=1e-3")]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{field} = 1e-3 must be valid:\n{stderr}");
    }
}
