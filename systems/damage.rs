//! Damage stage: fibre rupture, the quadratic initiation check and augmentation (DESIGN.md 3.2–3.5).
//!
//! A new damage mechanism is one more system added to [`crate::pipeline::Stage::Damage`]; it sets
//! [`crate::systems::solve::DamageChanged`] when it changed the model so that the load level is
//! re-equilibrated.

use bevy_ecs::prelude::*;

use crate::components::{ElementAverage, InitiationIndex, PlyElement, PlyParams};
use crate::systems::solve::DamageChanged;

/// Quadratic initiation index f = (⟨σ22⟩/σ̂n)² + (τ12/τ̂s)² of every ply element with a cohesive law
/// (σn ⟂ fibres, τs ∥ fibres, compression cannot initiate).
pub fn check_initiation(
    plies: Query<&PlyParams>,
    mut q: Query<(
        &PlyElement,
        &ElementAverage,
        &mut InitiationIndex,
        Option<&crate::components::CutElement>,
    )>,
) {
    q.par_iter_mut().for_each(|(el, avg, mut f, cut)| {
        let Ok(p) = plies.get(el.ply) else {
            return;
        };
        if cut.is_some() || !p.cracking {
            f.0 = 0.0;
            return;
        }
        f.0 = match p.strengths {
            Some((sn, ts)) => {
                let index = |s: &[f64; 3]| {
                    let n = s[1].max(0.0) / sn;
                    let t = s[2] / ts;
                    n * n + t * t
                };
                let tip = avg.tip_stress_local.as_ref().map_or(0.0, index);
                index(&avg.stress_local).max(tip)
            }
            None => 0.0,
        };
    });
}

/// Damage changes of the current load level that a rejected attempt must undo (fibre ruptures are
/// written straight into the committed state so that the re-equilibration sees them).
#[derive(Resource, Clone, Debug, Default)]
pub struct PendingDamage {
    /// Ply elements ruptured during the current increment, in the order the damage rounds found
    /// them (by (ply, quad) within a round).
    pub ruptured: Vec<Entity>,
    /// The list of the increment last committed (for `ruptures.csv`).
    pub committed: Vec<Entity>,
}

/// Fibre rupture (DESIGN.md 3.5): a ply element whose element-averaged fibre strain ε11 exceeds
/// εf loses its fibre modulus for good (E1, ν12 → 10⁻⁶ of their values at every integration
/// point). The elastic energy released at the fixed strain, ½∫(σ·ε before − σ·ε after) dV, is booked
/// as rupture dissipation. Sets [`DamageChanged`] so the load level is re-equilibrated.
pub fn check_fibre_rupture(
    mesh: Res<crate::resources::MeshGeometry>,
    plies: Query<(&crate::components::Ply, &PlyParams)>,
    mut pending: ResMut<PendingDamage>,
    mut changed: ResMut<DamageChanged>,
    mut q: Query<(
        Entity,
        &PlyElement,
        &ElementAverage,
        &mut crate::components::PlyIntegration,
        &mut crate::components::FibreRupture,
    )>,
) {
    let nodes = &mesh.mesh.nodes;
    // New ruptures are listed by (ply, quad), not in query order: the release is shared among
    // them by a sum over this list.
    let mut new: Vec<(usize, usize, Entity)> = Vec::new();
    for (e, el, avg, mut ip, mut fr) in q.iter_mut() {
        let Ok((ply, p)) = plies.get(el.ply) else {
            continue;
        };
        let Some(ef) = p.law.rupture_strain else {
            continue;
        };
        if ip.committed.first().is_some_and(|c| c.ruptured) || avg.strain_local[0] <= ef {
            continue;
        }
        let xy = el.nodes.map(|n| nodes[n]);
        let ip = &mut *ip;
        let mut released = 0.0;
        for k in 0..ip.points.len() {
            let pt = ip.points[k];
            let (_, det) = crate::element::physical_derivatives(&xy, pt[0], pt[1]);
            let dv = pt[2] * det * ply.thickness_mm;
            let before = ip.trial[k];
            let mut c = ip.committed[k];
            c.ruptured = true;
            let mut after = c;
            let r = p.law.update(&c, &before.strain, &mut after);
            let w_before: f64 = (0..3).map(|i| before.stress[i] * before.strain[i]).sum();
            let w_after: f64 = (0..3).map(|i| r.stress[i] * before.strain[i]).sum();
            released += 0.5 * (w_before - w_after) * dv;
            ip.committed[k].ruptured = true;
            ip.trial[k].ruptured = true;
        }
        fr.ruptured = true;
        fr.dissipated_mj = released;
        fr.strain = avg.strain_local[0];
        new.push((el.ply_index, el.quad, e));
        changed.0 = true;
    }
    new.sort_unstable_by_key(|r| (r.0, r.1));
    pending.ruptured.extend(new.into_iter().map(|r| r.2));
}

/// Undoes the damage of a rejected attempt (called by the load stepper before a cut-back).
pub fn rollback_pending_damage(world: &mut World) {
    let list = std::mem::take(&mut world.resource_mut::<PendingDamage>().ruptured);
    for e in list {
        if let Some(mut ip) = world.get_mut::<crate::components::PlyIntegration>(e) {
            for c in ip.committed.iter_mut() {
                c.ruptured = false;
            }
        }
        if let Some(mut fr) = world.get_mut::<crate::components::FibreRupture>(e) {
            *fr = crate::components::FibreRupture::default();
        }
    }
}
