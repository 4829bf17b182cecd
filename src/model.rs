//! Building the model from a case: mesh, plies, interfaces, dof map and boundary conditions, all
//! spawned into a bevy `World` as entities and resources.

use bevy_ecs::prelude::*;

use crate::assembly::DofMap;
use crate::cohesive::{ModeLaw, YangCoxLaw};
use crate::components::*;
use crate::config::{CaseConfig, CohesiveConfig, ConfigError, GeometryConfig};
use crate::element::GAUSS_2X2;
use crate::material::{interface_stiffness, transverse_shear_modulus, PlyLaw, PlyPoint};
use crate::mesh::{self, DntMeshParams, Mesh};
use crate::output::CsvSink;
use crate::plasticity::RambergOsgood;
use crate::resources::*;

/// Stiffness above which an interface acts as a numerical penalty rather than the physical shear
/// compliance of the plies (DESIGN.md 2.2): a warning is printed.
pub const PENALTY_WARNING_STIFFNESS: f64 = 5e5;

/// Facts about a built model, printed by `afem check`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ModelReport {
    /// Mesh nodes.
    pub nodes: usize,
    /// Quads of the shared in-plane mesh.
    pub quads: usize,
    /// Ply elements (quads × plies).
    pub ply_elements: usize,
    /// Interface elements.
    pub interface_elements: usize,
    /// Total dofs.
    pub dofs: usize,
    /// Free dofs.
    pub free_dofs: usize,
    /// Interface stiffness (x, y) per interface (N/mm³).
    pub interface_stiffness: Vec<[f64; 2]>,
    /// Largest and smallest element edge in the refined zone (mm).
    pub refined_size: (f64, f64),
    /// Cohesive-zone length estimates (mode I across fibres with E2, mode II with G12), per ply (mm).
    pub zone_lengths: Vec<[f64; 2]>,
    /// Warnings (penalty stiffness, unresolved cohesive zones).
    pub warnings: Vec<String>,
}

fn invalid(case: &CaseConfig, field: &str, value: String, allowed: String) -> ConfigError {
    ConfigError::Invalid {
        file: case.source.clone(),
        field: field.into(),
        value,
        allowed,
    }
}

/// The in-plane mesh of a case.
pub fn build_mesh(case: &CaseConfig) -> Result<Mesh, ConfigError> {
    let m = &case.mesh;
    let res = match &case.geometry {
        GeometryConfig::Dnt {
            width,
            length,
            notch_depth,
            notch_angle_deg,
        } => mesh::dnt_quarter(&DntMeshParams {
            width: *width,
            length: *length,
            notch_depth: *notch_depth,
            notch_angle_deg: *notch_angle_deg,
            element_size: m.element_size,
            refine_length: m.refine_length,
            refine_below: m.refine_below,
            growth: m.growth,
            max_size: m.max_size,
            blend_length: None,
        }),
        GeometryConfig::Strip { length, width } => {
            let nx = m.nx.unwrap_or(((length / m.element_size).round() as usize).max(1));
            let ny = m.ny.unwrap_or(((width / m.element_size).round() as usize).max(1));
            let a0 = case.boundary.dcb_notch_length;
            if a0 > 0.0 && ny % 2 == 0 {
                return Err(invalid(
                    case,
                    "mesh.ny",
                    format!("{ny}"),
                    "an odd number of element rows when boundary.dcb_notch_length > 0".into(),
                ));
            }
            mesh::strip(*length, *width, nx, ny).map(|mut mesh| {
                if a0 > 0.0 {
                    let mid = 0.5 * width;
                    let keep: Vec<bool> = (0..mesh.quads.len())
                        .map(|q| {
                            let c = mesh.centroid(q);
                            !((c[1] - mid).abs() < 1e-9 * width && c[0] < a0)
                        })
                        .collect();
                    mesh.retain_quads(&keep);
                }
                mesh
            })
        }
    };
    res.map_err(|e| match e {
        mesh::MeshError::TooManyElements { elements, limit } => invalid(
            case,
            "mesh.element_size",
            format!("{:?} ({elements} elements or more)", m.element_size),
            format!("a size that gives at most {limit} elements with this geometry and grading"),
        ),
        mesh::MeshError::InvalidParameter { name, value, allowed } => invalid(
            case,
            &format!("mesh ({name} of the mesh generator)"),
            value.to_string(),
            allowed,
        ),
    })
}

