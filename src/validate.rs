//! Validation report of a DNT run against the test (`afem validate OUT_DIR`): reads the run's
//! `summary.json` and `history.csv` and the targets file (`assets/reference/dnt_targets.toml`),
//! prints and writes `validation.md` (quantity, target, result, pass/fail) and the plots
//! `stress_displacement.svg`, `split_length.svg`, `crack_density.svg` and `delaminated_area.svg`
//! with the target bands drawn in.
//!
//! Definitions (DESIGN.md 5.1): ultimate strength = the peak nominal stress, counted only when the
//! run ended by the load drop; split initiation = the stress at which the split first exceeds
//! 0.5 mm, as a fraction of the ultimate strength; density and wedge angle at the peak; the curve's
//! nonlinearity up to the peak = its secant modulus at the peak over the initial modulus; energy
//! balance = the largest |W − U − D| / W over the run. A run that did not reach ultimate failure
//! is reported against the targets for what it reached, with each strength-dependent quantity
//! marked "not reached".

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::plot::{Band, Plot};

/// Errors of the validation command; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file's content is not what a run writes.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// One row of the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Check {
    /// Quantity.
    pub quantity: String,
    /// Target, as text.
    pub target: String,
    /// Result, as text.
    pub result: String,
    /// Passed (None: not reached by the run, or a reported-only row).
    pub pass: Option<bool>,
    /// Reported for information, no target.
    pub reported_only: bool,
}

/// The report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ValidationReport {
    /// Case name.
    pub case: String,
    /// How the run ended.
    pub termination: String,
    /// Whether the run reached ultimate failure (the load drop).
    pub ultimate_failure_reached: bool,
    /// The rows.
    pub checks: Vec<Check>,
    /// For every failed row, what this run's own files show about it: (quantity, measured
    /// facts). Written under the table of `validation.md`.
    pub misses: Vec<(String, String)>,
}

/// The columns of `history.csv` by name.
pub struct HistoryTable {
    /// Column name → values per row.
    pub columns: HashMap<String, Vec<f64>>,
    /// Rows.
    pub rows: usize,
}

impl HistoryTable {
    /// Reads a `history.csv`.
    pub fn read(path: &Path) -> Result<Self, ValidateError> {
        let text = std::fs::read_to_string(path).map_err(|source| ValidateError::Io {
            path: path.into(),
            source,
        })?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| ValidateError::Format {
                path: path.into(),
                message: "empty file (no header)".into(),
            })?
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        let mut columns: HashMap<String, Vec<f64>> = header.iter().map(|h| (h.clone(), Vec::new())).collect();
        let mut rows = 0;
        for (k, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != header.len() {
                // A row cut short by a killed run: everything before it is kept.
                if k > 0 {
                    break;
                }
                return Err(ValidateError::Format {
                    path: path.into(),
                    message: format!("row {} has {} cells, the header {}", k + 2, cells.len(), header.len()),
                });
            }
            for (h, c) in header.iter().zip(cells) {
                let v = c.trim().parse::<f64>().map_err(|_| ValidateError::Format {
                    path: path.into(),
                    message: format!("row {}, column {h}: {c:?} is not a number", k + 2),
                })?;
                columns.get_mut(h).expect("header column").push(v);
            }
            rows += 1;
        }
        Ok(Self { columns, rows })
    }

    /// A column if the file has it (columns added in later builds are absent from older runs).
    pub fn opt_col(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(|v| v.as_slice())
    }

    /// A column, or an error naming it.
    pub fn col(&self, name: &str, path: &Path) -> Result<&[f64], ValidateError> {
        self.columns
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| ValidateError::Format {
                path: path.into(),
                message: format!("missing column {name}"),
            })
    }
}

fn range(t: &toml::Table, key: &str, path: &Path) -> Result<[f64; 2], ValidateError> {
    let v = t
        .get("targets")
        .and_then(|x| x.get(key))
        .and_then(|x| x.as_array())
        .ok_or_else(|| ValidateError::Format {
            path: path.into(),
            message: format!("targets.{key} must be a [low, high] array"),
        })?;
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    match (v.first().and_then(num), v.get(1).and_then(num)) {
        (Some(a), Some(b)) if v.len() == 2 && a <= b => Ok([a, b]),
        _ => Err(ValidateError::Format {
            path: path.into(),
            message: format!("targets.{key} must be a [low, high] array with low ≤ high"),
        }),
    }
}

/// Index of the first largest value (0 for none).
fn peak_index(values: impl Iterator<Item = f64>) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (i, v) in values.enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    best.0
}

/// The run's `summary.json` (its path and content).
pub(crate) fn read_summary(out: &Path) -> Result<(PathBuf, serde_json::Value), ValidateError> {
    let spath = out.join("summary.json");
    let stext = std::fs::read_to_string(&spath).map_err(|source| ValidateError::Io {
        path: spath.clone(),
        source,
    })?;
    let s = serde_json::from_str(&stext).map_err(|e| ValidateError::Format {
        path: spath.clone(),
        message: e.to_string(),
    })?;
    Ok((spath, s))
}

/// A number of the summary, or an error naming it and the file.
pub(crate) fn summary_number(s: &serde_json::Value, key: &str, path: &Path) -> Result<f64, ValidateError> {
    s.get(key)
        .and_then(|v| v.as_f64())
        .ok_or_else(|| ValidateError::Format {
            path: path.into(),
            message: format!("missing number {key}"),
        })
}

/// Secant stiffness σ/U at the peak of `stress` over that of the first increment (the initial
/// modulus of the summary is the same first-increment secant, divided by the modelled length),
/// and the index of the peak. 0 when there is no positive first secant.
pub(crate) fn secant_ratio_at_peak(stress: &[f64], u: &[f64]) -> (f64, usize) {
    let ipk = peak_index(stress.iter().copied());
    let k = |i: usize| if u[i] > 0.0 { stress[i] / u[i] } else { 0.0 };
    let ratio = if !stress.is_empty() && stress.len() == u.len() && k(0) > 0.0 {
        k(ipk) / k(0)
    } else {
        0.0
    };
    (ratio, ipk)
}

fn within(v: f64, r: [f64; 2]) -> bool {
    v >= r[0] && v <= r[1]
}

/// The default targets file of the repository (`assets/reference/dnt_targets.toml` under
/// [`crate::source_root`]; it need not exist where the binary runs: [`BUILTIN_TARGETS`]).
pub fn default_targets() -> PathBuf {
    crate::source_root().join(BUILTIN_TARGETS_PATH)
}

/// Where [`BUILTIN_TARGETS`] comes from, relative to the source tree.
pub const BUILTIN_TARGETS_PATH: &str = "assets/reference/dnt_targets.toml";

/// The DNT targets, compiled into the binary: a run validates itself wherever it runs (an
/// installed or copied `afem`, a moved or deleted source tree), not only beside its sources.
pub const BUILTIN_TARGETS: &str = include_str!("../assets/reference/dnt_targets.toml");

