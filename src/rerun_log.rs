//! Rerun recording (`<case>.rrd`), on the `increment` timeline (and `displacement_nm`, U in nm):
//!
//! * `plies/<k>/mesh` — each ply's deformed mesh (displacements × `output.deformation_scale`),
//!   one colour per element (σx, blue = compression, red = tension, scaled to the ply's max |σx|);
//!   plies are laid side by side in y (ply k shifted by −k·1.2·width);
//! * `plies/<k>/fibre_strain`, `plies/<k>/plastic_shear`, `plies/<k>/initiation_index` — colour
//!   maps on the undeformed mesh, to the right of the deformed one (ε11/εf diverging, black =
//!   ruptured; plastic shear strain scaled to 0.02; initiation index f, black where f ≥ 1);
//! * `plies/<k>/cracks` — every crack segment as a line over the initiation-index map, coloured
//!   by its cohesive damage (yellow → red, black = failed) and labelled with its kind;
//! * `interfaces/<k>/damage` — each interface's damage map, colour by the element-mean failure
//!   index D (grey = intact, yellow → red = process zone, black = failed);
//! * `curves/*` — time series (nominal stress, displacements, energies, delaminated area);
//! * `curves/stress_displacement` — the nominal stress–gauge displacement curve as a 2-D line;
//! * `log` — one text line per increment.

use bevy_ecs::prelude::*;
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::components::{
    CohesiveSegment, CrackInstance, CrackKind, ElementAverage, FibreRupture, InitiationIndex, InterfaceElement,
    InterfacePoints, PlyElement, SegmentPoints,
};
use crate::pipeline::Termination;
use crate::resources::{Case, Dofs, History, Measures, MeshGeometry};

/// The open recording.
#[derive(Resource)]
pub struct RerunSink {
    /// The stream (file sink).
    pub rec: RecordingStream,
    /// Stress–displacement points so far.
    pub curve: Vec<[f32; 2]>,
    /// Mesh entities whose static geometry is logged.
    pub static_done: std::collections::BTreeSet<String>,
}

