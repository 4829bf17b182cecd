//! Measures of the current state (DESIGN.md 5 and 5.1): load, displacements, energies, damage.

use bevy_ecs::prelude::*;

use std::collections::BTreeMap;

use crate::components::{
    CohesiveSegment, CrackInstance, CrackKind, EnergyState, InterfaceElement, InterfacePoints, PlyElement,
    PlyIntegration, SegmentPoints,
};
use crate::element::physical_derivatives;
use crate::resources::{
    Dofs, Equilibrium, GlobalSystem, History, LoadState, Measures, MeshGeometry, RunInfo, SplitTipState,
};

/// Damage state of an interface point, as the measures count it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointState {
    /// Before the peak traction.
    Intact,
    /// Softening started (a shear separation past the peak), not failed: the process zone.
    Softening,
    /// Failed for good (delaminated).
    Failed,
}

/// The [`PointState`] of an interface point under its interface model.
pub fn interface_point_state(
    model: &crate::resources::InterfaceModel,
    st: &crate::cohesive::CohesivePoint,
) -> PointState {
    if st.failed {
        return PointState::Failed;
    }
    match model {
        crate::resources::InterfaceModel::Cohesive(l)
            if st.max_separation[1] > l.modes[1].delta2() || st.max_separation[2] > l.modes[2].delta2() =>
        {
            PointState::Softening
        }
        _ => PointState::Intact,
    }
}

/// Computes the response of the equilibrated state: reaction F, nominal stress
/// σ = F / (modelled width · Σt), gauge displacement, energy ledger
/// (W_ext by the trapezoid rule on the prescribed dofs), delaminated and process-zone areas.
#[allow(clippy::too_many_arguments)]
pub fn measure_response(
    mesh: Res<MeshGeometry>,
    dofs: Res<Dofs>,
    sys: Res<GlobalSystem>,
    load: Res<LoadState>,
    eq: Res<Equilibrium>,
    history: Res<History>,
    info: Res<RunInfo>,
    models: Res<crate::resources::InterfaceModels>,
    mut m: ResMut<Measures>,
    order: Res<crate::resources::AssemblyOrder>,
    plies: Query<(
        &PlyElement,
        &PlyIntegration,
        &EnergyState,
        &crate::components::FibreRupture,
        &crate::components::ElementAverage,
    )>,
    interfaces: Query<(&InterfaceElement, &InterfacePoints, &EnergyState)>,
) {
    let f: f64 = dofs.load_dofs.iter().map(|&d| sys.force[d]).sum();
    let (gn, gfac, axis) = mesh.gauge;
    let nplies = mesh.n_plies;
    let gauge = gfac * (0..nplies).map(|p| dofs.u[mesh.dof(p, gn, axis)]).sum::<f64>() / nplies as f64;
    // External work: trapezoid over the prescribed dofs.
    let prev = history.rows.last();
    let forces: Vec<(usize, f64)> = dofs.map.prescribed.iter().map(|&(d, _)| (d, sys.force[d])).collect();
    let mut work = prev.map(|r| r.external_work_mj).unwrap_or(0.0);
    if let Some(w) = eq.round_work {
        // Dissipation control: U moved in every damage round; `solve_equilibrium` summed them.
        work += w;
    } else {
        for &(d, f_new) in if eq.first_forces.is_empty() {
            &forces
        } else {
            &eq.first_forces
        } {
            let f_old = prev.map(|r| r.prescribed_force(d)).unwrap_or(0.0);
            work += 0.5 * (f_old + f_new) * (dofs.u[d] - dofs.u_committed[d]);
        }
    }
    let (mut stored, mut plastic, mut ex, mut ey, mut vol) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let nodes = &mesh.mesh.nodes;
    let (mut rupture_energy, mut ruptures) = (0.0, 0usize);
    for (el, ip, e, fr, _) in order.entities.iter().filter_map(|&e| plies.get(e).ok()) {
        stored += e.stored;
        plastic += e.dissipated;
        if fr.ruptured {
            ruptures += 1;
            rupture_energy += fr.dissipated_mj;
        }
        let xy = el.nodes.map(|n| nodes[n]);
        for (pt, st) in ip.points.iter().zip(&ip.trial) {
            let (_, det) = physical_derivatives(&xy, pt[0], pt[1]);
            let w = pt[2] * det;
            ex += w * st.strain[0];
            ey += w * st.strain[1];
            vol += w;
        }
    }
    let (mut delam, mut area_failed, mut area_process) = (0.0, 0.0, 0.0);
    for (ie, ip, e) in order.entities.iter().filter_map(|&e| interfaces.get(e).ok()) {
        stored += e.stored;
        delam += e.dissipated;
        let xy = ie.nodes.map(|n| nodes[n]);
        for (st, pt) in ip.trial.iter().zip(&ip.points) {
            let area = pt.w * physical_derivatives(&xy, pt.xi, pt.eta).1;
            match interface_point_state(&models.0[ie.index], st) {
                PointState::Failed => area_failed += area,
                PointState::Softening => area_process += area,
                PointState::Intact => {}
            }
        }
    }
    let mut delaminated_quads: Vec<usize> = interfaces
        .iter()
        .filter(|(_, ip, _)| ip.trial.iter().any(|p| p.failed))
        .map(|(ie, _, _)| ie.quad)
        .collect();
    delaminated_quads.sort_unstable();
    let max_fibre_strain_delaminated = plies
        .iter()
        .filter(|(el, ..)| delaminated_quads.binary_search(&el.quad).is_ok())
        .map(|(.., avg)| avg.strain_local[0])
        .fold(0.0, f64::max);
    let dissipated = plastic + delam + rupture_energy;
    let stress = f / (mesh.modelled_width * mesh.thickness);
    *m = Measures {
        increment: load.increment + 1,
        applied_displacement_mm: load.applied,
        gauge_displacement_mm: gauge,
        nominal_stress_mpa: stress,
        reaction_force_n: f,
        delaminated_area_mm2: area_failed,
        dissipated_energy_mj: dissipated,
        external_work_mj: work,
        newton_iterations: eq.iterations,
        relative_residual: eq.residual,
        wall_time_s: info.start.elapsed().as_secs_f64(),
        stored_energy_mj: stored,
        delamination_energy_mj: delam,
        plastic_energy_mj: plastic,
        crack_energy_mj: 0.0,
        fibre_ruptures: ruptures,
        rupture_energy_mj: rupture_energy,
        energy_balance_error: if work.abs() > 1e-300 {
            (work - stored - dissipated).abs() / work.abs()
        } else {
            0.0
        },
        process_zone_area_mm2: area_process,
        nominal_strain_x: ex / vol.max(1e-300),
        nominal_strain_y: ey / vol.max(1e-300),
        prescribed_forces: forces,
        conjugate_load_n: crate::systems::solve::conjugate_load(&dofs, &sys.force),
        max_fibre_strain_delaminated,
        ..Default::default()
    };
}