/// Builds the report of the run in `out` against the targets file `targets`, writes
/// `validation.md` and the plots into `out`, and returns the report.
pub fn validate_dir(out: &Path, targets: &Path) -> Result<ValidationReport, ValidateError> {
    let ttext = std::fs::read_to_string(targets).map_err(|source| ValidateError::Io {
        path: targets.to_path_buf(),
        source,
    })?;
    validate_dir_with(out, &ttext, targets)
}

/// [`validate_dir`] against the built-in targets ([`BUILTIN_TARGETS`]).
pub fn validate_dir_builtin(out: &Path) -> Result<ValidationReport, ValidateError> {
    validate_dir_with(out, BUILTIN_TARGETS, Path::new(BUILTIN_TARGETS_PATH))
}

/// [`validate_dir`] against targets given as TOML text; `label` names them in errors.
pub fn validate_dir_with(out: &Path, ttext: &str, label: &Path) -> Result<ValidationReport, ValidateError> {
    let tpath = label.to_path_buf();
    let t: toml::Table = toml::from_str(ttext).map_err(|e| ValidateError::Format {
        path: tpath.clone(),
        message: e.to_string(),
    })?;
    let (spath, s) = read_summary(out)?;
    let num = |k: &str| summary_number(&s, k, &spath);
    let hpath = out.join("history.csv");
    let h = HistoryTable::read(&hpath)?;
    let stress = h.col("nominal_stress_mpa", &hpath)?;
    let gauge = h.col("gauge_displacement_mm", &hpath)?;
    let split = h.col("split_length_mm", &hpath)?;
    let density = h.col("transverse_crack_density_per_mm", &hpath)?;
    let delam = h.col("delaminated_area_mm2", &hpath)?;
    let balance = h.col("energy_balance_error", &hpath)?;

    let termination = s.get("termination").and_then(|v| v.as_str()).unwrap_or("").to_string();
    let failed = termination.starts_with("ultimate failure");
    let case = s.get("case").and_then(|v| v.as_str()).unwrap_or("").to_string();
    let peak = num("peak_nominal_stress_mpa")?;
    let _ = num("initial_modulus_mpa")?;
    let mut checks = Vec::new();
    let fmt_r = |r: [f64; 2], unit: &str| format!("{}–{}{unit}", r[0], r[1]);

    let r = range(&t, "ultimate_strength_mpa", &tpath)?;
    checks.push(Check {
        quantity: "ultimate strength".into(),
        target: fmt_r(r, " MPa"),
        result: if failed {
            format!("{peak:.1} MPa")
        } else {
            format!("not reached (peak so far {peak:.1} MPa)")
        },
        pass: failed.then(|| within(peak, r)),
        reported_only: false,
    });

    let r = range(&t, "split_initiation_fraction", &tpath)?;
    let si = num("split_initiation_stress_mpa")?;
    checks.push(Check {
        quantity: "split initiation (split > 0.5 mm) / ultimate strength".into(),
        target: fmt_r(r, ""),
        result: match (si > 0.0, failed) {
            (false, _) => "no split longer than 0.5 mm".into(),
            (true, true) => format!("{si:.1} MPa / {peak:.1} MPa = {:.3}", si / peak),
            (true, false) => format!("{si:.1} MPa (strength not reached)"),
        },
        pass: if si > 0.0 && failed {
            Some(within(si / peak, r))
        } else if si > 0.0 {
            None
        } else {
            Some(false)
        },
        reported_only: false,
    });

    let decreases = split.windows(2).filter(|w| w[1] < w[0] - 1e-9).count();
    checks.push(Check {
        quantity: "split grows monotonically with load".into(),
        target: "no decrease between increments".into(),
        result: format!(
            "{} decreases over {} increments; final {:.2} mm",
            decreases,
            h.rows,
            split.last().copied().unwrap_or(0.0)
        ),
        pass: Some(decreases == 0),
        reported_only: false,
    });

    let r = range(&t, "delamination_wedge_angle_deg", &tpath)?;
    let wedge = num("delamination_wedge_angle_deg")?;
    checks.push(Check {
        quantity: "delamination wedge angle at the peak".into(),
        target: fmt_r(r, "°"),
        result: format!("{wedge:.2}°{}", if failed { "" } else { " (peak so far)" }),
        pass: failed.then(|| within(wedge, r)),
        reported_only: false,
    });

    let r = range(&t, "transverse_crack_density_per_mm", &tpath)?;
    let dens = num("transverse_crack_density_per_mm")?;
    checks.push(Check {
        quantity: "transverse crack density along the split at the peak".into(),
        target: fmt_r(r, " /mm"),
        result: format!("{dens:.2} /mm{}", if failed { "" } else { " (peak so far)" }),
        pass: failed.then(|| within(dens, r)),
        reported_only: false,
    });

    if let Some(od) = s.get("open_transverse_crack_density_per_mm").and_then(|v| v.as_f64()) {
        checks.push(Check {
            quantity: "open transverse cracks (a failed point) along the split at the peak (reported)".into(),
            target: "– (what an X-ray shows; not a target of DESIGN 5.1)".into(),
            result: format!("{od:.2} /mm"),
            pass: None,
            reported_only: true,
        });
    }

    let r = range(&t, "secant_to_initial_modulus_at_peak", &tpath)?;
    let u = h.col("applied_displacement_mm", &hpath)?;
    let (ratio, ipk) = secant_ratio_at_peak(stress, u);
    checks.push(Check {
        quantity: "stress–displacement: secant stiffness at the peak / initial".into(),
        target: fmt_r(r, ""),
        result: format!(
            "{ratio:.3} (peak at U = {:.3} mm){}",
            u.get(ipk).copied().unwrap_or(0.0),
            if failed { "" } else { ", peak so far" }
        ),
        pass: Some(within(ratio, r)),
        reported_only: false,
    });

    let r = range(&t, "max_energy_balance_error", &tpath)?;
    let worst = balance.iter().copied().fold(0.0, f64::max);
    checks.push(Check {
        quantity: "energy balance: largest (W − U − D − R)/W over the increments, in magnitude".into(),
        target: format!("≤ {:.1} %", 100.0 * r[1]),
        result: format!("{:.3} %", 100.0 * worst),
        pass: Some(within(worst, r)),
        reported_only: false,
    });
    let release = s.get("dynamic_release_mj").and_then(|v| v.as_f64()).unwrap_or(0.0);
    let share = s
        .get("dynamic_release_share_of_work")
        .and_then(|v| v.as_f64())
        .unwrap_or(0.0);
    checks.push(Check {
        quantity: "dynamic release R: what the steps at held U after an unstable failure release \
                   beyond the laws (reported)"
            .into(),
        target: "– (the kinetic energy of the drop; a quasi-static model cannot book it, so the \
                 balance in those steps is closed by R, not checked)"
            .into(),
        result: format!("{release:.2} mJ ({:.1} % of W)", 100.0 * share),
        pass: None,
        reported_only: true,
    });

    if let Some(eps) = t
        .get("targets")
        .and_then(|x| x.get("fibre_rupture_strain"))
        .and_then(|x| x.as_float())
    {
        let m = s.get("max_fibre_strain_in_delaminated_zone").and_then(|v| v.as_f64());
        checks.push(Check {
            quantity: "largest 0° fibre strain in the delaminated zone".into(),
            target: format!("< {eps} until final failure"),
            result: m.map_or("not measured".into(), |m| format!("{m:.4}")),
            pass: m.map(|m| m < eps),
            reported_only: false,
        });
    }

    // How closely the committed increments are in equilibrium: a history without the column
    // (an older run) reports nothing.
    if let Ok(res) = h.col("relative_residual", &hpath) {
        let tol = residual_tolerance(out);
        let (imax, rmax) = res
            .iter()
            .enumerate()
            .fold((0, 0.0f64), |a, (i, &r)| if r > a.1 { (i, r) } else { a });
        let above = res.iter().filter(|&&r| r > tol).count();
        checks.push(Check {
            quantity: "equilibrium of the increments: largest relative residual ‖r‖/F (reported)".into(),
            target: format!(
                "– (converged at {tol:e}; above it an increment was accepted at its best iterate, \
                 `solver.stall_tolerance`)"
            ),
            result: if res.is_empty() {
                "no increment".into()
            } else {
                format!(
                    "{rmax:.1e} (increment {}); {above} of {} increments above {tol:e}",
                    imax + 1,
                    res.len()
                )
            },
            pass: None,
            reported_only: true,
        });
    }

    // Read once: the failed zone's profile below and the crack-pattern plots at the end (whose
    // error, if the file is damaged, comes where the plots are written).
    let patterns = read_patterns(out);
    let misses = if failed {
        let le = s.get("element_size_mm").and_then(|v| v.as_f64()).unwrap_or(0.0);
        let profile = failed_width_profile(patterns.as_deref().unwrap_or(&[]), &t, ipk + 1, le);
        miss_analysis(&checks, &h, &hpath, &s, peak, ipk, &profile)?
    } else {
        Vec::new()
    };
    let report = ValidationReport {
        case,
        termination,
        ultimate_failure_reached: failed,
        checks,
        misses,
    };
    write_markdown(out, &report)?;
    write_plots(out, &t, &tpath, stress, gauge, split, density, delam)?;
    write_patterns(out, &patterns?, &t, peak)?;
    Ok(report)
}

