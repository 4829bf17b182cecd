//! Output sinks: `history.csv` (one flushed row per converged increment, so an interrupted run
//! keeps everything computed) and `summary.json`.

use bevy_ecs::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::resources::Measures;

/// The columns of `history.csv`, in order.
pub const HISTORY_COLUMNS: [&str; 35] = [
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
    "dynamic_release_mj",
    "split_tip_shear_stress_mpa",
    "split_tip_shear_stress_at_tip_mpa",
    "split_tip_shear_strain",
    "split_tip_plastic_shear_strain",
    "split_tip_initiation_index",
];

/// Formats one history row (floats in shortest round-trip form, so rows are bit-exact).
pub fn history_row(m: &Measures, rounds: usize) -> String {
    let v: [String; 35] = [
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
        format!("{:e}", m.dynamic_release_mj),
        format!("{:e}", m.split_tip.shear_stress_mpa),
        format!("{:e}", m.split_tip.shear_stress_at_tip_mpa),
        format!("{:e}", m.split_tip.shear_strain),
        format!("{:e}", m.split_tip.plastic_shear_strain),
        format!("{:e}", m.split_tip.initiation_index),
    ];
    v.join(",")
}

/// Which file a [`LineSink`] writes: its name in the output folder and its header line.
pub trait LineFile: Send + Sync + 'static {
    /// File name in the output folder.
    const NAME: &'static str;
    /// First line (the CSV header), if any.
    fn header() -> Option<String>;
}

/// A line-oriented output file, flushed line by line so that an interrupted run keeps every
/// line written (absent, `file: None`, when the run writes no files). On a write error the file
/// is closed with a message and the run goes on.
#[derive(Resource)]
pub struct LineSink<K: LineFile> {
    /// Open file.
    pub file: Option<std::fs::File>,
    /// Path.
    pub path: PathBuf,
    kind: std::marker::PhantomData<K>,
}

impl<K: LineFile> Default for LineSink<K> {
    fn default() -> Self {
        Self {
            file: None,
            path: PathBuf::new(),
            kind: std::marker::PhantomData,
        }
    }
}

impl<K: LineFile> LineSink<K> {
    /// Creates `dir/K::NAME` and writes the header, if any.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let path = dir.join(K::NAME);
        let mut file = std::fs::File::create(&path)?;
        if let Some(h) = K::header() {
            writeln!(file, "{h}")?;
            file.flush()?;
        }
        Ok(Self {
            file: Some(file),
            path,
            kind: std::marker::PhantomData,
        })
    }

    /// Opens the existing `dir/K::NAME` to resume a run: cuts it back to `len` bytes (what it held
    /// at the checkpoint; an error if it is shorter) and appends from there.
    pub fn reopen(dir: &Path, len: u64) -> std::io::Result<Self> {
        let path = dir.join(K::NAME);
        let mut file = std::fs::OpenOptions::new().read(true).write(true).open(&path)?;
        let have = file.metadata()?.len();
        if have < len {
            return Err(std::io::Error::other(format!(
                "{have} bytes, shorter than the {len} it had at the checkpoint"
            )));
        }
        // Rows are appended under the header the file has: it must be this build's (a run
        // started by a build with other columns cannot be continued by this one).
        if let Some(h) = K::header() {
            use std::io::BufRead;
            let mut first = String::new();
            std::io::BufReader::new(&file).read_line(&mut first)?;
            let first = first.trim_end_matches(['\n', '\r']);
            if first != h {
                let new: Vec<&str> = h.split(',').filter(|c| !first.split(',').any(|f| f == *c)).collect();
                return Err(std::io::Error::other(format!(
                    "its header has {} columns where this afem writes {}{}: the run was started by \
                     another afem build; resume it with that build",
                    first.split(',').count(),
                    h.split(',').count(),
                    if new.is_empty() {
                        String::new()
                    } else {
                        format!(" (new: {})", new.join(", "))
                    }
                )));
            }
        }
        file.set_len(len)?;
        use std::io::Seek;
        file.seek(std::io::SeekFrom::End(0))?;
        Ok(Self {
            file: Some(file),
            path,
            kind: std::marker::PhantomData,
        })
    }

    /// Appends one line and flushes it to the OS (nothing if the file is closed); on an error
    /// the file is closed with a message.
    pub fn write_line(&mut self, line: &str) {
        let Some(f) = self.file.as_mut() else {
            return;
        };
        if let Err(e) = writeln!(f, "{line}").and_then(|_| f.flush()) {
            eprintln!("afem: cannot write {}: {e}", self.path.display());
            self.file = None;
        }
    }
}

/// `history.csv` (columns [`HISTORY_COLUMNS`]).
pub struct HistoryFile;

impl LineFile for HistoryFile {
    const NAME: &'static str = "history.csv";
    fn header() -> Option<String> {
        Some(HISTORY_COLUMNS.join(","))
    }
}

