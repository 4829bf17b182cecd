//! Side-by-side table of finished (or stopped) runs, for studies (`afem compare DIR...`): the
//! DNT measures of DESIGN.md 5.1 from each run's `summary.json` and `history.csv`, one row per
//! run, and for every run after the first the relative change of each measure against the first
//! (the reference of the study).
//!
//! Every number is read from the run's own files, as `afem validate` reads them: the strength
//! and the split, crack and wedge measures from `summary.json`, the displacement and delaminated
//! area at the peak row of `history.csv`, the secant ratio as the validation report computes it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::validate::{read_summary, secant_ratio_at_peak, summary_number, HistoryTable, ValidateError};

/// The measures of one run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunMeasures {
    /// The run's folder.
    pub dir: PathBuf,
    /// Case name (`summary.json` `case`).
    pub case: String,
    /// Configured element size le (mm).
    pub element_size_mm: f64,
    /// Peak nominal stress (MPa).
    pub peak_mpa: f64,
    /// Applied displacement U at the peak row (mm).
    pub displacement_at_peak_mm: f64,
    /// Nominal stress at which the split first exceeds 0.5 mm (MPa; 0 if never).
    pub split_initiation_mpa: f64,
    /// Nominal stress of the first split element (MPa; 0 if none).
    pub first_split_element_mpa: f64,
    /// Split length at the peak (mm).
    pub split_at_peak_mm: f64,
    /// Transverse crack density along the split at the peak (per mm).
    pub crack_density_per_mm: f64,
    /// The same, open cracks only (per mm).
    pub open_crack_density_per_mm: f64,
    /// Delaminated area (D ≥ 1) at the peak row (mm²).
    pub delaminated_at_peak_mm2: f64,
    /// Process-zone area (0 < D < 1) at the peak row (mm²).
    pub process_zone_at_peak_mm2: f64,
    /// Wedge angle at the peak (degrees).
    pub wedge_angle_deg: f64,
    /// Secant stiffness at the peak over the initial one (-).
    pub secant_ratio: f64,
    /// Largest fibre strain over delaminated interface up to the peak (-).
    pub max_fibre_strain_delaminated: f64,
    /// Largest energy-balance error (-).
    pub max_energy_error: f64,
    /// Converged increments.
    pub increments: f64,
    /// Newton iterations over the run (`summary.json`).
    pub newton_iterations: f64,
    /// Numeric factorizations over the run (`summary.json`).
    pub numeric_factorizations: f64,
    /// Wall time (s).
    pub wall_time_s: f64,
    /// `termination`.
    pub termination: String,
}

/// Reads the measures of the run in `dir`.
pub fn read_run(dir: &Path) -> Result<RunMeasures, ValidateError> {
    let (spath, s) = read_summary(dir)?;
    let num = |k: &str| summary_number(&s, k, &spath);
    let text = |k: &str| s.get(k).and_then(|v| v.as_str()).unwrap_or("").to_string();
    let hpath = dir.join("history.csv");
    let h = HistoryTable::read(&hpath)?;
    let stress = h.col("nominal_stress_mpa", &hpath)?;
    let u = h.col("applied_displacement_mm", &hpath)?;
    let (secant_ratio, ipk) = secant_ratio_at_peak(stress, u);
    let at = |name: &str| -> Result<f64, ValidateError> { Ok(h.col(name, &hpath)?.get(ipk).copied().unwrap_or(0.0)) };
    Ok(RunMeasures {
        dir: dir.to_path_buf(),
        case: text("case"),
        element_size_mm: num("element_size_mm")?,
        peak_mpa: num("ultimate_strength_mpa")?,
        displacement_at_peak_mm: at("applied_displacement_mm")?,
        split_initiation_mpa: num("split_initiation_stress_mpa")?,
        first_split_element_mpa: num("first_split_element_stress_mpa")?,
        split_at_peak_mm: num("split_length_at_peak_mm")?,
        crack_density_per_mm: num("transverse_crack_density_per_mm")?,
        open_crack_density_per_mm: num("open_transverse_crack_density_per_mm")?,
        delaminated_at_peak_mm2: at("delaminated_area_mm2")?,
        process_zone_at_peak_mm2: at("process_zone_area_mm2")?,
        wedge_angle_deg: num("delamination_wedge_angle_deg")?,
        secant_ratio,
        max_fibre_strain_delaminated: num("max_fibre_strain_in_delaminated_zone")?,
        max_energy_error: num("max_energy_balance_error")?,
        increments: num("increments")?,
        newton_iterations: num("newton_iterations")?,
        numeric_factorizations: num("numeric_factorizations")?,
        wall_time_s: num("wall_time_s")?,
        termination: text("termination"),
    })
}

