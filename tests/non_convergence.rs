//! A run that cannot converge stops cleanly with its results so far (DESIGN.md 5: "non-convergence is a
//! status the load stepper acts on, never a panic"; "until then the run must stop cleanly with its
//! results so far"; CLI exit codes 0 ok, 2 input error, 3 stopped early).
//!
//! Reference: the softening cut-ply case of `assets/verification/cut_ply_delamination.toml` with
//! `solver.max_iterations = 1`, `solver.residual_tolerance = 1e-10` and
//! `load.min_increment_fraction = 0.75`. The Yang & Cox law is piecewise linear, so while no integration
//! point changes branch the tangent predictor is exact (residual at round-off) and an increment
//! converges in its one allowed iteration; the first increment in which points pass the peak traction
//! cannot reach 1e-10 within the limit (nor within a linearly convergent fallback of a few iterations,
//! which the solver may try), its half step is below the smallest allowed step, and the run must stop
//! there, long before U_max.
//! The binary is run as `afem run CASE --out DIR --threads 1 --quiet --no-rerun`.
//!
//! Checks (exact unless stated): exit code 3; `summary.json` exists, its `termination` says
//! "no convergence" and names the Newton limit, `completed` is false, `increments` equals the number of
//! `history.csv` rows; `history.csv` has the header `afem::output::HISTORY_COLUMNS`, every row has all
//! columns and parses, increments run 1, 2, …, n, U increases, the last U is short of U_max; every value equals, bit for bit (the CSV writes shortest round-trip floats),
//! the history of the same case run in-process through `afem::run::run_case`, which must report
//! `Termination::NoConvergence` after the same n increments. `attempts.csv` lists every attempt:
//! its converged rows are the history's increments (same U, bit for bit), its last row is the
//! rejected attempt that stopped the run, with the Newton limit as its failure.
//!
//! Second case: the same crippled solver with the viscous relaxation at fixed U configured
//! (`solver.viscosity = 0.6`, `solver.relaxation_steps = 65`). After the failed smallest step
//! every relaxation step is quiet (one iteration, no damage round, the load steady: the
//! stepper's "quiet" rule), and a relaxation comes to rest in its 11th, the first at the longest
//! pseudo-time step (dt = 1, 2, …, 1024 ΔU_min/U_max: `afem::pipeline::MAX_RELAXATION_DT`);
//! loading resumes at the smallest step and fails again. The run must stop after the limit, in
//! the sixth relaxation, at rest, and its termination must say that the loading attempts fail,
//! with the Newton limit, not that the relaxation does not settle (the relaxation steps counted
//! in `attempts.csv` and the summary equal the count the message gives).
//!
//! Third case: the second under dissipation control (`solver.path_following = "dissipation"`,
//! the load stepping of DESIGN.md 5: displacement control until an attempt fails, then path
//! following). A relaxation at fixed U that has come to rest resumes loading under dissipation
//! control at τ₀/16; when that resumption fails down to the smallest step, and no loading
//! increment or rupture step has converged since, the next resumption is a displacement step of ΔU_min, as at
//! the start of the run, whose failure switches to dissipation control again. Asserted from
//! `attempts.csv`, walking the attempts with that rule: every relaxation before a resumption
//! is STEPS_TO_REST converged steps; every resumption (the attempt right
//! after a relaxation step) is of the control the rule names, a displacement one to the
//! committed U plus ΔU_min bit for bit, and a rejected displacement resumption is followed by
//! dissipation-controlled attempts; both kinds occur; the termination is the second case's,
//! naming the Newton limit. The same with `solver.dissipation_from = 0` (dissipation control
//! from the start), which sets the first switch only. (Before the rule, every resumption was under dissipation control:
//! on the DNT without transverse cracks those attempts found only far roots, and the run
//! cycled for 40 minutes; README "Mechanism suppression".)

use std::path::{Path, PathBuf};
use std::process::Command;

use afem::config::CaseConfig;
use afem::output::HISTORY_COLUMNS;
use afem::pipeline::Termination;
use afem::resources::{History, Measures};
use afem::run::{run_case, RunOptions};

/// Quiet relaxation steps to rest: dt doubles from 1 to `MAX_RELAXATION_DT` = 1024 (×ΔU_min/U_max).
const STEPS_TO_REST: usize = 11;

/// The relaxation budget: six relaxations to rest, the last of which ends the run.
const RELAXATION_BUDGET: usize = 6 * STEPS_TO_REST - 1;

