//! Output sinks: `history.csv` (one flushed row per converged increment, so an interrupted run
//! keeps everything computed) and `summary.json`.

use bevy_ecs::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::resources::Measures;

/// The columns of `history.csv`, in order.
pub const HISTORY_COLUMNS: [&str; 29] = [
    "increment",
    "applied_displacement_mm",
    "gauge_displacement_mm",
    "nominal_stress_mpa",
    "reaction_force_n",
    "split_length_mm",
    "transverse_cracks",
    "transverse_crack_density_per_mm",
    "delaminated_area_mm2",
    "delamination_angle_deg",
    "fibre_ruptures",
    "dissipated_energy_mj",
    "external_work_mj",
    "newton_iterations",
    "wall_time_s",
    "stored_energy_mj",
    "delamination_energy_mj",
    "plastic_energy_mj",
    "crack_energy_mj",
    "energy_balance_error",
    "process_zone_area_mm2",
    "nominal_strain_x",
    "nominal_strain_y",
    "damage_rounds",
    "rupture_energy_mj",
    "relative_residual",
    "viscous_energy_mj",
    "open_transverse_cracks",
    "open_transverse_crack_density_per_mm",
];

/// Formats one history row (floats in shortest round-trip form, so rows are bit-exact).
pub fn history_row(m: &Measures, rounds: usize) -> String {
    let v: [String; 29] = [
        m.increment.to_string(),
        format!("{:e}", m.applied_displacement_mm),
        format!("{:e}", m.gauge_displacement_mm),
        format!("{:e}", m.nominal_stress_mpa),
        format!("{:e}", m.reaction_force_n),
        format!("{:e}", m.split_length_mm),
        m.transverse_cracks.to_string(),
        format!("{:e}", m.transverse_crack_density_per_mm),
        format!("{:e}", m.delaminated_area_mm2),
        format!("{:e}", m.delamination_angle_deg),
        m.fibre_ruptures.to_string(),
        format!("{:e}", m.dissipated_energy_mj),
        format!("{:e}", m.external_work_mj),
        m.newton_iterations.to_string(),
        format!("{:.3}", m.wall_time_s),
        format!("{:e}", m.stored_energy_mj),
        format!("{:e}", m.delamination_energy_mj),
        format!("{:e}", m.plastic_energy_mj),
        format!("{:e}", m.crack_energy_mj),
        format!("{:e}", m.energy_balance_error),
        format!("{:e}", m.process_zone_area_mm2),
        format!("{:e}", m.nominal_strain_x),
        format!("{:e}", m.nominal_strain_y),
        rounds.to_string(),
        format!("{:e}", m.rupture_energy_mj),
        format!("{:e}", m.relative_residual),
        format!("{:e}", m.viscous_energy_mj),
        m.open_transverse_cracks.to_string(),
        format!("{:e}", m.open_transverse_crack_density_per_mm),
    ];
    v.join(",")
}

/// The CSV sink (absent when the run writes no files).
#[derive(Resource, Default)]
pub struct CsvSink {
    /// Open file.
    pub file: Option<std::fs::File>,
    /// Path.
    pub path: PathBuf,
}

impl CsvSink {
    /// Creates `dir/history.csv` and writes the header.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let path = dir.join("history.csv");
        let mut file = std::fs::File::create(&path)?;
        writeln!(file, "{}", HISTORY_COLUMNS.join(","))?;
        file.flush()?;
        Ok(Self { file: Some(file), path })
    }

    /// Appends one row and flushes it to the OS.
    pub fn write_row(&mut self, row: &str) -> std::io::Result<()> {
        if let Some(f) = self.file.as_mut() {
            writeln!(f, "{row}")?;
            f.flush()?;
        }
        Ok(())
    }
}

/// `patterns.jsonl`: one JSON line per converged increment with the damage pattern, for the crack
/// pattern plots of the validation report. Each line:
/// `{"increment": n, "stress": σ (MPa), "segments": [[ply, kind, ax, ay, bx, by, D], ...],
/// "interfaces": [[x0, y0, x1, y1, x2, y2, x3, y3, state], ...]}` with kind 0 transverse,
/// 1 splitting, 2 off-axis; D the largest cohesive failure index of the segment; interface state
/// 2 for an element with a failed point (delaminated), 1 for one with 0 < D < 1 (process zone);
/// intact interface elements are left out.
#[derive(Resource, Default)]
pub struct PatternSink {
    /// Open file.
    pub file: Option<std::fs::File>,
    /// Path.
    pub path: PathBuf,
}

impl PatternSink {
    /// Creates `dir/patterns.jsonl`.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let path = dir.join("patterns.jsonl");
        let file = std::fs::File::create(&path)?;
        Ok(Self { file: Some(file), path })
    }

    /// Appends one line and flushes it.
    pub fn write_line(&mut self, line: &str) -> std::io::Result<()> {
        if let Some(f) = self.file.as_mut() {
            writeln!(f, "{line}")?;
            f.flush()?;
        }
        Ok(())
    }
}
