//! Stress evaluation: element averages of the converged state, in the ply frame.

use bevy_ecs::prelude::*;

use crate::components::{CrackInstance, ElementAverage, PlyElement, PlyIntegration, PlyParams};
use crate::config::GrowthStress;
use crate::element::physical_derivatives;
use crate::resources::{Case, MeshGeometry};

/// Rotates a global stress [σx, σy, τxy] to the ply frame [σ11, σ22, τ12] of fibre angle θ (rad):
/// σ_l = T⁻ᵀ σ_g, i.e. the strain rotation with the shear row and column scaled (σ12 = τ, not γ).
pub fn stress_to_ply_frame(angle: f64, s: &[f64; 3]) -> [f64; 3] {
    let (sn, cs) = angle.sin_cos();
    [
        cs * cs * s[0] + sn * sn * s[1] + 2.0 * cs * sn * s[2],
        sn * sn * s[0] + cs * cs * s[1] - 2.0 * cs * sn * s[2],
        -cs * sn * s[0] + cs * sn * s[1] + (cs * cs - sn * sn) * s[2],
    ]
}

/// Extrapolates the stresses at the 2×2 Gauss points `(±g, ±g)` of a quad to the parent point
/// `(ξ, η)` with the bilinear interpolant through them:
///
/// ```text
/// σ(ξ, η) = Σ_i ¼ (1 + ξ ξ_i / g²)(1 + η η_i / g²) σ_i
/// ```
///
/// (exact for a stress field bilinear in the parent coordinates). `None` unless there are exactly
/// four points at `|ξ_i| = |η_i| = g`.
pub fn extrapolate_gauss_stress(points: &[[f64; 3]], stress: &[[f64; 3]], xi: f64, eta: f64) -> Option<[f64; 3]> {
    if points.len() != 4 || stress.len() != 4 {
        return None;
    }
    let g = points[0][0].abs();
    if g <= 0.0
        || points
            .iter()
            .any(|p| (p[0].abs() - g).abs() > 1e-12 || (p[1].abs() - g).abs() > 1e-12)
    {
        return None;
    }
    let mut out = [0.0; 3];
    for (p, s) in points.iter().zip(stress) {
        let n = 0.25 * (1.0 + xi * p[0] / (g * g)) * (1.0 + eta * p[1] / (g * g));
        for k in 0..3 {
            out[k] += n * s[k];
        }
    }
    Some(out)
}

/// Volume-averages stress and strain over each ply element's integration points and rotates
/// them to the ply frame (1 = fibre, 2 = transverse). For an uncut element across a crack tip of
/// its ply (growth check "tip"), also the stress extrapolated to the tip's exit point.
pub fn evaluate_stress(
    mesh: Res<MeshGeometry>,
    case: Res<Case>,
    plies: Query<&PlyParams>,
    cracks: Query<&CrackInstance>,
    mut q: Query<(&PlyElement, &PlyIntegration, &mut ElementAverage)>,
) {
    let nodes = &mesh.mesh.nodes;
    // (ply, quad) of the elements across live tips → the tip's exit point (mm).
    let mut ahead: std::collections::HashMap<(usize, usize), [f64; 2]> = std::collections::HashMap::new();
    if case.0.cracking.growth_stress == GrowthStress::Tip {
        for c in cracks.iter() {
            for t in &c.tips {
                if let Some(n) = t.neighbour {
                    ahead.insert((c.ply_index, n), t.point);
                }
            }
        }
    }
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
        let tip_stress_local = ahead.get(&(el.ply_index, el.quad)).and_then(|&p| {
            let z = crate::cut::inverse_map(&xy, p)?;
            let mut gs = [[0.0; 3]; 4];
            if ip.trial.len() != 4 {
                return None;
            }
            for (g, st) in gs.iter_mut().zip(&ip.trial) {
                *g = st.stress;
            }
            let sg = extrapolate_gauss_stress(&ip.points, &gs, z[0].clamp(-1.0, 1.0), z[1].clamp(-1.0, 1.0))?;
            Some(stress_to_ply_frame(params.law.angle, &sg))
        });
        *avg = ElementAverage {
            stress_local: stress_to_ply_frame(params.law.angle, &s),
            strain_local: el_local,
            stress_global: s,
            plastic_shear: gp / vol,
            tip_stress_local,
        };
    });
}