/// `solver.residual_tolerance` of the run in `out` (its `case.toml`), else the configuration's
/// default.
fn residual_tolerance(out: &Path) -> f64 {
    std::fs::read_to_string(out.join("case.toml"))
        .ok()
        .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
        .and_then(|t| t.get("solver")?.get("residual_tolerance")?.as_float())
        .unwrap_or_else(|| crate::config::SolverConfig::default().residual_tolerance)
}

/// The report as a Markdown table.
pub fn markdown(r: &ValidationReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Validation: {}\n", r.case);
    let _ = writeln!(s, "Run: {}.\n", r.termination);
    if !r.ultimate_failure_reached {
        let _ = writeln!(
            s,
            "The run did not reach ultimate failure: quantities defined at the peak are given for the \
             largest load reached and marked \"not reached\".\n"
        );
    }
    let _ = writeln!(s, "| quantity | target | result | pass |\n| --- | --- | --- | --- |");
    for c in &r.checks {
        let p = match c.pass {
            _ if c.reported_only => "reported",
            Some(true) => "pass",
            Some(false) => "FAIL",
            None => "not reached",
        };
        let _ = writeln!(s, "| {} | {} | {} | {p} |", c.quantity, c.target, c.result);
    }
    if !r.misses.is_empty() {
        let _ = writeln!(s, "\n## The misses, measured in this run\n");
        for (q, text) in &r.misses {
            let _ = writeln!(s, "* **{q}.** {text}");
        }
    }
    let _ = writeln!(
        s,
        "\nPlots: stress_displacement.svg, split_length.svg, crack_density.svg, delaminated_area.svg; \
         crack patterns at 25, 65 and 100 % of the peak load: crack_pattern_25.svg, crack_pattern_65.svg, \
         crack_pattern_100.svg, also as PNG (from patterns.jsonl)."
    );
    s
}

/// The first stress at which `col` reaches `level` (history order), if it does.
fn stress_where(stress: &[f64], col: &[f64], level: f64) -> Option<f64> {
    stress.iter().zip(col).find(|(_, v)| **v >= level).map(|(s, _)| *s)
}

fn fmt_stress(v: Option<f64>) -> String {
    v.map_or("not reached".into(), |s| format!("{s:.0} MPa"))
}

/// The failed interface zone by x at the increment `increment` of the run's `patterns.jsonl`
/// (its `lines`, [`read_patterns`]):
/// for each column [k·le, (k+1)·le) of the failed interface elements' centroids, the largest
/// distance of their corners from the notch-tip line y = W/2 − a (the line the split runs
/// along), sorted by x. Empty without the increment, `le` or a failed element.
fn failed_width_profile(lines: &[PatternLine], t: &toml::Table, increment: usize, le: f64) -> Vec<(f64, f64)> {
    if !(le > 0.0) {
        return Vec::new();
    }
    let Some(line) = lines.iter().find(|p| p.increment == increment) else {
        return Vec::new();
    };
    let g = |k: &str, d: f64| geometry(t, k, d);
    let yt = g("width", 20.0) / 2.0 - g("notch_depth", 5.0);
    let mut cols: std::collections::BTreeMap<i64, f64> = std::collections::BTreeMap::new();
    for q in line.interfaces.iter().filter(|q| q[8] >= 2.0) {
        let xc = (q[0] + q[2] + q[4] + q[6]) / 4.0;
        let w = [q[1], q[3], q[5], q[7]]
            .iter()
            .map(|y| (y - yt).abs())
            .fold(0.0, f64::max);
        let c = cols.entry((xc / le).floor() as i64).or_insert(0.0);
        *c = c.max(w);
    }
    cols.into_iter().map(|(k, w)| (k as f64 * le, w)).collect()
}

