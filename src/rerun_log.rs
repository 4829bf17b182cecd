//! Rerun recording (`<case>.rrd`), on the `increment` timeline (and `displacement_nm`, U in nm):
//!
//! * `plies/<k>/mesh` — each ply's deformed mesh (displacements × `output.deformation_scale`),
//!   one colour per element (σx, blue = compression, red = tension, scaled to the ply's max |σx|);
//!   plies are laid side by side in y (ply k shifted by −k·1.2·width);
//! * `plies/<k>/fibre_strain`, `plies/<k>/plastic_shear`, `plies/<k>/initiation_index` — colour
//!   maps on the undeformed mesh, to the right of the deformed one (ε11/εf diverging, black =
//!   ruptured; plastic shear strain scaled to 0.02; initiation index f, black where f ≥ 1);
//! * `interfaces/<k>/damage` — each interface's damage map, colour by the element-mean failure
//!   index D (grey = intact, yellow → red = process zone, black = failed);
//! * `curves/*` — time series (nominal stress, displacements, energies, delaminated area);
//! * `curves/stress_displacement` — the nominal stress–gauge displacement curve as a 2-D line;
//! * `log` — one text line per increment.

use bevy_ecs::prelude::*;
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::components::{ElementAverage, FibreRupture, InitiationIndex, InterfaceElement, InterfacePoints, PlyElement};
use crate::pipeline::Termination;
use crate::resources::{Case, Dofs, History, Measures, MeshGeometry};

/// The open recording.
#[derive(Resource)]
pub struct RerunSink {
    /// The stream (file sink).
    pub rec: RecordingStream,
    /// Stress–displacement points so far.
    pub curve: Vec<[f32; 2]>,
}

fn triangles(n_elem: usize) -> Vec<[u32; 3]> {
    (0..n_elem as u32)
        .flat_map(|e| [[4 * e, 4 * e + 1, 4 * e + 2], [4 * e, 4 * e + 2, 4 * e + 3]])
        .collect()
}