/// The Yang & Cox law from cohesive parameters and the sliding stiffnesses.
pub fn cohesive_law(c: &CohesiveConfig, kx: f64, ky: f64) -> YangCoxLaw {
    let kn = kx.max(ky);
    YangCoxLaw {
        modes: [
            ModeLaw {
                strength: c.sigma_n,
                toughness: c.g_ic,
                stiffness: kn,
                plateau: c.plateau,
            },
            ModeLaw {
                strength: c.tau_s,
                toughness: c.g_iic,
                stiffness: kx,
                plateau: c.plateau,
            },
            ModeLaw {
                strength: c.tau_t(),
                toughness: c.g_iiic(),
                stiffness: ky,
                plateau: c.plateau,
            },
        ],
    }
}

/// Ply law of ply `i`.
pub fn ply_law(case: &CaseConfig, i: usize) -> PlyLaw {
    let p = &case.plies[i];
    let m = case.ply_material(i);
    PlyLaw {
        e1: m.e1,
        e2: m.e2,
        nu12: m.nu12,
        g12: m.g12,
        angle: p.angle_deg.to_radians(),
        shear: if case.mechanisms.shear_nonlinearity && p.shear_nonlinearity {
            m.shear_nonlinearity.map(|s| RambergOsgood {
                g12: m.g12,
                tau0: s.tau0,
                alpha: s.alpha,
                n: s.n,
            })
        } else {
            None
        },
        rupture_strain: if case.mechanisms.fibre_rupture {
            m.fibre_rupture.map(|f| f.strain)
        } else {
            None
        },
    }
}

