//! Measures of the current state (DESIGN.md 5 and 5.1): load, displacements, energies, damage.

use bevy_ecs::prelude::*;

use crate::components::{
    EnergyState, InterfaceElement, InterfacePoints, PlyElement, PlyIntegration,
};
use crate::element::physical_derivatives;
use crate::resources::{
    Dofs, Equilibrium, GlobalSystem, History, LoadState, Measures, MeshGeometry, RunInfo,
};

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
    mut m: ResMut<Measures>,
    plies: Query<(
        &PlyElement,
        &PlyIntegration,
        &EnergyState,
        &crate::components::FibreRupture,
    )>,
    interfaces: Query<(&InterfaceElement, &InterfacePoints, &EnergyState)>,
) {
    let f: f64 = dofs.load_dofs.iter().map(|&d| sys.force[d]).sum();
    let (gn, gfac, axis) = mesh.gauge;
    let nplies = mesh.n_plies;
    let gauge = gfac
        * (0..nplies)
            .map(|p| dofs.u[mesh.dof(p, gn, axis)])
            .sum::<f64>()
        / nplies as f64;
    // External work: trapezoid over the prescribed dofs.
    let prev = history.rows.last();
    let forces: Vec<f64> = dofs
        .map
        .prescribed
        .iter()
        .map(|&(d, _)| sys.force[d])
        .collect();
    let mut work = prev.map(|r| r.external_work_mj).unwrap_or(0.0);
    for (k, &(d, _)) in dofs.map.prescribed.iter().enumerate() {
        let f_old = prev
            .and_then(|r| r.prescribed_forces.get(k).copied())
            .unwrap_or(0.0);
        work += 0.5 * (f_old + forces[k]) * (dofs.u[d] - dofs.u_committed[d]);
    }
    let (mut stored, mut plastic, mut ex, mut ey, mut vol) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let nodes = &mesh.mesh.nodes;
    let (mut rupture_energy, mut ruptures) = (0.0, 0usize);
    for (el, ip, e, fr) in plies.iter() {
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
    for (ie, ip, e) in interfaces.iter() {
        stored += e.stored;
        delam += e.dissipated;
        let area = mesh.mesh.quad_area(ie.quad) / 4.0;
        for (st, out) in ip.trial.iter().zip(&ip.out) {
            if st.failed || out.damage >= 1.0 {
                area_failed += area;
            } else if out.damage > 0.0 {
                area_process += area;
            }
        }
    }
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
        ..Default::default()
    };
}
