//! Stress evaluation: element averages of the converged state, in the ply frame.

use bevy_ecs::prelude::*;

use crate::components::{ElementAverage, PlyElement, PlyIntegration, PlyParams};
use crate::element::physical_derivatives;
use crate::resources::MeshGeometry;

/// Volume-averages stress and strain over each ply element's integration points and rotates
/// them to the ply frame (1 = fibre, 2 = transverse).
pub fn evaluate_stress(
    mesh: Res<MeshGeometry>,
    plies: Query<&PlyParams>,
    mut q: Query<(&PlyElement, &PlyIntegration, &mut ElementAverage)>,
) {
    let nodes = &mesh.mesh.nodes;
    q.par_iter_mut().for_each(|(el, ip, mut avg)| {
        let Ok(params) = plies.get(el.ply) else {
            return;
        };
        let xy = el.nodes.map(|n| nodes[n]);
        let (mut s, mut e, mut gp, mut vol) = ([0.0; 3], [0.0; 3], 0.0, 0.0);
        for (pt, st) in ip.points.iter().zip(&ip.trial) {
            let (_, det) = physical_derivatives(&xy, pt[0], pt[1]);
            let w = pt[2] * det;
            for i in 0..3 {
                s[i] += w * st.stress[i];
                e[i] += w * st.strain[i];
            }
            gp += w * st.shear.plastic_strain.abs();
            vol += w;
        }
        for i in 0..3 {
            s[i] /= vol;
            e[i] /= vol;
        }
        let t = params.law.strain_rotation();
        let el_local = crate::material::mat3_vec(&t, &e);
        // Stress rotates with the inverse transpose: σ_l = T⁻ᵀ σ_g; for a rotation R(θ) this is the
        // strain rotation with the shear row/column scaled (σ12 = τ, not γ).
        let (sn, cs) = params.law.angle.sin_cos();
        let s_local = [
            cs * cs * s[0] + sn * sn * s[1] + 2.0 * cs * sn * s[2],
            sn * sn * s[0] + cs * cs * s[1] - 2.0 * cs * sn * s[2],
            -cs * sn * s[0] + cs * sn * s[1] + (cs * cs - sn * sn) * s[2],
        ];
        *avg = ElementAverage {
            stress_local: s_local,
            strain_local: el_local,
            stress_global: s,
            plastic_shear: gp / vol,
        };
    });
}