/// Crack measures (DESIGN.md 5.1) of the current state.
#[derive(Clone, Copy, Debug, Default)]
pub struct CrackMeasures {
    /// Split length: x extent from the notch plane of the 0° crack that starts at the notch tip (mm).
    pub split_length: f64,
    /// Part of the split past peak traction (mm).
    pub split_open_length: f64,
    /// Transverse crack instances.
    pub transverse: usize,
    /// Transverse cracks crossing the band along the split per mm of split (DNT), or per mm of
    /// length (strips).
    pub density: f64,
    /// Delamination wedge angle (degrees).
    pub wedge_angle: f64,
    /// Open transverse cracks: transverse instances with at least one failed cohesive point
    /// (traction-free somewhere, what an X-ray would show).
    pub open_transverse: usize,
    /// Open transverse cracks crossing the band along the split per mm of split (DNT), or per mm
    /// of length (strips).
    pub open_density: f64,
    /// Crack instances.
    pub cracks: usize,
    /// Cut elements.
    pub cut_elements: usize,
    /// The element across the split's growing tip, if the split has one inside the mesh.
    pub split_tip: Option<SplitTipState>,
}

/// The [`SplitTipState`] of the crack `crack`: its tip farther along x (the split grows away
/// from the notch plane), and the element of the same ply across that tip's edge.
fn split_tip_state(world: &mut World, crack: &CrackInstance) -> Option<SplitTipState> {
    let tip = if crack.tips[1].point[0] > crack.tips[0].point[0] {
        crack.tips[1]
    } else {
        crack.tips[0]
    };
    let quad = tip.neighbour?;
    let mut q = world.query::<(
        &PlyElement,
        &crate::components::ElementAverage,
        &crate::components::InitiationIndex,
    )>();
    q.iter(world)
        .find(|(el, ..)| el.ply_index == crack.ply_index && el.quad == quad)
        .map(|(_, avg, f)| SplitTipState {
            quad,
            shear_stress_mpa: avg.stress_local[2].abs(),
            shear_stress_at_tip_mpa: avg.tip_stress_local.map_or(0.0, |t| t[2].abs()),
            shear_strain: avg.strain_local[2].abs(),
            plastic_shear_strain: avg.plastic_shear,
            initiation_index: f.0,
        })
}

