//! Loading: the displacement-controlled end condition.

use bevy_ecs::prelude::*;

use crate::resources::{Dofs, LoadState};

/// Sets the prescribed increments `du = factor · (U − U_committed)` for the tangent predictor and
/// resets the trial displacements and cohesive trial states to the last converged state (a
/// rejected attempt leaves no trace).
pub fn apply_load(
    load: Res<LoadState>,
    mut dofs: ResMut<Dofs>,
    mut interfaces: Query<&mut crate::components::InterfacePoints>,
    mut segments: Query<&mut crate::components::SegmentPoints>,
) {
    for mut ip in interfaces.iter_mut() {
        let ip = &mut *ip;
        ip.trial.copy_from_slice(&ip.committed);
    }
    for mut sp in segments.iter_mut() {
        let sp = &mut *sp;
        sp.trial.copy_from_slice(&sp.committed);
    }
    let dofs = &mut *dofs;
    dofs.u.copy_from_slice(&dofs.u_committed);
    dofs.du_prescribed.fill(0.0);
    let du = load.applied - load.committed;
    for &(d, f) in &dofs.map.prescribed {
        dofs.du_prescribed[d] = f * du;
    }
}