/// The shape of the failed zone from its width profile (see [`failed_width_profile`]): its width
/// at the notch plane, where the strip one element row wide (width ≤ le) begins (after the last
/// wider column), the angle fitted over the columns before it, and how far the strip runs. Empty
/// for no profile.
fn wedge_shape(profile: &[(f64, f64)], le: f64) -> String {
    let (Some(&(x0, w0)), true) = (profile.first(), le > 0.0) else {
        return String::new();
    };
    let one_row = |w: f64| w <= le * (1.0 + 1e-9);
    let end = profile.last().map_or(x0, |p| p.0 + le);
    let mut t = format!(
        " By x (the failed interface elements of `patterns.jsonl` at the peak, their distance from \
         the notch-tip line, in columns of le = {le:.2} mm): {w0:.2} mm wide at x = {x0:.1}–{:.1} mm",
        x0 + le
    );
    // The strip: the columns after the last one wider than one element row.
    match profile.iter().rposition(|&(_, w)| !one_row(w)) {
        Some(last) if last + 1 < profile.len() => {
            let angle = crate::systems::measure::fitted_angle_deg(&profile[..=last])
                .map_or(String::new(), |a| format!(" (a fit over the columns before: {a:.1}°)"));
            t += &format!(
                ", narrowing to one element row from x = {:.1} mm on{angle}, and one row wide from there \
                 to x = {end:.1} mm.",
                profile[last + 1].0
            );
        }
        Some(_) => t += &format!(", wider than one element row to its end at x = {end:.1} mm."),
        None => t += &format!(", one element row wide all along, to x = {end:.1} mm."),
    }
    t
}

/// Facts from the run's own files for each failed row, so that a miss comes with the numbers
/// that explain it (not an interpretation): how the split grew with the load, how much of the
/// interface is failed or only softening, when the cracks came, where the curve bent, where and
/// with which sign the energy balance went wrong.
fn miss_analysis(
    checks: &[Check],
    h: &HistoryTable,
    hpath: &Path,
    s: &serde_json::Value,
    peak: f64,
    ipk: usize,
    profile: &[(f64, f64)],
) -> Result<Vec<(String, String)>, ValidateError> {
    let stress = h.col("nominal_stress_mpa", hpath)?;
    let num = |k: &str| s.get(k).and_then(|v| v.as_f64()).unwrap_or(0.0);
    let at = |name: &str| -> Result<f64, ValidateError> { Ok(h.col(name, hpath)?.get(ipk).copied().unwrap_or(0.0)) };
    let mut out = Vec::new();
    for c in checks.iter().filter(|c| c.pass == Some(false)) {
        let q = c.quantity.as_str();
        let text = if q.starts_with("ultimate strength") {
            let rup = h.col("fibre_ruptures", hpath)?;
            let first = rup.iter().position(|&n| n > 0.0);
            format!(
                "The peak is increment {} ({peak:.1} MPa). {}",
                ipk + 1,
                first.map_or("No fibre ruptured.".to_string(), |i| format!(
                    "The first fibre ruptures came in increment {} ({:.1} MPa, {:.0} elements); \
                     `ruptures.csv` lists where.",
                    i + 1,
                    stress[i],
                    rup[i]
                ))
            )
        } else if q.starts_with("split initiation") {
            let split = h.col("split_length_mm", hpath)?;
            let first = num("first_split_element_stress_mpa");
            if !(first > 0.0) && split.iter().all(|&l| l <= 0.0) {
                "No split element was inserted in the run (the split length is 0 at every increment).".to_string()
            } else {
                // The increments only see the split at their converged states: the crossing of
                // 0.5 mm lies between the last increment at or under it and the first past it.
                let past = split.iter().position(|&l| l > 0.5);
                let bracket = match past {
                    Some(i) if i > 0 => format!(
                        " The last increment before it (increment {}) had {:.2} mm at {:.1} MPa, so the \
                         split passed 0.5 mm between {:.1} and {:.1} MPa, {:.3}–{:.3} of the strength \
                         (the resolution of one load step).",
                        i,
                        split[i - 1],
                        stress[i - 1],
                        stress[i - 1],
                        stress[i],
                        stress[i - 1] / peak,
                        stress[i] / peak
                    ),
                    _ => String::new(),
                };
                // The element the split enters next (`split_tip_*`, absent from runs of builds
                // before these columns): at the first split element and before the crossing.
                let tip = match (
                    h.opt_col("split_tip_shear_stress_mpa"),
                    h.opt_col("split_tip_shear_stress_at_tip_mpa"),
                    h.opt_col("split_tip_shear_strain"),
                    h.opt_col("split_tip_plastic_shear_strain"),
                    h.opt_col("split_tip_initiation_index"),
                ) {
                    (Some(tau), Some(tau_tip), Some(g), Some(gp), Some(f)) => {
                        let state = |i: usize| {
                            format!(
                                "|τ12| = {:.1} MPa on average and {:.1} MPa at the tip point, γ12 = {:.4} \
                                 ({:.0} % of it plastic), f = {:.3}",
                                tau[i],
                                tau_tip[i],
                                g[i],
                                if g[i] > 0.0 { 100.0 * gp[i] / g[i] } else { 0.0 },
                                f[i]
                            )
                        };
                        let first_i = split.iter().position(|&l| l > 0.0);
                        let before = past.and_then(|i| i.checked_sub(1)).filter(|&i| Some(i) != first_i);
                        let mut t = String::new();
                        if let Some(i) = first_i {
                            t += &format!(
                                " Ahead of the split tip, in the 0° element the split enters next (at f ≥ 1): \
                                 at increment {} ({:.1} MPa, the first split element) {}",
                                i + 1,
                                stress[i],
                                state(i)
                            );
                            if let Some(j) = before {
                                t += &format!("; at increment {} ({:.1} MPa) {}", j + 1, stress[j], state(j));
                            }
                            t += ".";
                        }
                        t
                    }
                    _ => String::new(),
                };
                format!(
                    "The first split element came at {first:.1} MPa ({:.2} of the strength). The split \
                     reached 0.2 mm at {}, 0.5 mm at {}, 1 mm at {}, 2 mm at {} and 5 mm at {}.{bracket}{tip}",
                    first / peak,
                    fmt_stress(stress_where(stress, split, 0.2 - 1e-9)),
                    fmt_stress(stress_where(stress, split, 0.5 + 1e-9)),
                    fmt_stress(stress_where(stress, split, 1.0)),
                    fmt_stress(stress_where(stress, split, 2.0)),
                    fmt_stress(stress_where(stress, split, 5.0)),
                )
            }
        } else if q.starts_with("delamination wedge") {
            let (l, af, ap) = (
                at("split_length_mm")?,
                at("delaminated_area_mm2")?,
                at("process_zone_area_mm2")?,
            );
            let tri = |a: f64| {
                if l > 0.0 {
                    (2.0 * a / (l * l)).atan().to_degrees()
                } else {
                    0.0
                }
            };
            format!(
                "At the peak the split is {l:.2} mm long; the interface has {af:.2} mm² failed and \
                 {ap:.2} mm² in the process zone (softening, not failed). A triangle of area A along \
                 a split of length L has the angle atan(2A/L²): {:.1}° for the failed area, {:.1}° \
                 with the process zone as well. The wedge angle is fitted to the failed front.{}",
                tri(af),
                tri(af + ap),
                wedge_shape(profile, num("element_size_mm"))
            )
        } else if q.starts_with("transverse crack density") {
            let dens = h.col("transverse_crack_density_per_mm", hpath)?;
            let split = h.col("split_length_mm", hpath)?;
            let by_load: Vec<String> = [0.25, 0.5, 0.75]
                .iter()
                .filter_map(|&f| {
                    let i = (0..=ipk).find(|&i| stress[i] >= f * peak)?;
                    Some(format!(
                        "{:.0} % of the peak: {:.2} /mm along {:.1} mm",
                        100.0 * f,
                        dens[i],
                        split[i]
                    ))
                })
                .collect();
            // The spacing rule of DESIGN 3.3 against the mean spacing of the cracks crossing the
            // band along the split, in element lengths of the refined zone.
            let le = num("element_size_mm");
            let along = dens[ipk] * split[ipk];
            let spacing = if le > 0.0 && along >= 1.0 {
                format!(
                    " The {along:.0} cracks along the split are {:.2} element lengths apart on average (le = \
                     {le:.2} mm, `element_size_mm`); the spacing rule of DESIGN 3.3 lets a new crack start \
                     at most every other element, about 1/(2 le) = {:.2} /mm.",
                    split[ipk] / (along * le),
                    0.5 / le
                )
            } else {
                String::new()
            };
            format!(
                "At the peak: {:.0} transverse cracks, {:.0} of them open (a failed point), {:.2} /mm \
                 along {:.1} mm of split. Earlier, at {}.{spacing}",
                at("transverse_cracks")?,
                at("open_transverse_cracks")?,
                dens[ipk],
                split[ipk],
                by_load.join("; at ")
            )
        } else if q.starts_with("stress–displacement") {
            let u = h.col("applied_displacement_mm", hpath)?;
            let k0 = if u[0] > 0.0 { stress[0] / u[0] } else { 0.0 };
            let ratio: Vec<f64> = stress
                .iter()
                .zip(u)
                .map(|(s, u)| if *u > 0.0 && k0 > 0.0 { 1.0 - s / u / k0 } else { 0.0 })
                .collect();
            let d = num("viscous_energy_mj");
            let (pl, cr, de) = (
                at("plastic_energy_mj")?,
                at("crack_energy_mj")?,
                at("delamination_energy_mj")?,
            );
            format!(
                "The secant stiffness fell below 0.95 of the initial at {}, 0.9 at {} and 0.85 \
                 at {}. Dissipated by the peak: plastic {pl:.1} mJ, cracks {cr:.1} mJ, \
                 delamination {de:.1} mJ (viscous term, whole run: {d:.2} mJ).",
                fmt_stress(stress_where(stress, &ratio, 0.05)),
                fmt_stress(stress_where(stress, &ratio, 0.10)),
                fmt_stress(stress_where(stress, &ratio, 0.15)),
            )
        } else if q.starts_with("energy balance") {
            let w = h.col("external_work_mj", hpath)?;
            let u = h.col("stored_energy_mj", hpath)?;
            let d = h.col("dissipated_energy_mj", hpath)?;
            let r = h.col("dynamic_release_mj", hpath)?;
            let b = h.col("energy_balance_error", hpath)?;
            let worst = (0..b.len()).fold(0, |m, i| if b[i] > b[m] { i } else { m });
            let gap = w[worst] - u[worst] - d[worst] - r[worst];
            let over: Vec<usize> = (0..b.len()).filter(|&i| b[i] > 0.01).collect();
            format!(
                "Largest at increment {} ({:.1} MPa): W − U − D − R = {gap:+.3} mJ of W = {:.2} mJ, \
                 {}. {} increments are above 1 %{}.",
                worst + 1,
                stress[worst],
                w[worst],
                if gap > 0.0 {
                    "work that no law booked (released in the jumps of cracks and failing points)"
                } else {
                    "more booked than the work done (energy created: a ledger inconsistency)"
                },
                over.len(),
                over.first().map_or(String::new(), |&i| format!(
                    ", the first at increment {} ({:.1} MPa)",
                    i + 1,
                    stress[i]
                ))
            )
        } else {
            continue;
        };
        out.push((q.to_string(), text));
    }
    Ok(out)
}

