//! Logging of converged increments: the CSV history and the Rerun recording.

use bevy_ecs::prelude::*;

use crate::output::{history_row, CsvSink};
use crate::resources::{Equilibrium, Measures, StageTimers};

/// Appends the committed measures to `history.csv` (flushed per row).
pub fn log_history(m: Res<Measures>, eq: Res<Equilibrium>, mut csv: ResMut<CsvSink>, mut t: ResMut<StageTimers>) {
    let t0 = std::time::Instant::now();
    csv.write_line(&history_row(&m, eq.rounds));
    t.output += t0.elapsed().as_secs_f64();
}

/// Appends the damage pattern of the committed state to `patterns.jsonl` (see
/// [`crate::output::PatternSink`]), when the file is open.
#[allow(clippy::type_complexity)]
pub fn log_crack_pattern(
    m: Res<Measures>,
    mesh: Res<crate::resources::MeshGeometry>,
    mut sink: ResMut<crate::output::PatternSink>,
    mut t: ResMut<StageTimers>,
    segments: Query<(&crate::components::CohesiveSegment, &crate::components::SegmentPoints)>,
    cracks: Query<&crate::components::CrackInstance>,
    interfaces: Query<(
        &crate::components::InterfaceElement,
        &crate::components::InterfacePoints,
    )>,
    models: Res<crate::resources::InterfaceModels>,
) {
    use crate::systems::measure::{interface_point_state, PointState};
    use std::fmt::Write as _;
    if sink.file.is_none() {
        return;
    }
    let t0 = std::time::Instant::now();
    let mut line = format!(
        "{{\"increment\":{},\"stress\":{},\"segments\":[",
        m.increment, m.nominal_stress_mpa
    );
    let mut rows: Vec<(usize, u8, [f64; 4], f64)> = segments
        .iter()
        .map(|(seg, pts)| {
            let kind = match cracks.get(seg.crack).map(|c| c.kind) {
                Ok(crate::components::CrackKind::Transverse) => 0,
                Ok(crate::components::CrackKind::Splitting) => 1,
                _ => 2,
            };
            let d = pts.out.iter().map(|o| o.damage).fold(0.0, f64::max).min(1.0);
            (seg.ply_index, kind, [seg.a[0], seg.a[1], seg.b[0], seg.b[1]], d)
        })
        .collect();
    // A fixed order (entity iteration order may differ between runs of different histories).
    rows.sort_by(|a, b| {
        (a.0, a.2[0], a.2[1])
            .partial_cmp(&(b.0, b.2[0], b.2[1]))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    for (k, (ply, kind, p, d)) in rows.iter().enumerate() {
        let _ = write!(
            line,
            "{}[{ply},{kind},{:.5},{:.5},{:.5},{:.5},{:.3}]",
            if k > 0 { "," } else { "" },
            p[0],
            p[1],
            p[2],
            p[3],
            d
        );
    }
    line.push_str("],\"interfaces\":[");
    let mut first = true;
    let mut quads: Vec<(usize, u8)> = interfaces
        .iter()
        .filter_map(|(ie, ip)| {
            // 2 delaminated (a failed point), 1 process zone (a softening point), else intact.
            let level = ip
                .trial
                .iter()
                .map(|p| match interface_point_state(&models.0[ie.index], p) {
                    PointState::Failed => 2u8,
                    PointState::Softening => 1,
                    PointState::Intact => 0,
                })
                .max()
                .unwrap_or(0);
            (level > 0).then_some((ie.quad, level))
        })
        .collect();
    quads.sort_unstable();
    for (q, state) in quads {
        let xy = mesh.mesh.quads[q].map(|n| mesh.mesh.nodes[n]);
        let _ = write!(
            line,
            "{}[{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{state}]",
            if first { "" } else { "," },
            xy[0][0],
            xy[0][1],
            xy[1][0],
            xy[1][1],
            xy[2][0],
            xy[2][1],
            xy[3][0],
            xy[3][1]
        );
        first = false;
    }
    line.push_str("]}");
    sink.write_line(&line);
    t.output += t0.elapsed().as_secs_f64();
}

/// Appends the fibre ruptures of the committed increment to `ruptures.csv` (see
/// [`crate::output::RuptureFile`]), when the file is open.
pub fn log_ruptures(
    m: Res<Measures>,
    mesh: Res<crate::resources::MeshGeometry>,
    mut sink: ResMut<crate::output::RuptureSink>,
    mut t: ResMut<StageTimers>,
    pending: Res<crate::systems::damage::PendingDamage>,
    elements: Query<(&crate::components::PlyElement, &crate::components::FibreRupture)>,
) {
    if sink.file.is_none() {
        return;
    }
    let t0 = std::time::Instant::now();
    for (el, fr) in pending.committed.iter().filter_map(|&e| elements.get(e).ok()) {
        let c = mesh.mesh.centroid(el.quad);
        sink.write_line(&format!(
            "{},{},{},{:.6},{:.6},{:e},{:e}",
            m.increment, el.ply_index, el.quad, c[0], c[1], fr.strain, fr.dissipated_mj
        ));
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