/// Writes the failing case into `dir` and returns its path; `solver` entries are set after the
/// crippled solver's own (and may override them).
fn write_case(dir: &Path, solver_settings: &[(&str, toml::Value)]) -> PathBuf {
    let root = afem::source_root();
    let text =
        std::fs::read_to_string(root.join("assets/verification/cut_ply_delamination.toml")).expect("asset readable");
    let mut t: toml::Table = toml::from_str(&text).expect("asset is TOML");
    let card = root.join("assets/materials/e_glass_913.toml");
    t.insert("name".into(), "cut_ply_non_convergence".into());
    t.insert(
        "material_files".into(),
        toml::Value::Array(vec![card.to_string_lossy().into_owned().into()]),
    );
    let solver = t
        .entry("solver")
        .or_insert_with(|| toml::Table::new().into())
        .as_table_mut()
        .expect("[solver] table");
    solver.insert("max_iterations".into(), 1.into());
    solver.insert("residual_tolerance".into(), 1e-10.into());
    // Plain displacement control (the case file switches to dissipation control at the first
    // failed attempt): the stop under test is the displacement stepper's.
    solver.insert("path_following".into(), "displacement".into());
    for (k, v) in solver_settings {
        solver.insert((*k).into(), v.clone());
    }
    let load = t.get_mut("load").and_then(|v| v.as_table_mut()).expect("[load] table");
    load.insert("min_increment_fraction".into(), 0.75.into());
    let path = dir.join("case.toml");
    std::fs::write(&path, toml::to_string(&t).expect("serialises")).expect("case written");
    path
}

/// Runs `afem run CASE --out OUT --threads 1 --quiet --no-rerun`, asserts that it stops early
/// (exit code 3) without a panic, and returns its `summary.json`.
fn run_stopping_early(case_path: &Path, out: &Path) -> serde_json::Value {
    let output = Command::new(env!("CARGO_BIN_EXE_afem"))
        .arg("run")
        .arg(case_path)
        .arg("--out")
        .arg(out)
        .args(["--threads", "1", "--quiet", "--no-rerun"])
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(3),
        "exit code\nstdout: {stdout}\nstderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "the binary panicked: {stderr}");
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary.json written"))
        .expect("summary.json is JSON")
}

/// `attempts.csv` of `out`: its header (checked against `afem::output::ATTEMPT_COLUMNS`) and its
/// rows, split into the header's fields (the last, the failure text, may hold commas).
fn read_attempts(out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let att = std::fs::read_to_string(out.join("attempts.csv")).expect("attempts.csv written");
    let mut lines = att.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(String::from).collect();
    assert_eq!(header, afem::output::ATTEMPT_COLUMNS.to_vec(), "attempts.csv header");
    let rows = lines
        .map(|l| l.splitn(header.len(), ',').map(String::from).collect())
        .collect();
    (header, rows)
}

/// An empty scratch directory `name` under the tests' temporary directory.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Values of the columns that the in-process history can be compared with.
fn expected(m: &Measures, column: &str) -> Option<f64> {
    Some(match column {
        "increment" => m.increment as f64,
        "applied_displacement_mm" => m.applied_displacement_mm,
        "gauge_displacement_mm" => m.gauge_displacement_mm,
        "nominal_stress_mpa" => m.nominal_stress_mpa,
        "reaction_force_n" => m.reaction_force_n,
        "delaminated_area_mm2" => m.delaminated_area_mm2,
        "process_zone_area_mm2" => m.process_zone_area_mm2,
        "dissipated_energy_mj" => m.dissipated_energy_mj,
        "external_work_mj" => m.external_work_mj,
        "stored_energy_mj" => m.stored_energy_mj,
        "delamination_energy_mj" => m.delamination_energy_mj,
        "energy_balance_error" => m.energy_balance_error,
        "newton_iterations" => m.newton_iterations as f64,
        _ => return None,
    })
}