fn write(path: PathBuf, text: &str) -> Result<(), ValidateError> {
    std::fs::write(&path, text).map_err(|source| ValidateError::Io { path, source })
}

fn write_markdown(out: &Path, r: &ValidationReport) -> Result<(), ValidateError> {
    write(out.join("validation.md"), &markdown(r))
}

#[allow(clippy::too_many_arguments)]
fn write_plots(
    out: &Path,
    t: &toml::Table,
    tpath: &Path,
    stress: &[f64],
    gauge: &[f64],
    split: &[f64],
    density: &[f64],
    delam: &[f64],
) -> Result<(), ValidateError> {
    let strength = range(t, "ultimate_strength_mpa", tpath)?;
    let init = range(t, "split_initiation_fraction", tpath)?;
    let dens = range(t, "transverse_crack_density_per_mm", tpath)?;
    let pts = |x: &[f64], y: &[f64]| -> Vec<[f64; 2]> {
        std::iter::once([0.0, 0.0])
            .chain(x.iter().zip(y).map(|(a, b)| [*a, *b]))
            .collect()
    };
    let blue = "#1f5fbf".to_string();
    let strength_band = Band::Y(strength[0], strength[1], "test: ultimate strength".into());
    let plots = [
        (
            "stress_displacement.svg",
            Plot {
                title: "Nominal stress against gauge displacement".into(),
                x_label: "gauge displacement (mm)".into(),
                y_label: "nominal stress (MPa)".into(),
                series: vec![("afem".into(), blue.clone(), pts(gauge, stress))],
                bands: vec![strength_band],
            },
        ),
        (
            "split_length.svg",
            Plot {
                title: "Split length against nominal stress".into(),
                x_label: "nominal stress (MPa)".into(),
                y_label: "split length (mm)".into(),
                series: vec![("afem".into(), blue.clone(), pts(stress, split))],
                bands: vec![
                    Band::X(
                        init[0] * strength[0],
                        init[1] * strength[1],
                        "test: split initiation".into(),
                    ),
                    Band::X(strength[0], strength[1], "test: strength".into()),
                ],
            },
        ),
        (
            "crack_density.svg",
            Plot {
                title: "Transverse crack density along the split".into(),
                x_label: "nominal stress (MPa)".into(),
                y_label: "cracks per mm of split".into(),
                series: vec![("afem".into(), blue.clone(), pts(stress, density))],
                bands: vec![
                    Band::Y(dens[0], dens[1], "target at the peak".into()),
                    Band::X(strength[0], strength[1], "test: strength".into()),
                ],
            },
        ),
        (
            "delaminated_area.svg",
            Plot {
                title: "Delaminated area (D ≥ 1)".into(),
                x_label: "nominal stress (MPa)".into(),
                y_label: "area (mm²)".into(),
                series: vec![("afem".into(), blue, pts(stress, delam))],
                bands: vec![Band::X(strength[0], strength[1], "test: strength".into())],
            },
        ),
    ];
    for (name, p) in plots {
        write(out.join(name), &p.to_svg())?;
    }
    Ok(())
}

