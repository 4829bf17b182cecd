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

/// The fibre-line windows of the rupture check, per ply (`None`: each element's own average, the
/// default of DESIGN.md 3.5), built once with the mesh by [`fibre_windows`].
#[derive(Resource, Clone, Debug, Default)]
pub struct FibreWindows {
    /// Per ply, per quad: the window's members `(quad, weight)`; empty when the element is at least
    /// the window's length (its own average is the check).
    pub per_ply: Vec<Option<Vec<Vec<(u32, f64)>>>>,
}

/// Windows of length `length` along the unit fibre direction `fibre`, one per quad, for the
/// line average of a piecewise-constant element field along the fibres:
///
/// ε̄_i = Σ_j w_ij ε_j,   w_ij = |I_j ∩ W_i| / Σ_k |I_k ∩ W_i|,
///
/// with s the coordinate along the fibre, W_i = [s_i − ℓ/2, s_i + ℓ/2] centred on quad i's centroid,
/// and I_j = [min s, max s] of quad j's nodes, over the quads j on i's fibre line (the line through
/// i's centroid along the fibre crosses j: its centroid lies within half of j's width across the
/// fibres). With `mirror_x0` (a symmetry plane x = 0, fibres along x), the part of W_i at s < 0 is
/// folded back onto s > 0, so the quads there count again as their mirror images. A quad at least
/// ℓ long (W_i ⊂ I_i) gets an empty window. Overlaps below 1e-9 ℓ are dropped.
pub fn fibre_windows(
    nodes: &[[f64; 2]],
    quads: &[[usize; 4]],
    fibre: [f64; 2],
    length: f64,
    mirror_x0: bool,
) -> Vec<Vec<(u32, f64)>> {
    let n = quads.len();
    let perp = [-fibre[1], fibre[0]];
    let proj = |p: [f64; 2], d: [f64; 2]| p[0] * d[0] + p[1] * d[1];
    // Per quad: (s_lo, s_hi, s_centroid, t_centroid, width across the fibres).
    let geo: Vec<[f64; 5]> = quads
        .iter()
        .map(|q| {
            let (mut lo, mut hi, mut tlo, mut thi) =
                (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            let mut c = [0.0; 2];
            for &k in q {
                let p = nodes[k];
                let (s, t) = (proj(p, fibre), proj(p, perp));
                lo = lo.min(s);
                hi = hi.max(s);
                tlo = tlo.min(t);
                thi = thi.max(t);
                c[0] += 0.25 * p[0];
                c[1] += 0.25 * p[1];
            }
            [lo, hi, proj(c, fibre), proj(c, perp), thi - tlo]
        })
        .collect();
    let max_len = geo.iter().map(|g| g[1] - g[0]).fold(0.0, f64::max);
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by(|&a, &b| geo[a as usize][2].total_cmp(&geo[b as usize][2]));
    let keys: Vec<f64> = order.iter().map(|&j| geo[j as usize][2]).collect();
    let mirror = mirror_x0 && (fibre[0].abs() - 1.0).abs() < 1e-9;
    let tiny = 1e-9 * length;
    let half = 0.5 * length;
    let mut out = Vec::with_capacity(n);
    let mut members: Vec<(u32, f64)> = Vec::new();
    for g in &geo {
        let (wlo, whi) = (g[2] - half, g[2] + half);
        if g[0] <= wlo + tiny && g[1] >= whi - tiny {
            out.push(Vec::new());
            continue;
        }
        members.clear();
        let gather = |lo: f64, hi: f64, members: &mut Vec<(u32, f64)>| {
            let first = keys.partition_point(|&s| s < lo - 0.5 * max_len);
            for &j in &order[first..] {
                let h = &geo[j as usize];
                if h[2] > hi + 0.5 * max_len {
                    break;
                }
                if (h[3] - g[3]).abs() >= 0.5 * h[4] {
                    continue;
                }
                let overlap = h[1].min(hi) - h[0].max(lo);
                if overlap > tiny {
                    match members.iter_mut().find(|m| m.0 == j) {
                        Some(m) => m.1 += overlap,
                        None => members.push((j, overlap)),
                    }
                }
            }
        };
        // The fibre direction's sign: x = s·fibre[0] for fibres along x.
        gather(wlo, whi, &mut members);
        if mirror && fibre[0] > 0.0 && wlo < 0.0 {
            gather(0.0, -wlo, &mut members);
        } else if mirror && fibre[0] < 0.0 && whi > 0.0 {
            gather(-whi, 0.0, &mut members);
        }
        let total: f64 = members.iter().map(|m| m.1).sum();
        members.sort_unstable_by_key(|m| m.0);
        out.push(members.iter().map(|&(j, w)| (j, w / total)).collect());
    }
    out
}

/// Fibre rupture (DESIGN.md 3.5): a ply element whose element-averaged fibre strain ε11 exceeds
/// εf loses its fibre modulus for good (E1, ν12 → 10⁻⁶ of their values at every integration
/// point). The elastic energy released at the fixed strain, ½∫(σ·ε before − σ·ε after) dV, is booked
/// as rupture dissipation. Sets [`DamageChanged`] so the load level is re-equilibrated.
#[allow(clippy::too_many_arguments)]
pub fn check_fibre_rupture(
    mesh: Res<crate::resources::MeshGeometry>,
    windows: Res<FibreWindows>,
    plies: Query<(&crate::components::Ply, &PlyParams)>,
    mut pending: ResMut<PendingDamage>,
    mut changed: ResMut<DamageChanged>,
    mut field: Local<Vec<f64>>,
    mut q: Query<(
        Entity,
        &PlyElement,
        &ElementAverage,
        &mut crate::components::PlyIntegration,
        &mut crate::components::FibreRupture,
    )>,
) {
    let nodes = &mesh.mesh.nodes;
    let nq = mesh.mesh.quads.len();
    // With windows: every element's fibre strain by (ply, quad), NaN where ruptured.
    if windows.per_ply.iter().any(Option::is_some) {
        field.clear();
        field.resize(windows.per_ply.len() * nq, f64::NAN);
        for (_, el, avg, ip, _) in q.iter() {
            if !ip.committed.first().is_some_and(|c| c.ruptured) {
                field[el.ply_index * nq + el.quad] = avg.strain_local[0];
            }
        }
    }
    let window_strain = |el: &PlyElement, own: f64| -> f64 {
        match windows.per_ply.get(el.ply_index).and_then(|w| w.as_ref()) {
            Some(w) if !w[el.quad].is_empty() => {
                let row = &field[el.ply_index * nq..(el.ply_index + 1) * nq];
                let (mut sum, mut weight) = (0.0, 0.0);
                for &(j, wj) in &w[el.quad] {
                    let v = row[j as usize];
                    if !v.is_nan() {
                        sum += wj * v;
                        weight += wj;
                    }
                }
                if weight > 0.0 {
                    sum / weight
                } else {
                    own
                }
            }
            _ => own,
        }
    };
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
        if ip.committed.first().is_some_and(|c| c.ruptured) {
            continue;
        }
        let strain = window_strain(el, avg.strain_local[0]);
        if strain <= ef {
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
        fr.strain = strain;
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