/// `(value − reference)/reference` in per cent, as text; "–" when the reference is 0.
fn change(v: f64, reference: f64) -> String {
    if reference == 0.0 {
        "–".into()
    } else {
        format!("{:+.0} %", 100.0 * (v - reference) / reference)
    }
}

/// The comparison as markdown: the table of measures, then (with two runs or more) the change of
/// each against the first run.
pub fn markdown(runs: &[RunMeasures]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| run | le (mm) | peak (MPa) at U (mm) | split > 0.5 mm at (MPa; / peak) | first split element (MPa) | split at the peak (mm) | transverse cracks per mm (open) | delaminated (process zone) at the peak (mm²) | wedge angle | secant / initial | max fibre strain, delaminated zone | energy error | increments | Newton iterations | factorizations | wall time (s) | termination |"
    );
    let _ = writeln!(out, "|{}", " --- |".repeat(17));
    for r in runs {
        let frac = if r.peak_mpa > 0.0 {
            r.split_initiation_mpa / r.peak_mpa
        } else {
            0.0
        };
        let _ = writeln!(
            out,
            "| {} | {} | {:.1} at {:.3} | {:.1} ({:.2}) | {:.1} | {:.1} | {:.2} ({:.2}) | {:.1} ({:.1}) | {:.1}° | {:.3} | {:.4} | {:.2} % | {} | {} | {} | {:.0} | {} |",
            r.case,
            r.element_size_mm,
            r.peak_mpa,
            r.displacement_at_peak_mm,
            r.split_initiation_mpa,
            frac,
            r.first_split_element_mpa,
            r.split_at_peak_mm,
            r.crack_density_per_mm,
            r.open_crack_density_per_mm,
            r.delaminated_at_peak_mm2,
            r.process_zone_at_peak_mm2,
            r.wedge_angle_deg,
            r.secant_ratio,
            r.max_fibre_strain_delaminated,
            100.0 * r.max_energy_error,
            r.increments,
            r.newton_iterations,
            r.numeric_factorizations,
            r.wall_time_s,
            r.termination
        );
    }
    if let Some((first, rest)) = runs.split_first() {
        if !rest.is_empty() {
            let _ = writeln!(out, "\nChange against `{}`:\n", first.case);
            let _ = writeln!(
                out,
                "| run | peak | split > 0.5 mm at | first split element | split at the peak | transverse cracks per mm | delaminated at the peak | wedge angle | secant / initial |"
            );
            let _ = writeln!(out, "|{}", " --- |".repeat(9));
            for r in rest {
                let _ = writeln!(
                    out,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    r.case,
                    change(r.peak_mpa, first.peak_mpa),
                    change(r.split_initiation_mpa, first.split_initiation_mpa),
                    change(r.first_split_element_mpa, first.first_split_element_mpa),
                    change(r.split_at_peak_mm, first.split_at_peak_mm),
                    change(r.crack_density_per_mm, first.crack_density_per_mm),
                    change(r.delaminated_at_peak_mm2, first.delaminated_at_peak_mm2),
                    change(r.wedge_angle_deg, first.wedge_angle_deg),
                    change(r.secant_ratio, first.secant_ratio),
                );
            }
        }
    }
    out
}