/// Computes the crack measures from the crack instances, segments and interface damage.
pub fn crack_measures(world: &mut World) -> CrackMeasures {
    let mesh = world.resource::<MeshGeometry>().clone();
    let laws = world.resource::<crate::resources::CrackLaws>().clone();
    let case = world.resource::<crate::resources::Case>().0.clone();
    let mut m = CrackMeasures::default();
    let tip = mesh.mesh.sets.notch_tip;
    let y_tip = tip.map(|t| mesh.mesh.nodes[t][1]);
    // Cracks by (ply, smallest cut quad) and segments by the stable assembly order, so that the
    // sums below do not depend on the ECS's archetype order.
    let mut q = world.query::<(Entity, &CrackInstance)>();
    let mut cracks: Vec<(Entity, CrackInstance)> = q.iter(world).map(|(e, c)| (e, c.clone())).collect();
    cracks.sort_by_key(|(_, c)| (c.ply_index, c.quads.iter().copied().min().unwrap_or(usize::MAX)));
    m.cracks = cracks.len();
    let segs: Vec<(CohesiveSegment, SegmentPoints)> = world
        .resource::<crate::resources::AssemblyOrder>()
        .entities
        .iter()
        .filter_map(|&e| {
            Some((
                world.get::<CohesiveSegment>(e)?.clone(),
                world.get::<SegmentPoints>(e)?.clone(),
            ))
        })
        .collect();
    m.cut_elements = segs.len();
    let split = tip.and_then(|t| {
        cracks
            .iter()
            .find(|(_, c)| c.kind == CrackKind::Splitting && c.quads.iter().any(|&q| mesh.mesh.quads[q].contains(&t)))
            .map(|(e, _)| *e)
    });
    if let Some(se) = split {
        if let Some((_, ci)) = cracks.iter().find(|(e, _)| *e == se) {
            m.split_tip = split_tip_state(world, ci);
        }
        for (s, sp) in segs.iter().filter(|(s, _)| s.crack == se) {
            m.split_length = m.split_length.max(s.a[0].max(s.b[0]));
            if let Some(Some(law)) = laws.0.get(s.ply_index) {
                let d1 = [law.modes[0].delta1(), law.modes[1].delta1()];
                let open = sp
                    .trial
                    .iter()
                    .any(|p| p.failed || p.max_separation[0] > d1[0] || p.max_separation[1] > d1[1]);
                if open {
                    m.split_open_length = m.split_open_length.max(s.a[0].max(s.b[0]));
                }
            }
        }
    }
    let transverse: Vec<&(Entity, CrackInstance)> =
        cracks.iter().filter(|(_, c)| c.kind == CrackKind::Transverse).collect();
    m.transverse = transverse.len();
    let open_cracks: std::collections::BTreeSet<Entity> = segs
        .iter()
        .filter(|(_, sp)| sp.trial.iter().any(|p| p.failed))
        .map(|(s, _)| s.crack)
        .collect();
    let open: Vec<&(Entity, CrackInstance)> = transverse
        .iter()
        .copied()
        .filter(|(e, _)| open_cracks.contains(e))
        .collect();
    m.open_transverse = open.len();
    match (y_tip, &case.geometry) {
        (Some(yt), _) if m.split_length > 0.0 => {
            let band = 2.0 * case.mesh.element_size;
            let crossing = |set: &[&(Entity, CrackInstance)]| {
                set.iter()
                    .filter(|(e, _)| {
                        segs.iter().any(|(s, _)| {
                            s.crack == *e
                                && s.a[0].min(s.b[0]) <= m.split_length
                                && (s.a[1].min(s.b[1]) - yt) <= band
                                && (yt - s.a[1].max(s.b[1])) <= band
                        })
                    })
                    .count()
            };
            m.density = crossing(&transverse) as f64 / m.split_length;
            m.open_density = crossing(&open) as f64 / m.split_length;
        }
        (None, crate::config::GeometryConfig::Strip { length, .. }) => {
            m.density = m.transverse as f64 / length;
            m.open_density = m.open_transverse as f64 / length;
        }
        _ => {}
    }
    // Wedge angle: width of the failed interface zone from the split line per column, fitted
    // linearly against x over the delaminated length.
    if let (Some(yt), true) = (y_tip, m.split_length > 0.0) {
        let h = case.mesh.element_size;
        let mut cols: BTreeMap<i64, f64> = BTreeMap::new();
        let order = world.resource::<crate::resources::AssemblyOrder>();
        let ifaces = order
            .entities
            .iter()
            .filter_map(|&e| Some((world.get::<InterfaceElement>(e)?, world.get::<InterfacePoints>(e)?)));
        for (ie, ip) in ifaces {
            let xy = ie.nodes.map(|n| mesh.mesh.nodes[n]);
            for (pt, st) in ip.points.iter().zip(&ip.trial) {
                if !st.failed {
                    continue;
                }
                let n = crate::element::shape(pt.xi, pt.eta);
                let (x, y) = (0..4).fold((0.0, 0.0), |acc, a| (acc.0 + n[a] * xy[a][0], acc.1 + n[a] * xy[a][1]));
                let w = (y - yt).abs();
                let c = cols.entry((x / h).floor() as i64).or_insert(0.0);
                *c = c.max(w);
            }
        }
        let pts: Vec<(f64, f64)> = cols.iter().map(|(&k, &w)| ((k as f64 + 0.5) * h, w)).collect();
        if let Some(a) = fitted_angle_deg(&pts) {
            m.wedge_angle = a;
        }
    }
    m
}

