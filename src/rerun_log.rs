//! Rerun recording (`<case>.rrd`), on the `increment` timeline (and `displacement_nm`, U in nm):
//!
//! * `plies/<k>/mesh` — each ply's deformed mesh (displacements × `output.deformation_scale`),
//!   one colour per element (σx, blue = compression, red = tension, scaled to the ply's max |σx|);
//!   plies are laid side by side in y (ply k shifted by −k·1.2·width, `ROW_PITCH`);
//! * `plies/<k>/fibre_strain`, `plies/<k>/plastic_shear`, `plies/<k>/initiation_index` — colour
//!   maps on the undeformed mesh, to the right of the deformed one (ε11/εf diverging, black =
//!   ruptured; plastic shear strain scaled to 0.02; initiation index f, black where f ≥ 1);
//! * `plies/<k>/cracks` — every crack segment as a line over the initiation-index map, coloured
//!   by its cohesive damage (yellow → red, black = failed) and labelled with its kind;
//! * `interfaces/<k>/damage` — each interface's damage map, colour by the element-mean failure
//!   index D (grey = intact, yellow → red = process zone, black = failed);
//! * `curves/*` — time series (nominal stress, displacements, energies, delaminated area);
//! * `curves/stress_displacement` — the nominal stress–gauge displacement curve as a 2-D plot
//!   (scaled into a fixed frame, y up), with its axes, ticks and labels below it;
//! * `log` — one text line per increment.
//!
//! The recording carries its blueprint (the viewer's layout, [`blueprint_messages`]): every 3-D
//! view looks straight down on its maps, so they open flat and framed.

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

/// Row pitch of the maps in the 3-D scene, in model widths: ply k's row is shifted by
/// −k · `ROW_PITCH` · width, and interface k's by −(n_plies + k) · `ROW_PITCH` · width.
const ROW_PITCH: f64 = 1.2;
/// Column pitch of the maps, in model lengths: the deformed mesh at 0, the fibre strain, plastic
/// shear and initiation-index maps at 1, 2 and 3 pitches to its right.
const COLUMN_PITCH: f64 = 1.15;

/// Field of view (vertical, degrees) of the viewer's 3-D eye, which the framing of each view
/// below assumes (the viewer's default for a 3-D view).
const EYE_FOV_Y_DEG: f64 = 55.0;

/// A fixed blueprint id (the layout is the same for every run, and the file stays reproducible).
fn blueprint_uuid(k: u8) -> [u8; 16] {
    [
        0xaf, 0xe3, 0x00, 0x00, 0x00, 0x00, 0x40, 0x00, 0x80, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, k,
    ]
}

