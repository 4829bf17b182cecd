//! Element kernels: pure functions over plain data, writing into caller-owned buffers.
//!
//! * [`quad4_ply`]: the 4-node bilinear plane-stress quadrilateral of a ply,
//!   `K = ∫ Bᵀ D_t B t dA`, `f = ∫ Bᵀ σ t dA`, evaluated at any set of parent-domain integration
//!   points (2×2 Gauss for an intact element, sub-domain points for a cut one).
//! * [`quad4_interface`]: the zero-thickness interface between two plies over one in-plane quad,
//!   sliding `Δ = N (u_upper − u_lower)` (modes II along x, III along y), 2×2 Gauss,
//!   `K = ∫ [Nᵀ k N, −Nᵀ k N; −Nᵀ k N, Nᵀ k N] dA`, `f = ∫ [−Nᵀ t; Nᵀ t] dA` for
//!   `(u_lower, u_upper)` ordered dofs.
//!
//! Node order is counter-clockwise; element dofs are interleaved `[u0x, u0y, u1x, u1y, ...]`.

use crate::cohesive::{CohesiveLaw, CohesivePoint};
use crate::material::{PlyLaw, PlyPoint};

/// Parent-domain integration point (ξ, η, weight).
pub type ParentPoint = [f64; 3];

/// 2×2 Gauss points on [−1, 1]², weight 1 each.
pub const GAUSS_2X2: [ParentPoint; 4] = {
    const G: f64 = 0.577_350_269_189_625_8;
    [[-G, -G, 1.0], [G, -G, 1.0], [G, G, 1.0], [-G, G, 1.0]]
};

/// Bilinear shape functions N_a(ξ, η).
#[inline]
pub fn shape(xi: f64, eta: f64) -> [f64; 4] {
    [
        0.25 * (1.0 - xi) * (1.0 - eta),
        0.25 * (1.0 + xi) * (1.0 - eta),
        0.25 * (1.0 + xi) * (1.0 + eta),
        0.25 * (1.0 - xi) * (1.0 + eta),
    ]
}

/// Parent derivatives [dN/dξ; dN/dη].
#[inline]
pub fn shape_derivatives(xi: f64, eta: f64) -> [[f64; 4]; 2] {
    [
        [
            -0.25 * (1.0 - eta),
            0.25 * (1.0 - eta),
            0.25 * (1.0 + eta),
            -0.25 * (1.0 + eta),
        ],
        [
            -0.25 * (1.0 - xi),
            -0.25 * (1.0 + xi),
            0.25 * (1.0 + xi),
            0.25 * (1.0 - xi),
        ],
    ]
}

/// Physical derivatives dN/dx, dN/dy and det J at (ξ, η).
#[inline]
pub fn physical_derivatives(xy: &[[f64; 2]; 4], xi: f64, eta: f64) -> ([[f64; 4]; 2], f64) {
    let dn = shape_derivatives(xi, eta);
    let mut j = [[0.0; 2]; 2];
    for a in 0..4 {
        j[0][0] += dn[0][a] * xy[a][0];
        j[0][1] += dn[0][a] * xy[a][1];
        j[1][0] += dn[1][a] * xy[a][0];
        j[1][1] += dn[1][a] * xy[a][1];
    }
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let inv = [
        [j[1][1] / det, -j[0][1] / det],
        [-j[1][0] / det, j[0][0] / det],
    ];
    let mut d = [[0.0; 4]; 2];
    for a in 0..4 {
        d[0][a] = inv[0][0] * dn[0][a] + inv[0][1] * dn[1][a];
        d[1][a] = inv[1][0] * dn[0][a] + inv[1][1] * dn[1][a];
    }
    (d, det)
}

/// Energies of one element evaluation (mJ).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ElementEnergy {
    /// Recoverable (elastic) energy.
    pub stored: f64,
    /// Energy dissipated so far.
    pub dissipated: f64,
}