/// The angle (degrees) of the least-squares line through `pts` (x, width): atan of the slope's
/// magnitude (DESIGN 5.1's wedge fit); None for fewer than three points or a single x.
pub fn fitted_angle_deg(pts: &[(f64, f64)]) -> Option<f64> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx).powi(2))
    });
    (sxx > 0.0).then(|| (sxy / sxx).abs().atan().to_degrees())
}

/// Adds the crack measures and the crack energy to the current measures.
pub fn measure_cracks(world: &mut World) {
    let cm = crack_measures(world);
    let (mut crack_energy, mut crack_stored) = (0.0, 0.0);
    let mut viscous = 0.0;
    for &ent in &world.resource::<crate::resources::AssemblyOrder>().entities {
        let Some(e) = world.get::<EnergyState>(ent) else {
            continue;
        };
        if world.get::<CohesiveSegment>(ent).is_some() {
            crack_energy += e.dissipated;
            crack_stored += e.stored;
            viscous += e.viscous;
        } else if world.get::<InterfaceElement>(ent).is_some() {
            viscous += e.viscous;
        }
    }
    // The gap W − U − D carried from the last increment, and the dynamic release so far.
    let (gap_before, release_before) = world
        .resource::<crate::resources::History>()
        .rows
        .last()
        .map(|r| {
            let g = r.external_work_mj - r.stored_energy_mj - r.dissipated_energy_mj - r.dynamic_release_mj;
            (g, r.dynamic_release_mj)
        })
        .unwrap_or((0.0, 0.0));
    let unstable = world.resource::<crate::resources::LoadState>().unstable_step;
    let mut m = world.resource_mut::<Measures>();
    m.split_length_mm = cm.split_length;
    m.split_open_length_mm = cm.split_open_length;
    m.transverse_cracks = cm.transverse;
    m.transverse_crack_density_per_mm = cm.density;
    m.open_transverse_cracks = cm.open_transverse;
    m.open_transverse_crack_density_per_mm = cm.open_density;
    m.delamination_angle_deg = cm.wedge_angle;
    m.split_tip = cm.split_tip.unwrap_or_default();
    m.cracks = cm.cracks;
    m.cut_elements = cm.cut_elements;
    m.crack_energy_mj = crack_energy;
    m.viscous_energy_mj = viscous;
    m.stored_energy_mj += crack_stored;
    m.dissipated_energy_mj += crack_energy;
    let w = m.external_work_mj;
    let gap = w - m.stored_energy_mj - m.dissipated_energy_mj;
    m.dynamic_release_mj = if unstable {
        release_before + (gap - release_before - gap_before)
    } else {
        release_before
    };
    m.energy_balance_error = if w.abs() > 1e-300 {
        (gap - m.dynamic_release_mj).abs() / w.abs()
    } else {
        0.0
    };
}