/// Diverging colour for v in [−1, 1].
fn diverging(v: f64) -> [u8; 4] {
    let v = v.clamp(-1.0, 1.0);
    if v >= 0.0 {
        let t = v;
        [255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8, 255]
    } else {
        let t = -v;
        [(255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8, 255, 255]
    }
}

/// Damage colour for D in [0, 1].
fn damage_colour(d: f64, failed: bool) -> [u8; 4] {
    if failed {
        [20, 20, 20, 255]
    } else if d <= 0.0 {
        [200, 200, 200, 255]
    } else {
        let t = d.clamp(0.0, 1.0);
        [255, (230.0 * (1.0 - t)) as u8, 0, 255]
    }
}

impl RerunSink {
    /// Opens a recording file with a fixed recording id and no log time (reproducible data).
    pub fn create(path: &std::path::Path, world: &World) -> Result<Self, String> {
        let case = &world.resource::<Case>().0;
        let rec = RecordingStreamBuilder::new("afem")
            .recording_id(format!("afem-{}", case.name))
            .save(path)
            .map_err(|e| e.to_string())?;
        rec.set_log_time_enabled(false);
        let sink = Self { rec, curve: Vec::new() };
        sink.log_static(world).map_err(|e| e.to_string())?;
        Ok(sink)
    }

    fn log_static(&self, world: &World) -> Result<(), rerun::RecordingStreamError> {
        let case = &world.resource::<Case>().0;
        self.rec.log_static(
            "description",
            &rerun::TextDocument::new(format!(
                "afem case `{}`: {} plies; views: plies/<k>/mesh (σx colour map on the deformed mesh ×{}), interfaces/<k>/damage (failure index D), curves/*.",
                case.name,
                case.plies.len(),
                case.output.deformation_scale
            )),
        )?;
        Ok(())
    }
}

/// Logs one committed increment.
pub fn log_increment(world: &mut World) {
    if world.get_resource::<RerunSink>().is_none() {
        return;
    }
    let mesh = world.resource::<MeshGeometry>().clone();
    let case = world.resource::<Case>().0.clone();
    let m = world.resource::<Measures>().clone();
    let u = world.resource::<Dofs>().u.clone();
    let scale = case.output.deformation_scale;
    let n_nodes = mesh.mesh.nodes.len();
    let width = mesh.modelled_width;

    let mut ply_data: Vec<Vec<(usize, f64)>> = vec![Vec::new(); mesh.n_plies];
    // Per ply: (quad, fibre strain ε11, plastic shear, initiation index f, ruptured).
    let mut maps: Vec<Vec<(usize, f64, f64, f64, bool)>> = vec![Vec::new(); mesh.n_plies];
    let mut q = world.query::<(&PlyElement, &ElementAverage, &InitiationIndex, &FibreRupture)>();
    for (el, avg, f, fr) in q.iter(world) {
        ply_data[el.ply_index].push((el.quad, avg.stress_global[0]));
        maps[el.ply_index].push((el.quad, avg.strain_local[0], avg.plastic_shear, f.0, fr.ruptured));
    }
    let rupture_strain = case
        .materials
        .values()
        .filter_map(|m| m.fibre_rupture.map(|f| f.strain))
        .fold(0.035, f64::min);
    let mut if_data: Vec<Vec<(usize, f64, bool)>> = vec![Vec::new(); mesh.n_plies.saturating_sub(1)];
    let mut qi = world.query::<(&InterfaceElement, &InterfacePoints)>();
    for (ie, ip) in qi.iter(world) {
        let d = ip.out.iter().map(|o| o.damage).sum::<f64>() / ip.out.len().max(1) as f64;
        let failed = ip.trial.iter().all(|p| p.failed);
        if_data[ie.index].push((ie.quad, d, failed));
    }

    let mut sink = world.resource_mut::<RerunSink>();
    let sink = &mut *sink;
    let rec = &sink.rec;
    rec.set_time_sequence("increment", m.increment as i64);
    rec.set_time_sequence("displacement_nm", (m.applied_displacement_mm * 1e6).round() as i64);

    for (k, data) in ply_data.iter_mut().enumerate() {
        data.sort_by_key(|d| d.0);
        let off = -(k as f64) * 1.2 * width;
        let smax = data.iter().map(|d| d.1.abs()).fold(1e-30, f64::max);
        let mut pos = Vec::with_capacity(4 * data.len());
        let mut col = Vec::with_capacity(4 * data.len());
        for &(q, sx) in data.iter() {
            let c = diverging(sx / smax);
            for &n in &mesh.mesh.quads[q] {
                let p = mesh.mesh.nodes[n];
                let d = 2 * (k * n_nodes + n);
                pos.push([
                    (p[0] + scale * u[d]) as f32,
                    (p[1] + off + scale * u[d + 1]) as f32,
                    0.0f32,
                ]);
                col.push(c);
            }
        }
        let tri = triangles(data.len());
        let _ = rec.log(
            format!("plies/{k}/mesh"),
            &rerun::Mesh3D::new(pos)
                .with_triangle_indices(tri)
                .with_vertex_colors(col),
        );
        let _ = rec.log(format!("plies/{k}/max_abs_sigma_x_mpa"), &rerun::Scalars::single(smax));
    }
    // Colour maps on the undeformed mesh, laid out to the right of the deformed mesh:
    // column 1 fibre strain ε11 / εf (black = ruptured), column 2 plastic shear strain (scaled to
    // 0.02), column 3 initiation index f (1 = criterion met).
    let shift = 1.15 * mesh.modelled_length;
    for (k, data) in maps.iter_mut().enumerate() {
        data.sort_by_key(|d| d.0);
        let off = -(k as f64) * 1.2 * width;
        for (j, name) in ["fibre_strain", "plastic_shear", "initiation_index"].iter().enumerate() {
            let dx = (j + 1) as f64 * shift;
            let mut pos = Vec::with_capacity(4 * data.len());
            let mut col = Vec::with_capacity(4 * data.len());
            for &(q, e11, gp, f, ruptured) in data.iter() {
                let c = match j {
                    0 if ruptured => [0, 0, 0, 255],
                    0 => diverging(e11 / rupture_strain),
                    1 => damage_colour(gp / 0.02, false),
                    _ => damage_colour(f.min(1.0), f >= 1.0),
                };
                for &n in &mesh.mesh.quads[q] {
                    let p = mesh.mesh.nodes[n];
                    pos.push([(p[0] + dx) as f32, (p[1] + off) as f32, 0.0f32]);
                    col.push(c);
                }
            }
            let tri = triangles(data.len());
            let _ = rec.log(
                format!("plies/{k}/{name}"),
                &rerun::Mesh3D::new(pos)
                    .with_triangle_indices(tri)
                    .with_vertex_colors(col),
            );
        }
    }
    for (k, data) in if_data.iter_mut().enumerate() {
        data.sort_by_key(|d| d.0);
        let off = -((mesh.n_plies + k) as f64) * 1.2 * width;
        let mut pos = Vec::with_capacity(4 * data.len());
        let mut col = Vec::with_capacity(4 * data.len());
        for &(q, d, failed) in data.iter() {
            let c = damage_colour(d, failed);
            for &n in &mesh.mesh.quads[q] {
                let p = mesh.mesh.nodes[n];
                pos.push([p[0] as f32, (p[1] + off) as f32, 0.0f32]);
                col.push(c);
            }
        }
        let tri = triangles(data.len());
        let _ = rec.log(
            format!("interfaces/{k}/damage"),
            &rerun::Mesh3D::new(pos)
                .with_triangle_indices(tri)
                .with_vertex_colors(col),
        );
    }
    let scalars = [
        ("nominal_stress_mpa", m.nominal_stress_mpa),
        ("applied_displacement_mm", m.applied_displacement_mm),
        ("gauge_displacement_mm", m.gauge_displacement_mm),
        ("external_work_mj", m.external_work_mj),
        ("stored_energy_mj", m.stored_energy_mj),
        ("dissipated_energy_mj", m.dissipated_energy_mj),
        ("delaminated_area_mm2", m.delaminated_area_mm2),
        ("fibre_ruptures", m.fibre_ruptures as f64),
        ("plastic_energy_mj", m.plastic_energy_mj),
        ("energy_balance_error", m.energy_balance_error),
    ];
    for (name, v) in scalars {
        let _ = rec.log(format!("curves/{name}"), &rerun::Scalars::single(v));
    }
    sink.curve
        .push([m.gauge_displacement_mm as f32, m.nominal_stress_mpa as f32]);
    let _ = rec.log(
        "curves/stress_displacement",
        &rerun::LineStrips2D::new([sink.curve.clone()]),
    );
    let _ = rec.log(
        "log",
        &rerun::TextLog::new(format!(
            "increment {}: U = {:.5} mm, σ = {:.2} MPa, {} Newton iterations",
            m.increment, m.applied_displacement_mm, m.nominal_stress_mpa, m.newton_iterations
        )),
    );
    let _ = rec.flush_blocking();
}

/// Logs the termination and flushes the file.
pub fn finish(world: &mut World, termination: &Termination) {
    let case = world.resource::<Case>().0.clone();
    let peak = world.resource::<History>().peak_stress;
    if let Some(sink) = world.get_resource::<RerunSink>() {
        let _ = sink.rec.log(
            "log",
            &rerun::TextLog::new(format!("end: {} (peak {:.2} MPa)", termination.describe(&case), peak)),
        );
        let _ = sink.rec.flush_blocking();
    }
}
