//! Assembly: element kernels in parallel into per-entity buffers, then one serial scatter into the
//! fixed CSC pattern (bit-identical for any thread count: each element's numbers do not depend on
//! the schedule, and the sum runs in one fixed order).

use bevy_ecs::prelude::*;

use crate::assembly::SparsePattern;
use crate::components::*;
use crate::element::{quad4_interface, quad4_ply, InterfaceLaw};
use crate::resources::{
    Dofs, GlobalSystem, InterfaceModel, InterfaceModels, MeshGeometry, StageTimers,
};
use crate::solver::LinearSolver;

/// Rebuilds the pattern, the scatter slots and the symbolic factorization when the dof topology
/// changed (at start-up and after augmentation only).
pub fn rebuild_pattern(
    dofs: Res<Dofs>,
    mut sys: ResMut<GlobalSystem>,
    mut timers: ResMut<StageTimers>,
    mut q: Query<(&ElementDofs, &mut ScatterSlots)>,
) {
    if sys.built_for == dofs.topology {
        return;
    }
    let t0 = std::time::Instant::now();
    let pattern = SparsePattern::build(&dofs.map, q.iter().map(|(d, _)| d.0.as_slice()));
    for (d, mut s) in q.iter_mut() {
        pattern.slots(&dofs.map, &d.0, &mut s.0);
    }
    let sys = &mut *sys;
    sys.values = vec![0.0; pattern.nnz()];
    sys.force = vec![0.0; dofs.map.n_dofs];
    sys.predictor_rhs = vec![0.0; dofs.map.n_free];
    sys.pattern = pattern;
    sys.pattern_builds += 1;
    timers.pattern += t0.elapsed().as_secs_f64();
    let counters = sys
        .solver
        .as_ref()
        .map(|s| s.counters)
        .unwrap_or(sys.counters);
    match LinearSolver::new(&sys.pattern, counters) {
        Ok(s) => {
            timers.symbolic += s.times.symbolic;
            sys.solver = Some(s);
        }
        Err(_) => sys.solver = None,
    }
    sys.built_for = dofs.topology;
}

fn gather<const N: usize>(u: &[f64], dofs: &[usize]) -> [f64; N] {
    let mut out = [0.0; N];
    for (o, &d) in out.iter_mut().zip(dofs) {
        *o = u[d];
    }
    out
}

/// Evaluates every ply element at the current trial displacements (parallel over elements).
pub fn assemble_plies(
    mesh: Res<MeshGeometry>,
    dofs: Res<Dofs>,
    plies: Query<(&Ply, &PlyParams)>,
    mut q: Query<(
        &PlyElement,
        &ElementDofs,
        &mut PlyIntegration,
        &mut LocalSystem,
        &mut EnergyState,
    )>,
    mut timers: ResMut<StageTimers>,
) {
    let t0 = std::time::Instant::now();
    let nodes = &mesh.mesh.nodes;
    q.par_iter_mut()
        .for_each(|(el, ed, mut ip, mut ls, mut en)| {
            let Ok((ply, params)) = plies.get(el.ply) else {
                return;
            };
            let xy = el.nodes.map(|n| nodes[n]);
            let u: [f64; 8] = gather(&dofs.u, &ed.0);
            let ip = &mut *ip;
            let ls = &mut *ls;
            let k: &mut [f64; 64] = (&mut ls.k[..64]).try_into().expect("8x8 local tangent");
            let f: &mut [f64; 8] = (&mut ls.f[..8]).try_into().expect("8 local forces");
            let e = quad4_ply(
                &xy,
                &u,
                ply.thickness_mm,
                &params.law,
                &ip.points,
                &ip.committed,
                &mut ip.trial,
                k,
                f,
            );
            en.stored = e.stored;
            en.dissipated = e.dissipated;
        });
    timers.elements += t0.elapsed().as_secs_f64();
}

/// Evaluates every interface element at the current trial displacements (parallel over elements).
pub fn assemble_interfaces(
    mesh: Res<MeshGeometry>,
    dofs: Res<Dofs>,
    models: Res<InterfaceModels>,
    mut q: Query<(
        &InterfaceElement,
        &ElementDofs,
        &mut InterfacePoints,
        &mut LocalSystem,
        &mut EnergyState,
    )>,
    mut timers: ResMut<StageTimers>,
) {
    let t0 = std::time::Instant::now();
    let nodes = &mesh.mesh.nodes;
    q.par_iter_mut()
        .for_each(|(ie, ed, mut ip, mut ls, mut en)| {
            let xy = ie.nodes.map(|n| nodes[n]);
            let u: [f64; 16] = gather(&dofs.u, &ed.0);
            let law = match &models.0[ie.index] {
                InterfaceModel::Elastic { kx, ky } => InterfaceLaw::Elastic { kx: *kx, ky: *ky },
                InterfaceModel::Cohesive(l) => InterfaceLaw::Cohesive(l),
            };
            let ip = &mut *ip;
            let ls = &mut *ls;
            let k: &mut [f64; 256] = (&mut ls.k[..256]).try_into().expect("16x16 local tangent");
            let f: &mut [f64; 16] = (&mut ls.f[..16]).try_into().expect("16 local forces");
            let e = quad4_interface(
                &xy,
                &u,
                law,
                &ip.committed,
                &mut ip.trial,
                &mut ip.out,
                k,
                f,
            );
            en.stored = e.stored;
            en.dissipated = e.dissipated;
        });
    timers.elements += t0.elapsed().as_secs_f64();
}

/// Scatters all local systems into the global values and forces, serially in query order.
pub fn scatter_global(
    dofs: Res<Dofs>,
    mut sys: ResMut<GlobalSystem>,
    mut timers: ResMut<StageTimers>,
    q: Query<(&ElementDofs, &ScatterSlots, &LocalSystem)>,
) {
    let t0 = std::time::Instant::now();
    let sys = &mut *sys;
    sys.values.fill(0.0);
    sys.force.fill(0.0);
    sys.predictor_rhs.fill(0.0);
    let predictor = sys.predictor;
    for (d, s, l) in q.iter() {
        let pred = if predictor {
            Some((&dofs.du_prescribed[..], &mut sys.predictor_rhs[..]))
        } else {
            None
        };
        crate::assembly::scatter_element(
            &dofs.map,
            &d.0,
            &s.0,
            &l.k,
            &l.f,
            &mut sys.values,
            &mut sys.force,
            pred,
        );
    }
    timers.scatter += t0.elapsed().as_secs_f64();
}