/// Builds the world: resources, schedules and every entity. `out_dir` (if any) opens the CSV sink.
pub fn build_world(case: &CaseConfig, threads: usize) -> Result<(World, ModelReport), ConfigError> {
    bevy_tasks::ComputeTaskPool::get_or_init(|| bevy_tasks::TaskPoolBuilder::new().num_threads(threads.max(1)).build());
    let mesh = build_mesh(case)?;
    let n_nodes = mesh.nodes.len();
    let n_plies = case.plies.len();
    let mut report = ModelReport {
        nodes: n_nodes,
        quads: mesh.quads.len(),
        ply_elements: mesh.quads.len() * n_plies,
        interface_elements: mesh.quads.len() * n_plies.saturating_sub(1),
        ..Default::default()
    };

    // Geometry facts.
    let (modelled_width, modelled_length, symmetric_gauge) = match &case.geometry {
        GeometryConfig::Dnt { width, length, .. } => (width / 2.0, length / 2.0, 2.0),
        GeometryConfig::Strip { length, width } => match case.boundary.load_axis {
            crate::config::LoadAxis::X => (*width, *length, 1.0),
            crate::config::LoadAxis::Y => (*length, *width, 1.0),
        },
    };
    let gauge_x = case.output.gauge_x.unwrap_or(modelled_length);
    if !(0.0..=modelled_length).contains(&gauge_x) {
        return Err(invalid(
            case,
            "output.gauge_x",
            format!("{gauge_x}"),
            format!("[0, {modelled_length}]"),
        ));
    }

    // Interfaces.
    let mut models = Vec::new();
    for i in 0..n_plies.saturating_sub(1) {
        let (pa, pb) = (&case.plies[i], &case.plies[i + 1]);
        let (ma, mb) = (case.ply_material(i), case.ply_material(i + 1));
        let k_dir = |dir: f64| {
            let ga = transverse_shear_modulus(ma.g12, ma.g23(), pa.angle_deg.to_radians(), dir);
            let gb = transverse_shear_modulus(mb.g12, mb.g23(), pb.angle_deg.to_radians(), dir);
            interface_stiffness(pa.thickness, ga, pb.thickness, gb)
        };
        let (kx, ky) = match case.interface.stiffness {
            Some(k) => (k, k),
            None => (k_dir(0.0), k_dir(std::f64::consts::FRAC_PI_2)),
        };
        if kx.max(ky) >= PENALTY_WARNING_STIFFNESS {
            report.warnings.push(format!(
                "interface {i}: stiffness {:.3e} N/mm³ acts as a penalty, not the plies' shear compliance (physical ≈ {:.3e}); transverse-crack spacing and split–delamination coupling change (DESIGN.md 2.2)",
                kx.max(ky),
                k_dir(0.0)
            ));
        }
        report.interface_stiffness.push([kx, ky]);
        let coh = case.interface.cohesive.or(ma.cohesive);
        let model = match (case.mechanisms.delamination, coh) {
            (true, Some(c)) => {
                let law = cohesive_law(&c, kx, ky);
                law.check().map_err(|e| {
                    invalid(
                        case,
                        if case.interface.cohesive.is_some() {
                            "interface.cohesive"
                        } else {
                            "interface.stiffness"
                        },
                        format!("{e}"),
                        "an admissible law: δ3 > δ2 ≥ δ1, i.e. K > σ̂²/(2Γ) for the triangle".into(),
                    )
                })?;
                InterfaceModel::Cohesive(law)
            }
            _ => InterfaceModel::Elastic { kx, ky },
        };
        models.push(model);
    }

    // Zone lengths against the refined element size.
    let (hmax, hmin) = match &case.geometry {
        GeometryConfig::Dnt {
            length,
            width,
            notch_depth,
            ..
        } => mesh.size_range_in(
            0.0,
            case.mesh.refine_length.min(length / 2.0),
            width / 2.0 - notch_depth - case.mesh.refine_below,
            width / 2.0,
        ),
        GeometryConfig::Strip { length, width } => mesh.size_range_in(0.0, *length, 0.0, *width),
    };
    report.refined_size = (hmax, hmin);
    for i in 0..n_plies {
        let m = case.ply_material(i);
        if let Some(c) = m.cohesive {
            let l1 = crate::cohesive::ModeLaw::triangular(c.sigma_n, c.g_ic, 1e9).zone_length(m.e2);
            let l2 = crate::cohesive::ModeLaw::triangular(c.tau_s, c.g_iic, 1e9).zone_length(m.g12);
            report.zone_lengths.push([l1, l2]);
            if hmax > l1 && case.mechanisms.intra_ply_cracking && case.plies[i].cracking {
                report.warnings.push(format!(
                    "ply {i}: element size {hmax:.3} mm exceeds the mode I cohesive-zone length estimate {l1:.3} mm"
                ));
            }
        }
    }

    // Delamination: element size against the mode II zone of the interface law (with the shear
    // modulus G12 of the upper ply).
    if case.mechanisms.delamination {
        for (i, model) in models.iter().enumerate() {
            if let InterfaceModel::Cohesive(l) = model {
                let lz = l.modes[1].zone_length(case.ply_material(i).g12);
                if hmax > lz {
                    report.warnings.push(format!(
                        "interface {i}: element size {hmax:.3} mm exceeds the mode II cohesive-zone length estimate {lz:.3} mm"
                    ));
                }
            }
        }
    }

    // Dofs and boundary conditions.
    let n_dofs = 2 * n_plies * n_nodes;
    let dof = |p: usize, n: usize, c: usize| 2 * (p * n_nodes + n) + c;
    let loaded: Vec<usize> = case
        .boundary
        .loaded_plies
        .clone()
        .unwrap_or_else(|| (0..n_plies).collect());
    let mut pres = Vec::new();
    let mut load_dofs = Vec::new();
    // Load axis a (0 = x, 1 = y) and transverse axis b: u_a = 0 on the start face, u_a = U on the
    // end face; symmetry or a single-node fix for u_b.
    let axis = match (&case.geometry, case.boundary.load_axis) {
        (GeometryConfig::Strip { .. }, crate::config::LoadAxis::Y) => 1,
        _ => 0,
    };
    let (start, end, side) = if axis == 0 {
        (&mesh.sets.x_min, &mesh.sets.x_max, &mesh.sets.y_min)
    } else {
        (&mesh.sets.y_min, &mesh.sets.y_max, &mesh.sets.x_min)
    };
    let b = 1 - axis;
    let gauge_point = if axis == 0 {
        [gauge_x, case.output.gauge_y]
    } else {
        [case.output.gauge_y, gauge_x]
    };
    let gauge = (mesh.nearest_node(gauge_point), symmetric_gauge, axis);
    let dcb = matches!(case.geometry, GeometryConfig::Strip { .. }) && case.boundary.dcb;
    if dcb {
        let GeometryConfig::Strip { width, .. } = &case.geometry else {
            unreachable!()
        };
        let mid = width / 2.0;
        for p in 0..n_plies {
            for &n in &mesh.sets.x_max {
                pres.push((dof(p, n, 0), 0.0));
                pres.push((dof(p, n, 1), 0.0));
            }
            for &n in &mesh.sets.x_min {
                let y = mesh.nodes[n][1];
                if (y - mid).abs() < 1e-9 * width {
                    continue;
                }
                let f = if y > mid { 0.5 } else { -0.5 };
                pres.push((dof(p, n, 1), f));
                if y > mid {
                    load_dofs.push(dof(p, n, 1));
                }
            }
        }
    }
    for p in (0..n_plies).filter(|_| !dcb) {
        for &n in start {
            pres.push((dof(p, n, axis), 0.0));
        }
        match &case.geometry {
            GeometryConfig::Dnt { .. } => {
                for &n in side {
                    pres.push((dof(p, n, b), 0.0));
                }
            }
            GeometryConfig::Strip { .. } => {
                if case.boundary.fix_uy_everywhere {
                    for n in 0..n_nodes {
                        pres.push((dof(p, n, b), 0.0));
                    }
                } else if case.boundary.y_symmetry {
                    for &n in side {
                        pres.push((dof(p, n, b), 0.0));
                    }
                } else if p == 0 {
                    // Rigid-body fix of the transverse translation: one node of the top ply only
                    // (the interfaces carry it to the other plies without constraining their sliding).
                    pres.push((dof(p, mesh.nearest_node([0.0, 0.0]), b), 0.0));
                }
            }
        }
    }
    for &p in loaded.iter().filter(|_| !dcb) {
        for &n in end {
            pres.push((dof(p, n, axis), 1.0));
            load_dofs.push(dof(p, n, axis));
        }
    }
    let map = DofMap::new(n_dofs, &pres);
    report.dofs = n_dofs;
    report.free_dofs = map.n_free;

    let mut world = World::new();
    world.insert_resource(Case(case.clone()));
    world.insert_resource(Dofs {
        u: vec![0.0; n_dofs],
        u_committed: vec![0.0; n_dofs],
        du_prescribed: vec![0.0; n_dofs],
        map,
        load_dofs,
        topology: 0,
        base_prescribed: pres.clone(),
        ghost_parent: Default::default(),
        ghost_inherits: Default::default(),
    });
    world.insert_resource(GlobalSystem {
        built_for: u64::MAX,
        ..Default::default()
    });
    world.insert_resource(InterfaceModels(models));
    let crack_laws: Vec<Option<YangCoxLaw>> = (0..n_plies)
        .map(|i| {
            let m = case.ply_material(i);
            let k = case.cracking.stiffness;
            m.cohesive
                .filter(|_| case.mechanisms.intra_ply_cracking && case.plies[i].cracking)
                .map(|c| cohesive_law(&c, k, k))
        })
        .collect();
    for (i, l) in crack_laws.iter().enumerate() {
        if let Some(l) = l {
            l.check().map_err(|e| {
                invalid(
                    case,
                    "cracking.stiffness",
                    format!("{e} (ply {i})"),
                    "K > σ̂²/(2Γ) in modes I and II".into(),
                )
            })?;
        }
    }
    world.insert_resource(CrackLaws(crack_laws));
    // Fibre-line windows of the rupture check (`fibre_rupture.averaging_length` > 0 only).
    let mirror_x0 = matches!(case.geometry, GeometryConfig::Dnt { .. });
    let per_ply = (0..n_plies)
        .map(|i| {
            let m = case.ply_material(i);
            let len = m.fibre_rupture.map_or(0.0, |f| f.averaging_length);
            (case.mechanisms.fibre_rupture && len > 0.0).then(|| {
                let a = case.plies[i].angle_deg.to_radians();
                crate::systems::damage::fibre_windows(&mesh.nodes, &mesh.quads, [a.cos(), a.sin()], len, mirror_x0)
            })
        })
        .collect();
    world.insert_resource(crate::systems::damage::FibreWindows { per_ply });
    world.insert_resource(LoadState::default());
    world.insert_resource(TangentMode::default());
    world.insert_resource(Equilibrium::default());
    world.insert_resource(StageTimers::default());
    world.insert_resource(Measures::default());
    world.insert_resource(History::default());
    world.insert_resource(RunInfo {
        start: std::time::Instant::now(),
        threads,
    });
    world.insert_resource(CsvSink::default());
    world.insert_resource(crate::output::PatternSink::default());
    world.insert_resource(crate::output::RuptureSink::default());
    world.insert_resource(crate::systems::solve::DamageChanged(false));
    crate::systems::solve::SolveLedgers::default().restore(&mut world);
    world.insert_resource(crate::pipeline::RelaxationSteps::default());
    world.insert_resource(crate::pipeline::RuptureSteps::default());
    world.insert_resource(crate::resources::AssemblyOrder::default());
    world.insert_resource(crate::pipeline::PathFollowingStats::default());
    world.insert_resource(crate::systems::damage::PendingDamage::default());

    // Entities: plies, ply elements, interface elements.
    let mut ply_entities = Vec::new();
    let mut topo = Topology::default();
    for (i, p) in case.plies.iter().enumerate() {
        let m = case.ply_material(i);
        let e = world
            .spawn((
                Ply {
                    index: i,
                    angle_rad: p.angle_deg.to_radians(),
                    thickness_mm: p.thickness,
                    material: p.material.clone(),
                },
                PlyParams {
                    law: ply_law(case, i),
                    cracking: p.cracking && case.mechanisms.intra_ply_cracking,
                    strengths: m.cohesive.map(|c| (c.sigma_n, c.tau_s)),
                },
            ))
            .id();
        ply_entities.push(e);
    }
    for (i, &pe) in ply_entities.iter().enumerate() {
        let batch: Vec<_> = mesh
            .quads
            .iter()
            .enumerate()
            .map(|(q, nodes)| {
                let dofs: Vec<usize> = nodes.iter().flat_map(|&n| [dof(i, n, 0), dof(i, n, 1)]).collect();
                (
                    PlyElement {
                        ply: pe,
                        ply_index: i,
                        quad: q,
                        nodes: *nodes,
                    },
                    ElementDofs(dofs),
                    ScatterSlots::default(),
                    LocalSystem::zeros(8),
                    PlyIntegration {
                        points: GAUSS_2X2.to_vec(),
                        committed: vec![PlyPoint::default(); 4],
                        trial: vec![PlyPoint::default(); 4],
                    },
                    (
                        ElementAverage::default(),
                        InitiationIndex(0.0),
                        EnergyState::default(),
                        FibreRupture::default(),
                    ),
                )
            })
            .collect();
        let ids: Vec<Entity> = world.spawn_batch(batch).collect();
        topo.ply_elements.push(ids);
    }
    for i in 0..n_plies.saturating_sub(1) {
        let batch: Vec<_> = mesh
            .quads
            .iter()
            .enumerate()
            .map(|(q, nodes)| {
                let lower = nodes.iter().flat_map(|&n| [dof(i + 1, n, 0), dof(i + 1, n, 1)]);
                let upper = nodes.iter().flat_map(|&n| [dof(i, n, 0), dof(i, n, 1)]);
                (
                    InterfaceElement {
                        upper: ply_entities[i],
                        lower: ply_entities[i + 1],
                        index: i,
                        quad: q,
                        nodes: *nodes,
                    },
                    ElementDofs(lower.chain(upper).collect()),
                    ScatterSlots::default(),
                    LocalSystem::zeros(16),
                    InterfacePoints::gauss(),
                    EnergyState::default(),
                )
            })
            .collect();
        let ids: Vec<Entity> = world.spawn_batch(batch).collect();
        topo.interfaces.push(ids);
    }
    topo.plies = ply_entities.clone();
    topo.node_neighbours = mesh.node_neighbours();
    topo.edge_neighbours = mesh.edge_neighbours();
    world.insert_resource(topo);
    world.insert_resource(MeshGeometry {
        mesh,
        n_plies,
        modelled_width,
        modelled_length,
        thickness: case.total_thickness(),
        gauge,
    });
    crate::pipeline::add_schedules(&mut world);
    Ok((world, report))
}