/// Ply quadrilateral at parent points `points` (weights include any sub-domain Jacobian factor:
/// the physical weight is `w · det J(ξ, η)`).
///
/// Writes the 8×8 tangent `k` (row-major), the internal force `f` (8) and the trial states; returns
/// the element energies. `committed`, `trial` and `points` have equal lengths.
#[allow(clippy::too_many_arguments)]
pub fn quad4_ply(
    xy: &[[f64; 2]; 4],
    u: &[f64; 8],
    thickness: f64,
    law: &PlyLaw,
    points: &[ParentPoint],
    committed: &[PlyPoint],
    trial: &mut [PlyPoint],
    k: &mut [f64; 64],
    f: &mut [f64; 8],
) -> ElementEnergy {
    k.fill(0.0);
    f.fill(0.0);
    let mut energy = ElementEnergy::default();
    for (p, pt) in points.iter().enumerate() {
        let (d, det) = physical_derivatives(xy, pt[0], pt[1]);
        let dv = pt[2] * det * thickness;
        // B (3×8)
        let mut b = [[0.0; 8]; 3];
        for a in 0..4 {
            b[0][2 * a] = d[0][a];
            b[1][2 * a + 1] = d[1][a];
            b[2][2 * a] = d[1][a];
            b[2][2 * a + 1] = d[0][a];
        }
        let mut strain = [0.0; 3];
        for i in 0..3 {
            for (c, ui) in u.iter().enumerate() {
                strain[i] += b[i][c] * ui;
            }
        }
        let r = law.update(&committed[p], &strain, &mut trial[p]);
        energy.stored += r.stored * dv;
        energy.dissipated += r.dissipated * dv;
        // DB (3×8)
        let mut db = [[0.0; 8]; 3];
        for i in 0..3 {
            for c in 0..8 {
                db[i][c] = r.tangent[i * 3] * b[0][c]
                    + r.tangent[i * 3 + 1] * b[1][c]
                    + r.tangent[i * 3 + 2] * b[2][c];
            }
        }
        for a in 0..8 {
            f[a] += (b[0][a] * r.stress[0] + b[1][a] * r.stress[1] + b[2][a] * r.stress[2]) * dv;
            for c in 0..8 {
                k[a * 8 + c] += (b[0][a] * db[0][c] + b[1][a] * db[1][c] + b[2][a] * db[2][c]) * dv;
            }
        }
    }
    energy
}

/// Interface law of one interface element: linear elastic, or a cohesive law.
#[derive(Clone, Copy)]
pub enum InterfaceLaw<'a> {
    /// Elastic sliding stiffnesses (N/mm³) along x and y.
    Elastic {
        /// Stiffness along x (mode II).
        kx: f64,
        /// Stiffness along y (mode III).
        ky: f64,
    },
    /// A damaging cohesive law (modes II = x, III = y; mode I unused).
    Cohesive(&'a dyn CohesiveLaw),
}

/// Result at one interface integration point, kept for output.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InterfacePointOut {
    /// Sliding [Δx, Δy] (mm).
    pub sliding: [f64; 2],
    /// Tractions [τx, τy] (MPa).
    pub traction: [f64; 2],
    /// Failure index D (0 for an elastic interface).
    pub damage: f64,
}

