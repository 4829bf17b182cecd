//! Damage stage: fibre rupture, the quadratic initiation check and augmentation (DESIGN.md 3.2–3.5).
//!
//! A new damage mechanism is one more system added to [`crate::pipeline::Stage::Damage`]; it sets
//! [`crate::systems::solve::DamageChanged`] when it changed the model so that the load level is
//! re-equilibrated.

use bevy_ecs::prelude::*;

use crate::components::{ElementAverage, InitiationIndex, PlyElement, PlyParams};

/// Quadratic initiation index f = (⟨σ22⟩/σ̂n)² + (τ12/τ̂s)² of every ply element with a cohesive law
/// (σn ⟂ fibres, τs ∥ fibres, compression cannot initiate).
pub fn check_initiation(
    plies: Query<&PlyParams>,
    mut q: Query<(&PlyElement, &ElementAverage, &mut InitiationIndex)>,
) {
    q.par_iter_mut().for_each(|(el, avg, mut f)| {
        let Ok(p) = plies.get(el.ply) else {
            return;
        };
        f.0 = match p.strengths {
            Some((sn, ts)) => {
                let n = avg.stress_local[1].max(0.0) / sn;
                let s = avg.stress_local[2] / ts;
                n * n + s * s
            }
            None => 0.0,
        };
    });
}