#[test]
fn stops_with_exit_code_3_and_keeps_a_complete_history() {
    let dir = scratch_dir("non_convergence");
    let case_path = write_case(&dir, &[]);
    let out = dir.join("out");
    let summary = run_stopping_early(&case_path, &out);

    // summary.json
    let termination = summary["termination"].as_str().expect("termination string");
    assert!(termination.contains("no convergence"), "termination: {termination}");
    assert!(
        termination.contains("did not converge in 1 iterations"),
        "the reason names the Newton limit: {termination}"
    );
    assert_eq!(summary["completed"].as_bool(), Some(false));
    let increments = summary["increments"].as_u64().expect("increments") as usize;
    assert!(increments >= 10, "only {increments} increments converged");

    // history.csv
    let csv = std::fs::read_to_string(out.join("history.csv")).expect("history.csv written");
    assert!(csv.ends_with('\n'), "history.csv ends with a complete line");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header, HISTORY_COLUMNS.to_vec(), "history.csv header");
    let rows: Vec<Vec<f64>> = lines
        .enumerate()
        .map(|(k, line)| {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(
                fields.len(),
                header.len(),
                "row {}: {} fields, header has {}",
                k + 1,
                fields.len(),
                header.len()
            );
            fields
                .iter()
                .zip(&header)
                .map(|(f, h)| {
                    let v: f64 = f
                        .parse()
                        .unwrap_or_else(|_| panic!("row {}, column {h}: {f:?} is no number", k + 1));
                    assert!(v.is_finite(), "row {}, column {h}: {v}", k + 1);
                    v
                })
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), increments, "history rows = summary increments");
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (ci, cu, cn) = (
        col("increment"),
        col("applied_displacement_mm"),
        col("newton_iterations"),
    );
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[ci], (k + 1) as f64, "increments are numbered 1, 2, …");
        assert!(r[cn] >= 1.0, "row {}: at least one Newton iteration", k + 1);
        if k > 0 {
            assert!(r[cu] > rows[k - 1][cu], "U increases");
        }
    }
    let case = CaseConfig::load(&case_path).expect("written case loads");
    let last_u = rows.last().unwrap()[cu];
    assert!(last_u < case.load.max_displacement, "stopped before U_max");
    assert_eq!(
        rows.last().unwrap()[ci] as usize,
        increments,
        "the last row is the last converged increment"
    );

    // attempts.csv: every attempt of the stepper; the converged ones are the history rows (same
    // number, same U, bit for bit), the rejected ones carry their failure, and the last attempt is
    // the rejected one that stopped the run.
    let (aheader, attempts) = read_attempts(&out);
    let acol = |name: &str| aheader.iter().position(|h| *h == name).expect(name);
    let (ai, ac, au, af, actl) = (
        acol("increment"),
        acol("converged"),
        acol("applied_displacement_mm"),
        acol("failure"),
        acol("control"),
    );
    let converged: Vec<&Vec<String>> = attempts.iter().filter(|a| a[ac] == "true").collect();
    assert_eq!(converged.len(), rows.len(), "converged attempts = history rows");
    for (a, r) in converged.iter().zip(&rows) {
        assert_eq!(
            a[ai].parse::<f64>().unwrap(),
            r[ci],
            "attempt numbered as its increment"
        );
        assert_eq!(
            a[au].parse::<f64>().unwrap().to_bits(),
            r[cu].to_bits(),
            "same U as history.csv"
        );
        assert_eq!(a[af], "\"\"", "a converged attempt has no failure");
        assert_eq!(a[actl], "displacement");
    }
    let last = attempts.last().expect("attempts");
    assert_eq!(last[ac], "false", "the run stopped on a rejected attempt");
    assert_eq!(last[ai].parse::<usize>().unwrap(), increments + 1);
    assert!(
        last[af].contains("did not converge in 1 iterations"),
        "the rejected attempt names the Newton limit: {}",
        last[af]
    );

    // The same case in-process: same stop, same numbers.
    let run = run_case(&case, &RunOptions::in_memory(1), |_| {}).expect("in-process run");
    assert!(
        matches!(run.termination, Termination::NoConvergence(_)),
        "{:?}",
        run.termination
    );
    assert!(!run.summary.completed);
    let history = run.world.resource::<History>();
    assert_eq!(history.rows.len(), rows.len());
    let mut compared = 0;
    for (k, (m, r)) in history.rows.iter().zip(&rows).enumerate() {
        for (c, name) in header.iter().enumerate() {
            if let Some(v) = expected(m, name) {
                assert_eq!(
                    v.to_bits(),
                    r[c].to_bits(),
                    "row {}, column {name}: csv {} vs in-process {v}",
                    k + 1,
                    r[c]
                );
                compared += 1;
            }
        }
    }
    eprintln!(
        "stopped after {increments} increments at U = {last_u} mm ({termination}); {compared} values \
         compared bit for bit with the in-process run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_relaxation_at_rest_names_the_failing_loading_attempt() {
    let dir = scratch_dir("non_convergence_relaxation");
    let mut case = CaseConfig::load(&write_case(&dir, &[])).expect("written case loads");
    assert_eq!(
        2f64.powi(STEPS_TO_REST as i32 - 1),
        afem::pipeline::MAX_RELAXATION_DT,
        "steps to rest"
    );
    case.solver.viscosity = 0.6;
    case.solver.relaxation_steps = RELAXATION_BUDGET;
    let opts = RunOptions::in_memory(1);
    let o = run_case(&case, &opts, |_| {}).expect("the run stops cleanly");
    let Termination::NoConvergence(msg) = &o.termination else {
        panic!("expected no convergence, got {:?}", o.termination);
    };
    assert!(msg.starts_with("loading does not go on"), "{msg}");
    assert!(msg.contains("the last at rest"), "{msg}");
    assert!(
        msg.contains("did not converge in 1 iterations"),
        "names the Newton limit: {msg}"
    );
    let steps = o.summary.relaxation_steps;
    assert_eq!(steps, case.solver.relaxation_steps + 1, "relaxation steps taken");
    assert!(msg.contains(&format!("{steps} relaxation steps")), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_resumption_from_rest_is_followed_by_displacement_control() {
    check_resumptions_from_rest(None);
}

/// The same with `solver.dissipation_from = 0` (dissipation control from the start): that
/// setting makes the first switch only, so a resumption from rest under displacement control
/// is not switched back at once.
#[test]
fn a_resumption_under_displacement_control_holds_with_dissipation_from_set() {
    check_resumptions_from_rest(Some(0.0));
}

fn check_resumptions_from_rest(dissipation_from: Option<f64>) {
    let name = match dissipation_from {
        None => "non_convergence_relaxation_dissipation".to_string(),
        Some(u) => format!("non_convergence_relaxation_dissipation_from_{u}"),
    };
    let dir = scratch_dir(&name);
    let mut settings: Vec<(&str, toml::Value)> = vec![
        ("path_following", "dissipation".into()),
        ("viscosity", 0.6.into()),
        ("relaxation_steps", (RELAXATION_BUDGET as i64).into()),
    ];
    if let Some(u) = dissipation_from {
        settings.push(("dissipation_from", u.into()));
    }
    let case_path = write_case(&dir, &settings);
    let case = CaseConfig::load(&case_path).expect("written case loads");
    let out = dir.join("out");
    let summary = run_stopping_early(&case_path, &out);
    let termination = summary["termination"].as_str().expect("termination string");
    assert!(termination.contains("loading does not go on"), "{termination}");
    assert!(
        termination.contains("did not converge in 1 iterations"),
        "{termination}"
    );

    let (header, attempts) = read_attempts(&out);
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (cc, cconv, cu0, cu) = (
        col("control"),
        col("converged"),
        col("committed_displacement_mm"),
        col("applied_displacement_mm"),
    );
    let du_min = case.load.max_displacement / case.load.increments as f64 * case.load.min_increment_fraction;
    // The rule, walked along the attempts: `flag` is set by a resumption under dissipation
    // control and cleared by a converged loading increment or rupture step.
    let mut flag = false;
    let (mut by_dissipation, mut by_displacement, mut switched_again) = (0, 0, 0);
    // Consecutive relaxation steps before each resumption: every one quiet and converged, so a
    // rest takes STEPS_TO_REST of them (one, before the rest waited for the longest step).
    let mut relaxing = 0;
    for k in 1..attempts.len() {
        let (prev, a) = (&attempts[k - 1], &attempts[k]);
        if prev[cc] == "relaxation" {
            assert_eq!(prev[cconv], "true", "attempt {}: {prev:?}", k - 1);
            relaxing += 1;
        }
        // A resumption: the first attempt after a relaxation.
        let resumption = a[cc] != "relaxation" && relaxing > 0;
        if resumption {
            assert_eq!(relaxing, STEPS_TO_REST, "relaxation steps before attempt {k}");
            relaxing = 0;
        }
        if resumption && !flag {
            assert_eq!(
                a[cc], "dissipation",
                "attempt {k}, the first resumption from rest: {a:?}"
            );
            flag = true;
            by_dissipation += 1;
        } else if resumption {
            assert_eq!(
                a[cc], "displacement",
                "attempt {k}, a resumption after a failed one: {a:?}"
            );
            let committed: f64 = a[cu0].parse().expect("committed U");
            let applied: f64 = a[cu].parse().expect("applied U");
            assert_eq!(
                applied.to_bits(),
                (committed + du_min).min(case.load.max_displacement).to_bits(),
                "attempt {k}: the smallest step ΔU_min = {du_min} from U = {committed}"
            );
            by_displacement += 1;
            if a[cconv] == "false" {
                let next = attempts.get(k + 1).expect("an attempt follows the rejected one");
                assert_eq!(next[cc], "dissipation", "attempt {}: the switch again", k + 1);
                switched_again += 1;
            }
        }
        if a[cconv] == "true" && matches!(a[cc].as_str(), "dissipation" | "displacement" | "rupture") {
            flag = false;
        }
    }
    assert!(by_dissipation >= 1, "no resumption under dissipation control");
    assert!(by_displacement >= 1, "no resumption under displacement control");
    assert!(switched_again >= 1, "no switch after a resumption");
    assert!(
        by_dissipation + by_displacement >= (case.solver.relaxation_steps + 1) / STEPS_TO_REST - 1,
        "{by_dissipation} + {by_displacement} resumptions"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