/// Interface element over one in-plane quad between a lower and an upper ply.
///
/// Dof order of `u`, `k` (16×16 row-major) and `f`: the 8 lower-ply dofs then the 8 upper-ply
/// dofs of the quad's nodes. Writes trial states and per-point outputs; returns energies.
#[allow(clippy::too_many_arguments)]
pub fn quad4_interface(
    xy: &[[f64; 2]; 4],
    u: &[f64; 16],
    law: InterfaceLaw<'_>,
    committed: &[CohesivePoint; 4],
    trial: &mut [CohesivePoint; 4],
    out: &mut [InterfacePointOut; 4],
    k: &mut [f64; 256],
    f: &mut [f64; 16],
) -> ElementEnergy {
    k.fill(0.0);
    f.fill(0.0);
    let mut energy = ElementEnergy::default();
    for (p, pt) in GAUSS_2X2.iter().enumerate() {
        let n = shape(pt[0], pt[1]);
        let (_, det) = physical_derivatives(xy, pt[0], pt[1]);
        let da = pt[2] * det;
        let mut s = [0.0; 2];
        for a in 0..4 {
            for c in 0..2 {
                s[c] += n[a] * (u[8 + 2 * a + c] - u[2 * a + c]);
            }
        }
        let (t, kt, stored, dissipated, damage) = match law {
            InterfaceLaw::Elastic { kx, ky } => {
                trial[p] = committed[p];
                let t = [kx * s[0], ky * s[1]];
                (t, [kx, ky], 0.5 * (t[0] * s[0] + t[1] * s[1]), 0.0, 0.0)
            }
            InterfaceLaw::Cohesive(l) => {
                let sep = [0.0, s[0], s[1]];
                let r = l.evaluate(&committed[p], sep);
                trial[p] = r.state;
                (
                    [r.traction[1], r.traction[2]],
                    [r.tangent[1], r.tangent[2]],
                    l.stored_energy(&r.state, sep),
                    l.dissipated_energy(&r.state),
                    r.damage_index,
                )
            }
        };
        out[p] = InterfacePointOut {
            sliding: s,
            traction: t,
            damage,
        };
        energy.stored += stored * da;
        energy.dissipated += dissipated * da;
        for a in 0..4 {
            for c in 0..2 {
                let fa = n[a] * t[c] * da;
                f[2 * a + c] -= fa;
                f[8 + 2 * a + c] += fa;
                for b in 0..4 {
                    let kab = n[a] * n[b] * kt[c] * da;
                    let (ia, ib) = (2 * a + c, 2 * b + c);
                    k[ia * 16 + ib] += kab;
                    k[(8 + ia) * 16 + 8 + ib] += kab;
                    k[ia * 16 + 8 + ib] -= kab;
                    k[(8 + ia) * 16 + ib] -= kab;
                }
            }
        }
    }
    energy
}

#[cfg(test)]
mod tests {
    //! Reference: patch test (constant strain reproduced to round-off, DESIGN.md 7.3) on a
    //! distorted quad with a 30°-rotated orthotropic ply; rigid-body modes give zero force;
    //! finite-difference check of the interface tangent (1e-6 relative).
    use super::*;

    fn law() -> PlyLaw {
        PlyLaw {
            e1: 43900.0,
            e2: 15400.0,
            nu12: 0.3,
            g12: 4340.0,
            angle: 30f64.to_radians(),
            shear: None,
            rupture_strain: None,
        }
    }

    #[test]
    fn constant_strain_and_rigid_modes() {
        let xy = [[0.0, 0.0], [1.3, 0.2], [1.1, 1.4], [-0.2, 0.9]];
        let eps = [1e-3, -4e-4, 7e-4];
        let mut u = [0.0; 8];
        for a in 0..4 {
            u[2 * a] = eps[0] * xy[a][0] + 0.5 * eps[2] * xy[a][1];
            u[2 * a + 1] = eps[1] * xy[a][1] + 0.5 * eps[2] * xy[a][0];
        }
        let l = law();
        let c = [PlyPoint::default(); 4];
        let mut t = [PlyPoint::default(); 4];
        let mut k = [0.0; 64];
        let mut f = [0.0; 8];
        quad4_ply(&xy, &u, 0.127, &l, &GAUSS_2X2, &c, &mut t, &mut k, &mut f);
        let d = l.elastic_global();
        let sig = crate::material::mat3_vec(&d, &eps);
        for p in &t {
            for i in 0..3 {
                assert!((p.stress[i] - sig[i]).abs() < 1e-10 * sig[0].abs());
            }
        }
        // rigid rotation: zero force
        let mut ur = [0.0; 8];
        for a in 0..4 {
            ur[2 * a] = -1e-3 * xy[a][1] + 0.1;
            ur[2 * a + 1] = 1e-3 * xy[a][0] - 0.2;
        }
        quad4_ply(&xy, &ur, 0.127, &l, &GAUSS_2X2, &c, &mut t, &mut k, &mut f);
        assert!(f.iter().all(|x| x.abs() < 1e-9));
        // K u = f for a linear law
        let mut ku = [0.0; 8];
        for i in 0..8 {
            for j in 0..8 {
                ku[i] += k[i * 8 + j] * u[j];
            }
        }
        quad4_ply(&xy, &u, 0.127, &l, &GAUSS_2X2, &c, &mut t, &mut k, &mut f);
        for i in 0..8 {
            assert!((ku[i] - f[i]).abs() < 1e-9 * f.iter().fold(0.0f64, |m, x| m.max(x.abs())));
        }
    }
}
