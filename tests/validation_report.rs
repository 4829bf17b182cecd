//! The validation report (`afem validate`, issue 6 item 4) of a shortened DNT run
//! (`assets/dnt_baseline.toml`, le = 0.4 mm, 8 increments to U = 0.2 mm, which is far below
//! ultimate failure).
//!
//! Reference: the targets file `assets/reference/dnt_targets.toml` and the definitions of
//! DESIGN.md 5.1. What must hold (exact, they are definitions):
//! * a run that did not reach the load drop reports the strength-dependent rows "not reached",
//!   never pass;
//! * the energy-balance row passes exactly when the summary's worst error is ≤ 1 %;
//! * the equilibrium row (reported) gives history.csv's largest relative residual and the count
//!   of increments above the case's residual tolerance;
//! * the secant-stiffness row equals (σ/U at the peak)/(σ/U at the first increment) from
//!   history.csv (to the 3 printed digits), at most 1 since damage only softens;
//! * the plots exist, are SVG documents, and hold the experimental strength band;
//! * `patterns.jsonl` has one line per increment, the last with one segment per cut element,
//!   and the three crack-pattern plots exist;
//! * a missing or short history gives an error naming the file, never a panic;
//! * the targets compiled into the binary give the same table as the repository's file.

use afem::config::CaseConfig;
use afem::run::{run_case, RunOptions};
use afem::validate::{default_targets, markdown, validate_dir, validate_dir_builtin, HistoryTable, ValidateError};

#[test]
fn report_of_a_stopped_run() {
    let path = afem::source_root().join("assets/dnt_baseline.toml");
    let mut case = CaseConfig::load(&path).unwrap();
    case.mesh.element_size = 0.4;
    case.load.max_displacement = 0.2;
    case.load.increments = 8;
    let dir = std::env::temp_dir().join(format!("afem_validation_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut opts = RunOptions::in_memory(1);
    opts.out_dir = Some(dir.clone());
    let mut o = run_case(&case, &opts, |_| {}).unwrap();
    assert!(o.termination.is_success());
    let r = validate_dir(&dir, &default_targets()).unwrap();
    assert!(!r.ultimate_failure_reached, "U = 0.2 mm is far below failure");
    // The targets compiled into the binary (what `afem run` validates against wherever it runs)
    // are the repository's file: the same table.
    let builtin = validate_dir_builtin(&dir).unwrap();
    assert_eq!(markdown(&builtin), markdown(&r));
    let row = |q: &str| {
        r.checks
            .iter()
            .find(|c| c.quantity.starts_with(q))
            .unwrap_or_else(|| panic!("row {q}"))
    };
    assert_eq!(row("ultimate strength").pass, None);
    assert_eq!(row("delamination wedge").pass, None);
    assert_eq!(row("transverse crack density").pass, None);
    let worst = o.summary.max_energy_balance_error;
    assert_eq!(row("energy balance").pass, Some(worst <= 0.01), "worst {worst}");

    let h = HistoryTable::read(&dir.join("history.csv")).unwrap();
    // The equilibrium row reports the largest relative residual of history.csv and how many
    // increments lie above the run's residual tolerance (read from its case.toml).
    let res = h.col("relative_residual", &dir).unwrap();
    let worst_res = res.iter().cloned().fold(0.0f64, f64::max);
    let tol = case.solver.residual_tolerance;
    let above = res.iter().filter(|&&r| r > tol).count();
    let eq_row = row("equilibrium of the increments");
    assert_eq!(eq_row.pass, None);
    assert!(
        eq_row.result.starts_with(&format!("{worst_res:.1e} (increment "))
            && eq_row
                .result
                .ends_with(&format!("; {above} of {} increments above {tol:e}", h.rows)),
        "{} against {worst_res:e}, {above} above {tol:e}",
        eq_row.result
    );
    let s = h.col("nominal_stress_mpa", &dir).unwrap();
    let u = h.col("applied_displacement_mm", &dir).unwrap();
    let ipk = (0..s.len()).fold(0, |b, i| if s[i] > s[b] { i } else { b });
    let ratio = (s[ipk] / u[ipk]) / (s[0] / u[0]);
    let shown = row("stress–displacement").result.clone();
    assert!(shown.starts_with(&format!("{ratio:.3}")), "{shown} vs {ratio}");
    // Damage only softens: the secant stiffness cannot exceed the initial one; by U = 0.2 mm the
    // split has started (measured 0.990).
    assert!(ratio <= 1.0 + 1e-9 && ratio > 0.95, "secant/initial {ratio}");

    let md = std::fs::read_to_string(dir.join("validation.md")).unwrap();
    assert_eq!(
        md.matches("\n| ").count(),
        r.checks.len() + 2,
        "one table row per check (+ header and rule):\n{md}"
    );
    for name in [
        "stress_displacement",
        "split_length",
        "crack_density",
        "delaminated_area",
    ] {
        let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{name}");
        assert!(svg.contains("test: "), "{name} shows a test band");
    }
    // One damage-pattern line per converged increment; its segment count is the number of cut
    // elements of the run (one cohesive segment each).
    let patterns = std::fs::read_to_string(dir.join("patterns.jsonl")).unwrap();
    assert_eq!(patterns.lines().count(), h.rows);
    let last: serde_json::Value = serde_json::from_str(patterns.lines().last().unwrap()).unwrap();
    let cut = o.world.query::<&afem::components::CutElement>().iter(&o.world).count();
    assert!(cut > 0, "the split has started by U = 0.2 mm");
    assert_eq!(last["segments"].as_array().unwrap().len(), cut);
    for pct in [25, 65, 100] {
        let svg = std::fs::read_to_string(dir.join(format!("crack_pattern_{pct}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{pct} %");
        let png = std::fs::read(dir.join(format!("crack_pattern_{pct}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{pct} %: a PNG file");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_history_names_the_file() {
    let dir = std::env::temp_dir().join(format!("afem_validation_missing_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("summary.json"), "{\"case\": \"x\", \"peak_nominal_stress_mpa\": 1.0, \"initial_modulus_mpa\": 1.0, \"termination\": \"reached U_max\", \"split_initiation_stress_mpa\": 0, \"delamination_wedge_angle_deg\": 0, \"transverse_crack_density_per_mm\": 0}").unwrap();
    let e = validate_dir(&dir, &default_targets()).unwrap_err();
    assert!(
        matches!(&e, ValidateError::Io { path, .. } if path.ends_with("history.csv")),
        "{e}"
    );
    std::fs::write(dir.join("history.csv"), "increment,nominal_stress_mpa\n1,abc\n").unwrap();
    let e = validate_dir(&dir, &default_targets()).unwrap_err();
    assert!(
        e.to_string().contains("history.csv") && e.to_string().contains("abc"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