/// The history sink: one row per converged increment.
pub type CsvSink = LineSink<HistoryFile>;

/// The columns of `attempts.csv`, in order.
pub const ATTEMPT_COLUMNS: [&str; 11] = [
    "increment",
    "control",
    "committed_displacement_mm",
    "target_displacement_mm",
    "dissipation_step_mj",
    "converged",
    "applied_displacement_mm",
    "damage_rounds",
    "newton_iterations",
    "fibre_ruptures_pending",
    "failure",
];

/// `attempts.csv`: one flushed row per attempt of the load stepper, converged or rolled back
/// (columns [`ATTEMPT_COLUMNS`]): how the step was controlled ("displacement", "dissipation",
/// "relaxation"), U before it, its target (empty for a dissipation step, whose U is solved
/// for), the U it reached, the fibre ruptures it rolled back (0 for a converged attempt, whose
/// ruptures are in `history.csv`), and the failure message of a rejected attempt (double-quoted). `increment` is the number the increment gets (or would have got) in
/// `history.csv`. For diagnosing where and why the stepper cut back.
pub struct AttemptFile;

impl LineFile for AttemptFile {
    const NAME: &'static str = "attempts.csv";
    fn header() -> Option<String> {
        Some(ATTEMPT_COLUMNS.join(","))
    }
}

/// The attempt sink (see [`AttemptFile`]).
pub type AttemptSink = LineSink<AttemptFile>;

/// `patterns.jsonl`: one JSON line per converged increment with the damage pattern, for the crack
/// pattern plots of the validation report. Each line:
/// `{"increment": n, "stress": σ (MPa), "segments": [[ply, kind, ax, ay, bx, by, D], ...],
/// "interfaces": [[x0, y0, x1, y1, x2, y2, x3, y3, state], ...]}` with kind 0 transverse,
/// 1 splitting, 2 off-axis; D the largest cohesive failure index of the segment; interface state
/// 2 for an element with a failed point (delaminated), 1 for one with 0 < D < 1 (process zone);
/// intact interface elements are left out.
pub struct PatternFile;

impl LineFile for PatternFile {
    const NAME: &'static str = "patterns.jsonl";
    fn header() -> Option<String> {
        None
    }
}

/// The crack-pattern sink (see [`PatternFile`]).
pub type PatternSink = LineSink<PatternFile>;

/// The columns of `ruptures.csv`, in order.
pub const RUPTURE_COLUMNS: [&str; 7] = [
    "increment",
    "ply",
    "quad",
    "x_mm",
    "y_mm",
    "fibre_strain",
    "released_mj",
];

/// `ruptures.csv`: one flushed row per ply element whose fibres ruptured in a converged increment
/// (DESIGN.md 3.5; columns [`RUPTURE_COLUMNS`]), in the order the damage rounds of the increment
/// found them (by ply and quad within a round):
/// the `history.csv` increment, the ply index and mesh quad, the element's area centroid, the
/// element-averaged fibre strain ε11 that triggered the rupture, and the release booked for it
/// as rupture dissipation (their sum is `rupture_energy_mj`). Ruptures of rolled-back attempts are
/// not listed. For finding where the ligament starts to fail.
pub struct RuptureFile;

impl LineFile for RuptureFile {
    const NAME: &'static str = "ruptures.csv";
    fn header() -> Option<String> {
        Some(RUPTURE_COLUMNS.join(","))
    }
}

/// The rupture sink (see [`RuptureFile`]).
pub type RuptureSink = LineSink<RuptureFile>;

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: `afem resume` appends rows under the header the file has, so a history written
    /// with other columns (an earlier build's) is refused with a message naming the columns this
    /// build adds, and one with this build's header is reopened and cut back to the given length.
    #[test]
    fn reopen_refuses_a_history_of_other_columns() {
        let dir = std::env::temp_dir().join(format!("afem_reopen_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(HistoryFile::NAME);
        let old = HISTORY_COLUMNS[..30].join(",");
        std::fs::write(&path, format!("{old}\n1,2\n")).unwrap();
        let err = LineSink::<HistoryFile>::reopen(&dir, old.len() as u64 + 1)
            .err()
            .expect("an earlier build's history is refused")
            .to_string();
        assert!(
            err.contains("30 columns") && err.contains("split_tip_initiation_index"),
            "{err}"
        );
        let head = HISTORY_COLUMNS.join(",");
        std::fs::write(&path, format!("{head}\nrow one\nrow two\n")).unwrap();
        let keep = head.len() as u64 + 1 + "row one\n".len() as u64;
        let mut sink = LineSink::<HistoryFile>::reopen(&dir, keep).expect("this build's history reopens");
        sink.write_line("row three");
        drop(sink);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            format!("{head}\nrow one\nrow three\n")
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