/// The lines of the run's `patterns.jsonl` (none when the run wrote none; a last line cut short
/// by a killed run ends the file; any other bad line is an error naming it).
fn read_patterns(out: &Path) -> Result<Vec<PatternLine>, ValidateError> {
    let path = out.join("patterns.jsonl");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(Vec::new());
    };
    let mut lines = Vec::new();
    let count = text.lines().count();
    for (k, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<PatternLine>(l) {
            Ok(p) => lines.push(p),
            Err(_) if k + 1 == count => break,
            Err(e) => {
                return Err(ValidateError::Format {
                    path,
                    message: format!("line {}: {e}", k + 1),
                })
            }
        }
    }
    Ok(lines)
}

/// A number of the targets table's `[geometry]`, or `d`.
fn geometry(t: &toml::Table, key: &str, d: f64) -> f64 {
    t.get("geometry")
        .and_then(|x| x.get(key))
        .and_then(|x| x.as_float())
        .unwrap_or(d)
}

/// One increment of `patterns.jsonl`.
#[derive(serde::Deserialize)]
struct PatternLine {
    increment: usize,
    stress: f64,
    segments: Vec<[f64; 7]>,
    interfaces: Vec<[f64; 9]>,
}

/// Crack-pattern plots at 25, 65 and 100 % of the peak load: for each fraction the last
/// increment up to the peak whose stress does not exceed it. Two panels (ply 0 and ply 1) of
/// the notch region; segments coloured by kind (transverse blue, splitting red, off-axis green),
/// faded while their damage is below 1; interfaces drawn under both panels (delaminated dark grey,
/// process zone light grey). Silently skipped when the run wrote no `patterns.jsonl`.
fn write_patterns(out: &Path, lines: &[PatternLine], t: &toml::Table, peak: f64) -> Result<(), ValidateError> {
    if lines.is_empty() {
        return Ok(());
    }
    let g = |k: &str, d: f64| geometry(t, k, d);
    let (w, a, ang) = (g("width", 20.0), g("notch_depth", 5.0), g("notch_angle_deg", 60.0));
    let ipk = peak_index(lines.iter().map(|l| l.stress));
    for pct in [25usize, 65, 100] {
        let target = peak * pct as f64 / 100.0;
        let pick = (0..=ipk)
            .rev()
            .find(|&i| lines[i].stress <= target * (1.0 + 1e-12))
            .unwrap_or(0);
        let scene = pattern_scene(&lines[pick], pct, w / 2.0, a, ang);
        write(out.join(format!("crack_pattern_{pct}.svg")), &scene.to_svg())?;
        let png = out.join(format!("crack_pattern_{pct}.png"));
        scene
            .to_canvas()
            .save_png(&png)
            .map_err(|source| ValidateError::Io { path: png, source })?;
    }
    Ok(())
}

/// A drawing in pixel coordinates (y down), rendered both as SVG (with its text) and as PNG
/// (shapes only).
struct Scene {
    width: f64,
    height: f64,
    /// Filled polygons, outlines (stroked polygons), line segments (a, b, width, paint), texts.
    fills: Vec<(Vec<[f64; 2]>, Paint)>,
    outlines: Vec<Vec<[f64; 2]>>,
    lines: Vec<([f64; 2], [f64; 2], f64, Paint)>,
    texts: Vec<([f64; 2], f64, String)>,
}

use crate::raster::{Canvas, Paint};

fn hex(p: Paint) -> String {
    format!("#{:02x}{:02x}{:02x}", p.rgb[0], p.rgb[1], p.rgb[2])
}

impl Scene {
    fn to_svg(&self) -> String {
        let pts = |v: &[[f64; 2]]| {
            v.iter()
                .map(|q| format!("{:.1},{:.1}", q[0], q[1]))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#,
            self.width, self.height
        );
        for (poly, p) in &self.fills {
            let _ = writeln!(
                s,
                r#"<polygon points="{}" fill="{}" fill-opacity="{:.2}"/>"#,
                pts(poly),
                hex(*p),
                p.alpha
            );
        }
        for poly in &self.outlines {
            let _ = writeln!(s, r#"<polygon points="{}" fill="none" stroke="black"/>"#, pts(poly));
        }
        for (a, b, w, p) in &self.lines {
            let _ = writeln!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-opacity="{:.2}" stroke-width="{w}"/>"#,
                a[0],
                a[1],
                b[0],
                b[1],
                hex(*p),
                p.alpha
            );
        }
        for (at, size, text) in &self.texts {
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" font-size="{size}">{}</text>"#,
                at[0],
                at[1],
                esc_xml(text)
            );
        }
        s.push_str("</svg>\n");
        s
    }

    fn to_canvas(&self) -> Canvas {
        let mut c = Canvas::new(self.width.ceil() as usize, self.height.ceil() as usize);
        for (poly, p) in &self.fills {
            c.fill_convex(poly, *p);
        }
        let black = Paint {
            rgb: [0, 0, 0],
            alpha: 1.0,
        };
        for poly in &self.outlines {
            for i in 0..poly.len() {
                c.line(poly[i], poly[(i + 1) % poly.len()], 1.0, black);
            }
        }
        for (a, b, w, p) in &self.lines {
            c.line(*a, *b, *w, *p);
        }
        c
    }
}

