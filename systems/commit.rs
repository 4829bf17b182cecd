//! Commit: a converged increment's trial state becomes the committed state.

use bevy_ecs::prelude::*;

use crate::components::{InterfacePoints, PlyIntegration};
use crate::resources::{Dofs, History, LoadState, Measures};

/// Copies trial integration-point states to committed, the displacements to `u_committed`, and
/// appends the measures to the history.
pub fn commit_state(
    mut dofs: ResMut<Dofs>,
    mut load: ResMut<LoadState>,
    mut history: ResMut<History>,
    measures: Res<Measures>,
    sys: Res<crate::resources::GlobalSystem>,
    mut pending: ResMut<crate::systems::damage::PendingDamage>,
    mut plies: Query<&mut PlyIntegration>,
    mut interfaces: Query<&mut InterfacePoints>,
    mut segments: Query<&mut crate::components::SegmentPoints>,
    energies: Query<&crate::components::EnergyState>,
    order: Res<crate::resources::AssemblyOrder>,
) {
    for mut sp in segments.iter_mut() {
        let sp = &mut *sp;
        sp.committed.copy_from_slice(&sp.trial);
    }
    for mut ip in plies.iter_mut() {
        let ip = &mut *ip;
        ip.committed.copy_from_slice(&ip.trial);
    }
    for mut ip in interfaces.iter_mut() {
        let ip = &mut *ip;
        ip.committed.copy_from_slice(&ip.trial);
    }
    let dofs = &mut *dofs;
    dofs.u_committed.copy_from_slice(&dofs.u);
    dofs.du_prescribed.fill(0.0);
    load.committed = load.applied;
    load.committed_force = crate::systems::solve::conjugate_load(dofs, &sys.force);
    load.committed_dissipation = order
        .entities
        .iter()
        .filter_map(|&e| energies.get(e).ok())
        .map(|e| e.dissipated)
        .sum();
    load.increment += 1;
    history.peak_stress = history.peak_stress.max(measures.nominal_stress_mpa);
    history.rows.push(measures.clone());
    pending.committed = std::mem::take(&mut pending.ruptured);
}