/// The layout: a large 3-D view (seen from above) of the plies' meshes, colour maps, cracks and
/// interface damage; beside it the stress–displacement curve, time series of the crack and
/// delamination measures and of the energy ledger, and the text log.
fn blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{
        Blueprint, Horizontal, Spatial2DView, Spatial3DView, TextLogView, TimeSeriesView, Vertical,
    };
    Blueprint::new(
        Horizontal::new([
            Spatial3DView::new(
                "plies: σx on the deformed mesh | ε11/εf | plastic shear | initiation f + cracks; interfaces: damage",
            )
            .with_origin("/")
            .with_contents(["+ /plies/**", "+ /interfaces/**"])
            .into(),
            Vertical::new([
                Spatial2DView::new("nominal stress (MPa) vs gauge displacement (mm)")
                    .with_origin("/curves/stress_displacement")
                    .into(),
                TimeSeriesView::new("nominal stress (MPa)")
                    .with_contents(["+ /curves/nominal_stress_mpa"])
                    .into(),
                TimeSeriesView::new("split length (mm), transverse cracks, delaminated area (mm²)")
                    .with_contents([
                        "+ /curves/split_length_mm",
                        "+ /curves/transverse_cracks",
                        "+ /curves/transverse_crack_density_per_mm",
                        "+ /curves/delaminated_area_mm2",
                        "+ /curves/fibre_ruptures",
                    ])
                    .into(),
                TimeSeriesView::new("energy (mJ)")
                    .with_contents([
                        "+ /curves/external_work_mj",
                        "+ /curves/stored_energy_mj",
                        "+ /curves/dissipated_energy_mj",
                        "+ /curves/plastic_energy_mj",
                        "+ /curves/crack_energy_mj",
                    ])
                    .into(),
                TextLogView::new("log").with_contents(["+ /log"]).into(),
            ])
            .with_row_shares([2.0, 1.0, 1.0, 1.0, 1.0])
            .into(),
        ])
        .with_column_shares([3.0, 2.0]),
    )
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
            .with_blueprint(blueprint())
            .save(path)
            .map_err(|e| e.to_string())?;
        rec.set_log_time_enabled(false);
        let sink = Self {
            rec,
            curve: Vec::new(),
            static_done: Default::default(),
        };
        sink.log_static(world).map_err(|e| e.to_string())?;
        Ok(sink)
    }

    fn log_static(&self, world: &World) -> Result<(), rerun::RecordingStreamError> {
        let case = &world.resource::<Case>().0;
        // The model lies in the x–y plane: z up makes the 3-D view look down on it.
        self.rec.log_static("/", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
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

/// Logs one mesh entity: geometry (triangles, and positions unless `moving`) once as static data,
/// then per increment the colours (and the positions of a moving mesh).
fn log_mesh(sink: &mut RerunSink, path: &str, pos: Vec<[f32; 3]>, col: Vec<[u8; 4]>, moving: bool) {
    let rec = &sink.rec;
    if sink.static_done.insert(path.to_string()) {
        let tri = triangles(pos.len() / 4);
        if moving {
            let _ = rec.log_static(path, &rerun::Mesh3D::update_fields().with_triangle_indices(tri));
        } else {
            let _ = rec.log_static(path, &rerun::Mesh3D::new(pos.clone()).with_triangle_indices(tri));
        }
    }
    if moving {
        let _ = rec.log(
            path,
            &rerun::Mesh3D::update_fields()
                .with_vertex_positions(pos)
                .with_vertex_colors(col),
        );
    } else {
        let _ = rec.log(path, &rerun::Mesh3D::update_fields().with_vertex_colors(col));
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
    let shift = 1.15 * mesh.modelled_length;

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
    // Crack segments per ply: (a, b, mean damage, kind).
    let mut cracks: Vec<Vec<([f64; 2], [f64; 2], f64, CrackKind)>> = vec![Vec::new(); mesh.n_plies];
    let mut qc = world.query::<(&CohesiveSegment, &SegmentPoints)>();
    let segs: Vec<(CohesiveSegment, f64)> = qc
        .iter(world)
        .map(|(s, p)| {
            (
                s.clone(),
                p.out.iter().map(|o| o.damage.min(1.0)).sum::<f64>() / p.out.len().max(1) as f64,
            )
        })
        .collect();
    for (s, d) in segs {
        let kind = world
            .get::<CrackInstance>(s.crack)
            .map(|c| c.kind)
            .unwrap_or(CrackKind::OffAxis);
        cracks[s.ply_index].push((s.a, s.b, d, kind));
    }

    let mut sink = world.resource_mut::<RerunSink>();
    let sink = &mut *sink;
    sink.rec.set_time_sequence("increment", m.increment as i64);
    sink.rec
        .set_time_sequence("displacement_nm", (m.applied_displacement_mm * 1e6).round() as i64);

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
        log_mesh(sink, &format!("plies/{k}/mesh"), pos, col, true);
        let _ = sink
            .rec
            .log(format!("plies/{k}/max_abs_sigma_x_mpa"), &rerun::Scalars::single(smax));
    }
    // Colour maps on the undeformed mesh, laid out to the right of the deformed mesh:
    // column 1 fibre strain ε11 / εf (black = ruptured), column 2 plastic shear strain (scaled to
    // 0.02), column 3 initiation index f (black where f ≥ 1, cut elements show 0) with the cracks.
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
            log_mesh(sink, &format!("plies/{k}/{name}"), pos, col, false);
        }
        // Crack segments, drawn over the initiation-index map: colour by cohesive damage
        // (yellow → red, black = failed), labelled by kind.
        let dx = 3.0 * shift;
        let strips: Vec<Vec<[f32; 3]>> = cracks[k]
            .iter()
            .map(|(a, b, _, _)| {
                vec![
                    [(a[0] + dx) as f32, (a[1] + off) as f32, 0.01],
                    [(b[0] + dx) as f32, (b[1] + off) as f32, 0.01],
                ]
            })
            .collect();
        let colours: Vec<[u8; 4]> = cracks[k]
            .iter()
            .map(|c| damage_colour(c.2.max(0.05), c.2 >= 1.0))
            .collect();
        let labels: Vec<String> = cracks[k].iter().map(|c| format!("{:?}", c.3).to_lowercase()).collect();
        let _ = sink.rec.log(
            format!("plies/{k}/cracks"),
            &rerun::LineStrips3D::new(strips)
                .with_colors(colours)
                .with_labels(labels)
                .with_radii([0.03f32]),
        );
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
        log_mesh(sink, &format!("interfaces/{k}/damage"), pos, col, false);
    }
    let scalars = [
        ("nominal_stress_mpa", m.nominal_stress_mpa),
        ("applied_displacement_mm", m.applied_displacement_mm),
        ("gauge_displacement_mm", m.gauge_displacement_mm),
        ("external_work_mj", m.external_work_mj),
        ("stored_energy_mj", m.stored_energy_mj),
        ("dissipated_energy_mj", m.dissipated_energy_mj),
        ("delaminated_area_mm2", m.delaminated_area_mm2),
        ("energy_balance_error", m.energy_balance_error),
        ("dynamic_release_mj", m.dynamic_release_mj),
        ("fibre_ruptures", m.fibre_ruptures as f64),
        ("plastic_energy_mj", m.plastic_energy_mj),
        ("split_length_mm", m.split_length_mm),
        ("transverse_cracks", m.transverse_cracks as f64),
        ("transverse_crack_density_per_mm", m.transverse_crack_density_per_mm),
        ("crack_energy_mj", m.crack_energy_mj),
    ];
    for (name, v) in scalars {
        let _ = sink.rec.log(format!("curves/{name}"), &rerun::Scalars::single(v));
    }
    sink.curve
        .push([m.gauge_displacement_mm as f32, m.nominal_stress_mpa as f32]);
    let _ = sink.rec.log(
        "curves/stress_displacement",
        &rerun::LineStrips2D::new([sink.curve.clone()]),
    );
    let _ = sink.rec.log(
        "log",
        &rerun::TextLog::new(format!(
            "increment {}: U = {:.5} mm, σ = {:.2} MPa, split {:.2} mm, {} transverse cracks, {} Newton iterations",
            m.increment,
            m.applied_displacement_mm,
            m.nominal_stress_mpa,
            m.split_length_mm,
            m.transverse_cracks,
            m.newton_iterations
        )),
    );
    let _ = sink.rec.flush_blocking();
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