/// The `view/…` or `container/…` path of blueprint item `k`.
fn blueprint_path(kind: &str, k: u8) -> String {
    let b = blueprint_uuid(k);
    let hex: Vec<String> = b.iter().map(|x| format!("{x:02x}")).collect();
    let h = hex.concat();
    format!(
        "{kind}/{}-{}-{}-{}-{}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// Where a 3-D view's eye looks from: straight down on the rectangle `[x0, x1] × [y0, y1]` of the
/// x–y plane, y up on the screen, far enough to frame it in a view of aspect (width / height)
/// `aspect` with the field of view [`EYE_FOV_Y_DEG`] and a 25 % margin. Returns (eye position,
/// look target).
pub fn top_down_eye(x0: f64, x1: f64, y0: f64, y1: f64, aspect: f64) -> ([f32; 3], [f32; 3]) {
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let half_height = (0.5 * (y1 - y0)).max(0.5 * (x1 - x0) / aspect.max(1e-3));
    let h = 1.25 * half_height / (0.5 * EYE_FOV_Y_DEG.to_radians()).tan();
    ([cx as f32, cy as f32, h as f32], [cx as f32, cy as f32, 0.0])
}

/// The layout, written into the recording as its default blueprint. Left: tabs of 3-D views,
/// each looking straight down on one set of maps (the cracks over the initiation index, σx on the
/// deformed mesh, the fibre strain, the plastic shear strain; and all of them), and below them
/// the interfaces' damage. Right: the stress–displacement plot, time series of the crack and
/// delamination measures and of the energy ledger, and the text log; the time panel on the
/// `increment` timeline, following the latest increment. The Rust SDK's blueprint
/// builder does not set a 3-D view's eye, so the blueprint store is logged here archetype by
/// archetype, as the builder does, plus an `EyeControls3D` per 3-D view.
fn blueprint_messages(
    world: &World,
) -> Result<
    (
        Vec<rerun::log::LogMsg>,
        rerun::external::re_log_types::BlueprintActivationCommand,
    ),
    String,
> {
    let name = &world.resource::<Case>().0.name;
    let (rec, storage) = RecordingStreamBuilder::new("afem")
        .recording_id(format!("afem-{name}-blueprint"))
        .blueprint()
        .memory()
        .map_err(|e| e.to_string())?;
    rec.set_time_sequence("blueprint", 0);
    log_blueprint(&rec, world).map_err(|e| e.to_string())?;
    rec.flush_blocking().map_err(|e| format!("{e:?}"))?;
    let msgs = storage.take();
    let blueprint_id = msgs
        .first()
        .map(|m| m.store_id().clone())
        .ok_or_else(|| "the blueprint stream wrote nothing".to_string())?;
    Ok((
        msgs,
        rerun::external::re_log_types::BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    ))
}

/// Logs the blueprint archetypes of [`blueprint_messages`] into the blueprint stream `rec`.
fn log_blueprint(rec: &RecordingStream, world: &World) -> Result<(), rerun::RecordingStreamError> {
    use rerun::external::re_sdk_types::blueprint::archetypes::{EyeControls3D, TimePanelBlueprint, ViewportBlueprint};
    use rerun::external::re_sdk_types::blueprint::components::{ContainerKind, PlayState, RootContainer, TimelineName};
    use rerun::external::re_sdk_types::datatypes::Uuid;

    let case = &world.resource::<Case>().0;
    let mesh = world.resource::<MeshGeometry>();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in &mesh.mesh.nodes {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let width = mesh.modelled_width;
    let shift = COLUMN_PITCH * mesh.modelled_length;
    let n = mesh.n_plies as f64;
    let row = ROW_PITCH * width;
    // The rows of the plies (0 … n − 1) and of the interfaces (n … 2n − 2), downwards.
    let plies_y0 = y0 - row * (n - 1.0);
    let interfaces = (y0 - row * (2.0 * n - 2.0), y1 - row * n);
    let angles: Vec<String> = case.plies.iter().map(|p| format!("{}°", p.angle_deg)).collect();
    let order = format!("plies {} from the top", angles.join(", "));

    let uuid = |k: u8| Uuid {
        bytes: blueprint_uuid(k),
    };

    // The 3-D views: (title, column of the maps or None, the entities of each ply it shows, or
    // every entity when empty; the interfaces' view shows /interfaces/**).
    let maps: [(String, Option<f64>, &[&str]); 6] = [
        (
            format!("cracks over the initiation index f ({order})"),
            Some(3.0),
            &["initiation_index", "cracks"],
        ),
        (
            format!("σx on the deformed mesh, ×{} ({order})", case.output.deformation_scale),
            Some(0.0),
            &["mesh"],
        ),
        (
            format!("fibre strain ε11/εf, black = ruptured ({order})"),
            Some(1.0),
            &["fibre_strain"],
        ),
        (
            format!("plastic shear strain, scaled to 0.02 ({order})"),
            Some(2.0),
            &["plastic_shear"],
        ),
        ("all maps".to_string(), None, &[]),
        (
            "interface damage D: yellow → red process zone, black delaminated".to_string(),
            None,
            &[],
        ),
    ];
    for (k, (title, column, shown)) in maps.iter().enumerate() {
        let path = blueprint_path("view", k as u8);
        let queries: Vec<String> = match (k, shown.is_empty()) {
            (5, _) => vec!["+ /interfaces/**".to_string()],
            (_, true) => vec!["+ /plies/**".to_string(), "+ /interfaces/**".to_string()],
            (_, false) => (0..mesh.n_plies)
                .flat_map(|p| shown.iter().map(move |e| format!("+ /plies/{p}/{e}")))
                .collect(),
        };
        log_view(rec, &path, "3D", title, "/", queries)?;
        let (position, target) = match column {
            Some(c) => top_down_eye(c * shift + x0, c * shift + x1, plies_y0, y1, 1.5),
            None if k == 5 => top_down_eye(x0, x1, interfaces.0, interfaces.1, 3.0),
            None => top_down_eye(x0, 3.0 * shift + x1, interfaces.0, y1, 1.5),
        };
        rec.log(
            format!("{path}/EyeControls3D"),
            &EyeControls3D::new()
                .with_position(position)
                .with_look_target(target)
                .with_eye_up([0.0f32, 1.0, 0.0]),
        )?;
    }
    // The plot and the time series.
    let series: [(&str, &str, &[&str]); 6] = [
        (
            "2D",
            "nominal stress (MPa) against gauge displacement (mm)",
            &["+ $origin/**"],
        ),
        ("TimeSeries", "nominal stress (MPa)", &["+ /curves/nominal_stress_mpa"]),
        (
            "TimeSeries",
            "split length (mm), transverse cracks, delaminated area (mm²), fibre ruptures",
            &[
                "+ /curves/split_length_mm",
                "+ /curves/transverse_cracks",
                "+ /curves/transverse_crack_density_per_mm",
                "+ /curves/delaminated_area_mm2",
                "+ /curves/fibre_ruptures",
            ],
        ),
        (
            "TimeSeries",
            "energy (mJ)",
            &[
                "+ /curves/external_work_mj",
                "+ /curves/stored_energy_mj",
                "+ /curves/dissipated_energy_mj",
                "+ /curves/plastic_energy_mj",
                "+ /curves/crack_energy_mj",
            ],
        ),
        (
            "TimeSeries",
            "ahead of the split tip: f and the plastic share γp/γ12 of the element it enters next",
            &[
                "+ /curves/split_tip_initiation_index",
                "+ /curves/split_tip_plastic_share",
            ],
        ),
        ("TextLog", "log", &["+ /log"]),
    ];
    for (j, (class, title, contents)) in series.iter().enumerate() {
        let origin = if j == 0 { "/curves/stress_displacement" } else { "/" };
        let queries = contents.iter().map(|q| q.to_string());
        log_view(
            rec,
            &blueprint_path("view", 10 + j as u8),
            class,
            title,
            origin,
            queries,
        )?;
    }
    // Containers: 20 the tabs of maps, 21 the left column, 22 the right column, 23 the root.
    let views = |r: std::ops::Range<u8>| r.map(|k| blueprint_path("view", k)).collect::<Vec<_>>();
    let c = |k: u8| blueprint_path("container", k);
    log_container(rec, 20, ContainerKind::Tabs, views(0..5), &[], &[])?;
    log_container(
        rec,
        21,
        ContainerKind::Vertical,
        vec![c(20), blueprint_path("view", 5)],
        &[2.0, 1.0],
        &[],
    )?;
    log_container(
        rec,
        22,
        ContainerKind::Vertical,
        views(10..16),
        &[2.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        &[],
    )?;
    log_container(rec, 23, ContainerKind::Horizontal, vec![c(21), c(22)], &[], &[3.0, 2.0])?;
    rec.log(
        "viewport",
        &ViewportBlueprint::new().with_root_container(RootContainer(uuid(23))),
    )?;
    // The time panel on the `increment` timeline, following the latest increment: a finished
    // run opens at its last state, a running one follows it.
    rec.log(
        "time_panel",
        &TimePanelBlueprint::new()
            .with_timeline(TimelineName("increment".into()))
            .with_play_state(PlayState::Following),
    )?;
    Ok(())
}

/// Logs a view's blueprint entries: its contents (entity queries) and its class, title and
/// origin, at `path` (`view/<id>`).
fn log_view(
    rec: &RecordingStream,
    path: &str,
    class: &str,
    title: &str,
    origin: &str,
    queries: impl IntoIterator<Item = String>,
) -> Result<(), rerun::RecordingStreamError> {
    use rerun::external::re_sdk_types::blueprint::archetypes::{ViewBlueprint, ViewContents};
    use rerun::external::re_sdk_types::blueprint::components::{QueryExpression, ViewClass};
    use rerun::external::re_sdk_types::components::Name;
    rec.log(
        format!("{path}/ViewContents"),
        &ViewContents::new(queries.into_iter().map(|q| QueryExpression(q.into()))),
    )?;
    rec.log(
        path,
        &ViewBlueprint::new(ViewClass(class.into()))
            .with_display_name(Name(title.into()))
            .with_space_origin(origin),
    )
}

/// Logs container `k` of the blueprint (`container/<id>`): its kind, its children's blueprint
/// paths and, when not empty, its row and column shares.
fn log_container(
    rec: &RecordingStream,
    k: u8,
    kind: rerun::external::re_sdk_types::blueprint::components::ContainerKind,
    children: Vec<String>,
    row_shares: &[f32],
    col_shares: &[f32],
) -> Result<(), rerun::RecordingStreamError> {
    use rerun::external::re_sdk_types::blueprint::archetypes::ContainerBlueprint;
    use rerun::external::re_sdk_types::blueprint::components::{ColumnShare, IncludedContent, RowShare};
    let mut arch = ContainerBlueprint::new(kind).with_contents(children.into_iter().map(|p| IncludedContent(p.into())));
    if !row_shares.is_empty() {
        arch = arch.with_row_shares(row_shares.iter().map(|&s| RowShare(s.into())));
    }
    if !col_shares.is_empty() {
        arch = arch.with_col_shares(col_shares.iter().map(|&s| ColumnShare(s.into())));
    }
    rec.log(blueprint_path("container", k), &arch)
}

/// Width and height of the stress–displacement plot in the 2-D view's units.
const PLOT_SIZE: [f64; 2] = [150.0, 100.0];

/// Axis range and tick step for data up to `max`: the step of about `n` ticks
/// ([`crate::plot::tick_step`]) and the first tick at or above `max`.
fn axis_range(max: f64, n: usize) -> (f64, f64) {
    let max = if max > 0.0 && max.is_finite() { max } else { 1.0 };
    let step = crate::plot::tick_step(max, n);
    (step * (max / step).ceil().max(1.0), step)
}

/// The stress–displacement curve (points `(gauge displacement mm, nominal stress MPa)`) as a
/// plot in the 2-D view (whose title names the axes): the curve at `curves/stress_displacement`,
/// axes with ticks and their labels below it. A 2-D view keeps the aspect ratio of its units
/// and points y down, so the data are mapped into a [`PLOT_SIZE`] frame with y up (mm against
/// MPa would draw a vertical line); the axes are re-scaled to the data at every increment.
fn log_curve_plot(rec: &RecordingStream, curve: &[[f32; 2]]) {
    let umax = curve.iter().map(|p| p[0] as f64).fold(0.0, f64::max);
    let smax = curve.iter().map(|p| p[1] as f64).fold(0.0, f64::max);
    let (xr, xs) = axis_range(umax, 4);
    let (yr, ys) = axis_range(smax, 5);
    let [w, h] = PLOT_SIZE;
    let at = |u: f64, s: f64| [(w * u / xr) as f32, (-h * s / yr) as f32];
    let pts: Vec<[f32; 2]> = curve.iter().map(|p| at(p[0] as f64, p[1] as f64)).collect();
    let _ = rec.log(
        "curves/stress_displacement",
        &rerun::LineStrips2D::new([pts])
            .with_colors([[130u8, 80, 220, 255]])
            .with_radii([0.4f32]),
    );
    let tick = 0.015 * h;
    let mut strips = vec![vec![at(0.0, yr), at(0.0, 0.0), at(xr, 0.0)]];
    let (mut pos, mut labels) = (Vec::new(), Vec::new());
    let nx = (xr / xs).round() as usize;
    for i in 0..=nx {
        let u = i as f64 * xs;
        let [x, _] = at(u, 0.0);
        strips.push(vec![[x, 0.0], [x, tick as f32]]);
        pos.push([x, (3.0 * tick) as f32]);
        labels.push(format!("{}", (u * 1e6).round() / 1e6));
    }
    let ny = (yr / ys).round() as usize;
    for i in 0..=ny {
        let s = i as f64 * ys;
        let [_, y] = at(0.0, s);
        strips.push(vec![[0.0, y], [-tick as f32, y]]);
        pos.push([(-6.0 * tick) as f32, y]);
        labels.push(format!("{}", (s * 1e6).round() / 1e6));
    }
    let _ = rec.log(
        "curves/stress_displacement/axes",
        &rerun::LineStrips2D::new(strips)
            .with_colors([[200u8, 200, 200, 255]])
            .with_radii([0.15f32]),
    );
    let _ = rec.log(
        "curves/stress_displacement/labels",
        &rerun::Points2D::new(pos)
            .with_labels(labels)
            .with_radii([0.01f32])
            .with_colors([[200u8, 200, 200, 255]])
            .with_show_labels(true),
    );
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
        let (blueprint, activation) = blueprint_messages(world).map_err(|e| e.to_string())?;
        rec.send_blueprint(blueprint, activation);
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
    let shift = COLUMN_PITCH * mesh.modelled_length;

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
        let off = -(k as f64) * ROW_PITCH * width;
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
        let off = -(k as f64) * ROW_PITCH * width;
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
        let off = -((mesh.n_plies + k) as f64) * ROW_PITCH * width;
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
        ("split_tip_shear_stress_mpa", m.split_tip.shear_stress_mpa),
        ("split_tip_plastic_shear_strain", m.split_tip.plastic_shear_strain),
        ("split_tip_initiation_index", m.split_tip.initiation_index),
        (
            "split_tip_plastic_share",
            if m.split_tip.shear_strain > 0.0 {
                m.split_tip.plastic_shear_strain / m.split_tip.shear_strain
            } else {
                0.0
            },
        ),
    ];
    for (name, v) in scalars {
        let _ = sink.rec.log(format!("curves/{name}"), &rerun::Scalars::single(v));
    }
    sink.curve
        .push([m.gauge_displacement_mm as f32, m.nominal_stress_mpa as f32]);
    log_curve_plot(&sink.rec, &sink.curve);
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