fn esc_xml(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The crack pattern of one increment: two panels (ply 0 and ply 1) of the notch region; segments
/// coloured by kind (transverse blue, splitting red, off-axis green), faded while their damage is
/// below 1; interfaces under both panels (delaminated dark grey, process zone light grey).
fn pattern_scene(p: &PatternLine, pct: usize, half_w: f64, a: f64, angle_deg: f64) -> Scene {
    // Window: x from 0 to past the farthest damage (at least 10 mm), y over the half width.
    let mut xmax: f64 = 10.0;
    for s in &p.segments {
        xmax = xmax.max(s[2] + 1.0).max(s[4] + 1.0);
    }
    for q in &p.interfaces {
        xmax = xmax.max(q[0] + 1.0);
    }
    let xmax = xmax.min(50.0);
    let scale = 420.0 / xmax.max(half_w);
    let (pw, ph) = (xmax * scale, half_w * scale);
    let (m, gap, top) = (30.0, 40.0, 50.0);
    let mut scene = Scene {
        width: 2.0 * pw + gap + 2.0 * m,
        height: ph + top + 50.0,
        fills: Vec::new(),
        outlines: Vec::new(),
        lines: Vec::new(),
        texts: Vec::new(),
    };
    scene.texts.push((
        [m, 20.0],
        14.0,
        format!(
            "Damage at {pct} % of the peak load: increment {}, {:.1} MPa",
            p.increment, p.stress
        ),
    ));
    let tip_y = half_w - a;
    let flank_x = a * (0.5 * angle_deg).to_radians().tan();
    for panel in 0..2usize {
        let ox = m + panel as f64 * (pw + gap);
        let px = |x: f64, y: f64| [ox + x * scale, top + ph - y * scale];
        scene.texts.push(([ox, top - 8.0], 12.0, format!("ply {panel}")));
        for q in &p.interfaces {
            let grey = if q[8] >= 2.0 { 85 } else { 204 };
            let poly = (0..4).map(|k| px(q[2 * k], q[2 * k + 1])).collect();
            scene.fills.push((
                poly,
                Paint {
                    rgb: [grey; 3],
                    alpha: 1.0,
                },
            ));
        }
        // Outline with the notch: (0,0) → (xmax,0) → (xmax,W/2) → (flank_x,W/2) → tip → (0,0).
        scene.outlines.push(vec![
            px(0.0, 0.0),
            px(xmax, 0.0),
            px(xmax, half_w),
            px(flank_x, half_w),
            px(0.0, tip_y),
        ]);
        for seg in p.segments.iter().filter(|g| g[0] as usize == panel) {
            let rgb = match seg[1] as u8 {
                0 => [0x1f, 0x5f, 0xbf],
                1 => [0xd6, 0x27, 0x28],
                _ => [0x2c, 0xa0, 0x2c],
            };
            let alpha = 0.35 + 0.65 * seg[6].clamp(0.0, 1.0);
            scene
                .lines
                .push((px(seg[2], seg[3]), px(seg[4], seg[5]), 2.0, Paint { rgb, alpha }));
        }
    }
    let h = scene.height;
    scene.texts.push((
        [m, h - 26.0],
        12.0,
        format!("x along the load from the notch plane, 0–{xmax:.1} mm; y 0–{half_w} mm (symmetry planes at left and bottom)."),
    ));
    scene.texts.push((
        [m, h - 10.0],
        12.0,
        "Cracks: blue transverse, red splitting, green off-axis (faded while D is below 1). Interface: dark grey delaminated, light grey process zone.".into(),
    ));
    scene
}

#[cfg(test)]
mod tests {
    //! The miss analysis reads the numbers it reports from the history: checked on a crafted
    //! three-row history whose answers are known by hand (exact arithmetic, printed rounding).
    use super::*;

    fn table(cols: &[(&str, [f64; 3])]) -> HistoryTable {
        HistoryTable {
            columns: cols.iter().map(|(k, v)| (k.to_string(), v.to_vec())).collect(),
            rows: 3,
        }
    }

    /// The misses of a three-row history whose peak (250 MPa) is its last row.
    fn misses(checks: &[Check], h: &HistoryTable, s: &serde_json::Value) -> Vec<(String, String)> {
        miss_analysis(checks, h, Path::new("history.csv"), s, 250.0, 2, &[]).unwrap()
    }

    fn failed(quantity: &str) -> Check {
        Check {
            quantity: quantity.into(),
            target: String::new(),
            result: String::new(),
            pass: Some(false),
            reported_only: false,
        }
    }

    #[test]
    fn misses_report_the_history_numbers() {
        let h = table(&[
            ("nominal_stress_mpa", [100.0, 200.0, 250.0]),
            ("external_work_mj", [1.0, 2.0, 4.0]),
            ("stored_energy_mj", [0.9, 1.5, 2.0]),
            ("dissipated_energy_mj", [0.1, 0.6, 2.2]),
            ("dynamic_release_mj", [0.0; 3]),
            ("energy_balance_error", [0.0, 0.05, 0.05]),
            ("split_length_mm", [0.0, 4.0, 10.0]),
            ("delaminated_area_mm2", [0.0, 0.5, 2.0]),
            ("process_zone_area_mm2", [0.0, 1.0, 3.0]),
        ]);
        let checks = [
            failed("energy balance: largest"),
            failed("delamination wedge angle at the peak"),
            Check {
                pass: Some(true),
                ..failed("energy balance: a passing row")
            },
        ];
        let s = serde_json::json!({});
        let m = misses(&checks, &h, &s);
        assert_eq!(m.len(), 2, "only the failed rows: {m:?}");
        let balance = &m[0].1;
        // Gaps W − U − D − R: 0, −0.1, −0.2 mJ; the first largest relative error is row 2.
        assert!(balance.contains("increment 2 (200.0 MPa)"), "{balance}");
        assert!(balance.contains("-0.100 mJ of W = 2.00 mJ"), "{balance}");
        assert!(balance.contains("energy created"), "{balance}");
        assert!(
            balance.contains("2 increments are above 1 %, the first at increment 2"),
            "{balance}"
        );
        // atan(2·2/10²) = 2.29°, atan(2·5/10²) = 5.71°.
        let wedge = &m[1].1;
        assert!(
            wedge.contains("2.00 mm² failed") && wedge.contains("3.00 mm² in the process zone"),
            "{wedge}"
        );
        assert!(
            wedge.contains("2.3° for the failed area, 5.7° with the process zone"),
            "{wedge}"
        );
    }

    /// The split-initiation miss quotes the element the split enters next (`split_tip_*`) at the
    /// first split element and at the last increment before the 0.5 mm crossing, with the plastic
    /// share γp/γ12 (0.02/0.04 = 50 %); a history without those columns (an earlier build's run)
    /// gets the rest of the text without them.
    #[test]
    fn the_split_miss_quotes_the_split_tip_state() {
        let mut cols = vec![
            ("nominal_stress_mpa", [100.0, 200.0, 250.0]),
            ("split_length_mm", [0.3, 0.45, 0.7]),
        ];
        let s = serde_json::json!({ "first_split_element_stress_mpa": 100.0 });
        let without = misses(&[failed("split initiation (split > 0.5 mm)")], &table(&cols), &s);
        assert!(!without[0].1.contains("Ahead of the split tip"), "{}", without[0].1);
        cols.extend([
            ("split_tip_shear_stress_mpa", [60.0, 70.0, 72.0]),
            ("split_tip_shear_stress_at_tip_mpa", [70.0, 79.0, 80.0]),
            ("split_tip_shear_strain", [0.02, 0.04, 0.05]),
            ("split_tip_plastic_shear_strain", [0.006, 0.02, 0.03]),
            ("split_tip_initiation_index", [0.8, 0.99, 0.97]),
        ]);
        let with = misses(&[failed("split initiation (split > 0.5 mm)")], &table(&cols), &s);
        let t = &with[0].1;
        assert!(
            t.contains("at increment 1 (100.0 MPa, the first split element) |τ12| = 60.0 MPa on average and 70.0 MPa at the tip point, γ12 = 0.0200 (30 % of it plastic), f = 0.800"),
            "{t}"
        );
        assert!(
            t.contains("at increment 2 (200.0 MPa) |τ12| = 70.0 MPa on average and 79.0 MPa at the tip point, γ12 = 0.0400 (50 % of it plastic), f = 0.990."),
            "{t}"
        );
    }

    /// The failed zone's shape from its width profile: a wedge over the columns wider than one
    /// element row (widths 1.0, 0.8, 0.6, 0.4 mm at x = 0, 0.2, 0.4, 0.6: slope −1, 45°), then a
    /// strip one row wide (0.2 mm) to x = 1.2 mm; no profile, no sentence.
    #[test]
    fn the_wedge_shape_is_read_off_the_width_profile() {
        let p = [(0.0, 1.0), (0.2, 0.8), (0.4, 0.6), (0.6, 0.4), (0.8, 0.2), (1.0, 0.2)];
        let t = wedge_shape(&p, 0.2);
        assert!(t.contains("1.00 mm wide at x = 0.0–0.2 mm"), "{t}");
        assert!(
            t.contains("narrowing to one element row from x = 0.8 mm on (a fit over the columns before: 45.0°), and one row wide from there to x = 1.2 mm."),
            "{t}"
        );
        assert_eq!(wedge_shape(&[], 0.2), "");
        let wide = wedge_shape(&[(0.0, 0.6), (0.2, 0.4)], 0.2);
        assert!(
            wide.ends_with("wider than one element row to its end at x = 0.4 mm."),
            "{wide}"
        );
        // A narrow column inside the wedge does not end it: the strip starts after the last wide one.
        let dip = wedge_shape(&[(0.0, 0.8), (0.2, 0.2), (0.4, 0.6), (0.6, 0.2)], 0.2);
        assert!(dip.contains("one element row from x = 0.6 mm on"), "{dip}");
    }

    /// The width profile is read off the requested increment of `patterns.jsonl`: failed
    /// interface elements only (state 2, not the process zone's 1), by the column of their
    /// centroid, as the largest corner distance from y = W/2 − a (here 10 − 5 = 5 mm).
    #[test]
    fn the_width_profile_comes_from_the_failed_interface_elements() {
        let dir = std::env::temp_dir().join(format!("afem_profile_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let quad =
            |x0: f64, x1: f64, y0: f64, y1: f64, st: u8| format!("[{x0},{y0},{x1},{y0},{x1},{y1},{x0},{y1},{st}]");
        let line = |inc: usize, q: &[String]| {
            format!(
                r#"{{"increment":{inc},"stress":1.0,"segments":[],"interfaces":[{}]}}"#,
                q.join(",")
            )
        };
        let text = [
            line(1, &[quad(0.0, 0.2, 3.0, 5.0, 2)]),
            line(
                2,
                &[
                    quad(0.0, 0.2, 4.0, 5.0, 2),
                    quad(0.0, 0.2, 3.0, 4.0, 1),
                    quad(0.2, 0.4, 4.8, 5.0, 2),
                    quad(0.2, 0.4, 5.0, 5.2, 2),
                ],
            ),
        ]
        .join("\n");
        std::fs::write(dir.join("patterns.jsonl"), text).unwrap();
        let t: toml::Table = toml::from_str("[geometry]\nwidth = 20.0\nnotch_depth = 5.0").unwrap();
        let lines = read_patterns(&dir).unwrap();
        let p = failed_width_profile(&lines, &t, 2, 0.2);
        assert_eq!(p.len(), 2, "{p:?}");
        assert!((p[0].0 - 0.0).abs() < 1e-12 && (p[0].1 - 1.0).abs() < 1e-12, "{p:?}");
        assert!((p[1].0 - 0.2).abs() < 1e-12 && (p[1].1 - 0.2).abs() < 1e-12, "{p:?}");
        assert!(failed_width_profile(&lines, &t, 3, 0.2).is_empty(), "no such increment");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The density miss states the cracks' mean spacing in element lengths against the spacing
    /// rule of DESIGN 3.3: 2.4 /mm along 10 mm is 24 cracks, 10/(24 · 0.2) = 2.08 element lengths
    /// apart, and the rule's density 1/(2 le) = 2.50 /mm; without `element_size_mm` the sentence
    /// is left out.
    #[test]
    fn the_density_miss_states_the_spacing_in_elements() {
        let h = table(&[
            ("nominal_stress_mpa", [100.0, 200.0, 250.0]),
            ("split_length_mm", [0.0, 4.0, 10.0]),
            ("transverse_crack_density_per_mm", [0.0, 2.5, 2.4]),
            ("transverse_cracks", [0.0, 10.0, 30.0]),
            ("open_transverse_cracks", [0.0, 5.0, 20.0]),
        ]);
        let checks = [failed("transverse crack density along the split at the peak")];
        let s = serde_json::json!({"element_size_mm": 0.2});
        let m = misses(&checks, &h, &s);
        let text = &m[0].1;
        assert!(text.contains("2.40 /mm along 10.0 mm of split"), "{text}");
        assert!(
            text.contains("The 24 cracks along the split are 2.08 element lengths apart"),
            "{text}"
        );
        assert!(text.contains("1/(2 le) = 2.50 /mm"), "{text}");
        let none = misses(&checks, &h, &serde_json::json!({}));
        assert!(!none[0].1.contains("element lengths"), "{}", none[0].1);
    }

    /// A run without any split element says so instead of quoting a first split at 0 MPa.
    #[test]
    fn the_split_miss_of_a_run_without_splits() {
        let h = table(&[
            ("nominal_stress_mpa", [100.0, 200.0, 250.0]),
            ("split_length_mm", [0.0, 0.0, 0.0]),
        ]);
        let checks = [failed("split initiation (split > 0.5 mm) / ultimate strength")];
        let m = misses(&checks, &h, &serde_json::json!({}));
        assert!(m[0].1.starts_with("No split element was inserted"), "{}", m[0].1);
        let h = table(&[
            ("nominal_stress_mpa", [100.0, 200.0, 250.0]),
            ("split_length_mm", [0.0, 0.4, 0.6]),
        ]);
        let s = serde_json::json!({"first_split_element_stress_mpa": 150.0});
        let m = misses(&checks, &h, &s);
        assert!(
            m[0].1.contains("came at 150.0 MPa (0.60 of the strength)"),
            "{}",
            m[0].1
        );
        assert!(m[0].1.contains("0.5 mm at 250 MPa"), "{}", m[0].1);
        // The crossing of 0.5 mm is bracketed by the increments on either side of it.
        assert!(
            m[0].1.contains("(increment 2) had 0.40 mm at 200.0 MPa, so the split passed 0.5 mm between 200.0 and 250.0 MPa, 0.800–1.000 of the strength"),
            "{}",
            m[0].1
        );
    }
}
