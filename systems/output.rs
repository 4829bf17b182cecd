//! Logging of converged increments: the CSV history and the Rerun recording.

use bevy_ecs::prelude::*;

use crate::output::{history_row, CsvSink};
use crate::resources::{Equilibrium, Measures, StageTimers};

/// Appends the committed measures to `history.csv` (flushed per row).
pub fn log_history(m: Res<Measures>, eq: Res<Equilibrium>, mut csv: ResMut<CsvSink>, mut t: ResMut<StageTimers>) {
    let t0 = std::time::Instant::now();
    if let Err(e) = csv.write_row(&history_row(&m, eq.rounds)) {
        eprintln!("afem: cannot write {}: {e}", csv.path.display());
        csv.file = None;
    }
    t.output += t0.elapsed().as_secs_f64();
}

/// Logs the increment to the Rerun recording, when one is open.
#[cfg(feature = "rerun")]
pub fn log_rerun(world: &mut World) {
    let t0 = std::time::Instant::now();
    crate::rerun_log::log_increment(world);
    world.resource_mut::<StageTimers>().output += t0.elapsed().as_secs_f64();
}

/// Without the `rerun` feature there is no recording.
#[cfg(not(feature = "rerun"))]
pub fn log_rerun() {}
