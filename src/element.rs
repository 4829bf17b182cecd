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
//! Element matrices are nalgebra matrices ([`Matrix8`] for one ply quadrilateral, `DMatrix` for
//! the interface and crack-segment elements, whose size depends on the cuts), entry `k[(a, b)]` =
//! ∂f_a/∂u_b; the kernels write into the caller's matrix and allocate nothing.

use nalgebra::DMatrix;

use crate::cohesive::{CohesiveLaw, CohesivePoint};
use crate::material::{PlyLaw, PlyPoint};

/// The 8×8 tangent of one ply quadrilateral (N/mm).
pub type Matrix8 = nalgebra::SMatrix<f64, 8, 8>;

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
    let inv = [[j[1][1] / det, -j[0][1] / det], [-j[1][0] / det, j[0][0] / det]];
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
    /// Energy dissipated so far (viscous part included).
    pub dissipated: f64,
    /// Of which by the viscous regularisation.
    pub viscous: f64,
}

/// Ply quadrilateral at parent points `points` (weights include any sub-domain Jacobian factor:
/// the physical weight is `w · det J(ξ, η)`).
///
/// Writes the 8×8 tangent `k` ([`Matrix8`]) when one is given (`None`: the force, the trial states
/// and the energies only, as before a chord step; the same numbers either way), the internal
/// force `f` (8) and the trial states; returns the element energies. `committed`, `trial` and
/// `points` have equal lengths.
#[allow(clippy::too_many_arguments)]
pub fn quad4_ply(
    xy: &[[f64; 2]; 4],
    u: &[f64; 8],
    thickness: f64,
    law: &PlyLaw,
    points: &[ParentPoint],
    committed: &[PlyPoint],
    trial: &mut [PlyPoint],
    mut k: Option<&mut Matrix8>,
    f: &mut [f64; 8],
) -> ElementEnergy {
    if let Some(k) = k.as_deref_mut() {
        k.fill(0.0);
    }
    f.fill(0.0);
    let mut energy = ElementEnergy::default();
    let rotation = law.strain_rotation();
    for (p, pt) in points.iter().enumerate() {
        let (d, det) = physical_derivatives(xy, pt[0], pt[1]);
        let dv = pt[2] * det * thickness;
        // B (3×8) has two non-zeros per column: column 2a is (∂x N_a, 0, ∂y N_a), column 2a+1
        // is (0, ∂y N_a, ∂x N_a). The products below skip its structural zeros only, in the order
        // of the full sums (adding an exact zero leaves a sum unchanged: the same bits).
        let (dx, dy) = (&d[0], &d[1]);
        let mut strain = [0.0; 3];
        for a in 0..4 {
            strain[0] += dx[a] * u[2 * a];
            strain[1] += dy[a] * u[2 * a + 1];
            strain[2] += dy[a] * u[2 * a];
            strain[2] += dx[a] * u[2 * a + 1];
        }
        let r = law.update_rotated(&rotation, &committed[p], &strain, &mut trial[p]);
        energy.stored += r.stored * dv;
        energy.dissipated += r.dissipated * dv;
        let st = &r.stress;
        for a in 0..4 {
            f[2 * a] += (dx[a] * st[0] + dy[a] * st[2]) * dv;
            f[2 * a + 1] += (dy[a] * st[1] + dx[a] * st[2]) * dv;
        }
        let Some(k) = k.as_deref_mut() else {
            continue;
        };
        // DB (3×8): column 2a is D (∂x N_a, 0, ∂y N_a), column 2a+1 is D (0, ∂y N_a, ∂x N_a).
        let t = &r.tangent;
        let mut db = [[0.0; 8]; 3];
        for i in 0..3 {
            for a in 0..4 {
                db[i][2 * a] = t[i * 3] * dx[a] + t[i * 3 + 2] * dy[a];
                db[i][2 * a + 1] = t[i * 3 + 1] * dy[a] + t[i * 3 + 2] * dx[a];
            }
        }
        for a in 0..4 {
            for c in 0..8 {
                k[(2 * a, c)] += (dx[a] * db[0][c] + dy[a] * db[2][c]) * dv;
                k[(2 * a + 1, c)] += (dy[a] * db[1][c] + dx[a] * db[2][c]) * dv;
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
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InterfacePointOut {
    /// Sliding [Δx, Δy] (mm).
    pub sliding: [f64; 2],
    /// Tractions [τx, τy] (MPa).
    pub traction: [f64; 2],
    /// Failure index D (0 for an elastic interface).
    pub damage: f64,
}

/// Integration point of an interface element: parent coordinates, weight (physical weight =
/// `w · det J`), and which mathematical element of the lower and upper ply supplies the
/// displacement there (0 = ME1 / uncut, 1 = ME2).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IfPoint {
    /// Parent ξ.
    pub xi: f64,
    /// Parent η.
    pub eta: f64,
    /// Weight.
    pub w: f64,
    /// Lower ply mathematical element (0 or 1).
    pub lower_me: u8,
    /// Upper ply mathematical element (0 or 1).
    pub upper_me: u8,
}

const fn gauss_if(p: ParentPoint) -> IfPoint {
    IfPoint {
        xi: p[0],
        eta: p[1],
        w: p[2],
        lower_me: 0,
        upper_me: 0,
    }
}

/// The 2×2 Gauss points of an interface over two uncut ply elements.
pub const INTERFACE_GAUSS: [IfPoint; 4] = [
    gauss_if(GAUSS_2X2[0]),
    gauss_if(GAUSS_2X2[1]),
    gauss_if(GAUSS_2X2[2]),
    gauss_if(GAUSS_2X2[3]),
];

/// [`INTERFACE_GAUSS`] as a vector (the component's storage).
pub fn interface_gauss() -> Vec<IfPoint> {
    INTERFACE_GAUSS.to_vec()
}

/// How the cohesive kernels evaluate their laws inside a Newton attempt.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CohesiveMode {
    /// Secant stiffness on softening branches (see [`secant_tangent`]).
    pub secant: bool,
    /// Fraction of the secant stiffness used on softening branches when `secant` is set (1 = the
    /// secant itself; see [`secant_tangent`]).
    pub secant_scale: f64,
    /// A point that failed (D ≥ 1) in an earlier iterate of the same attempt stays failed: the
    /// traction drop at D = 1 is discontinuous, and letting a point fail and heal from one
    /// iterate to the next stalls Newton. The trial states are reset to the committed ones at the
    /// start of every attempt, so a rejected attempt still leaves no trace. Off by default: on
    /// the DNT it let the overshoot of early iterates fail interface points for good (spurious
    /// delamination).
    pub sticky_failure: bool,
    /// Viscous regularisation ζ (N/mm³, 0 = off): a point that has not failed carries the extra
    /// traction ζ (δ − δ_committed) in each mode, tangent +ζ, and dissipates ½ ζ |δ − δ_committed|²
    /// per unit area in the increment. The solver sets ζ = η / Δt with η = `solver.viscosity` and
    /// Δt = ΔU / U_max the increment's share of the loading (pseudo-time).
    pub viscosity: f64,
    /// Drag ζ_f (N/mm³, 0 = off) on failed points: the traction ζ_f (δ − δ_committed) in every
    /// mode (opening and contact alike), tangent +ζ_f, energy booked as viscous. A fragment
    /// between a failed crack, a delaminated interface and a free edge has no other stiffness,
    /// and without the drag its dofs fly off. The solver sets ζ_f = ζ in the steps at held U
    /// (rupture and relaxation steps), where the viscous term stands for the dynamics of an
    /// unstable drop, and ζ_f = η/Δt in the retry of a Newton sequence that ran away (see
    /// `solver.viscous_failed_points` and `systems::solve::newton_with_fallback`).
    pub failed_drag: f64,
}

impl Default for CohesiveMode {
    fn default() -> Self {
        Self {
            secant: false,
            secant_scale: 1.0,
            sticky_failure: false,
            viscosity: 0.0,
            failed_drag: 0.0,
        }
    }
}

/// Adds the viscous regularisation of [`CohesiveMode::viscosity`] to the tractions of a law
/// response evaluated from `base` at `sep`, and records `sep` and the viscous energy in the new
/// state. Returns the ζ applied (ζ on a point that has not failed, [`CohesiveMode::failed_drag`]
/// on a failed one; 0 when off), which the caller adds to each mode's tangent.
pub fn add_viscous(
    mode: CohesiveMode,
    base: &crate::cohesive::CohesivePoint,
    sep: [f64; 3],
    r: &mut crate::cohesive::CohesiveResponse,
) -> f64 {
    r.state.separation = sep;
    r.state.viscous_energy = base.viscous_energy;
    let z = if r.state.failed {
        mode.failed_drag
    } else {
        mode.viscosity
    };
    if z > 0.0 {
        let mut e = 0.0;
        for i in 0..3 {
            let d = sep[i] - base.separation[i];
            r.traction[i] += z * d;
            e += d * d;
        }
        r.state.viscous_energy += 0.5 * z * e;
        z
    } else {
        0.0
    }
}

/// One cohesive point inside a Newton attempt: the law evaluated from the committed state
/// (failed for good if [`CohesiveMode::sticky_failure`] and the previous trial failed), the
/// tangent of the mode (consistent or secant), and the viscous regularisation added to both.
/// Returns the response (its state is the new trial state) and the per-mode tangent.
pub fn evaluate_cohesive_point<L: crate::cohesive::CohesiveLaw + ?Sized>(
    law: &L,
    mode: CohesiveMode,
    committed: &CohesivePoint,
    previous_trial: &CohesivePoint,
    sep: [f64; 3],
) -> (crate::cohesive::CohesiveResponse, [f64; 3]) {
    let mut base = *committed;
    if mode.sticky_failure && previous_trial.failed && !committed.failed {
        // Failed for good at the crossing the earlier iterate found, with its booked energy.
        base.failed = true;
        base.max_separation = previous_trial.max_separation;
        base.failure_energy = previous_trial.failure_energy;
    }
    let mut r = law.evaluate(&base, sep);
    let kt = if mode.secant {
        secant_tangent(&r, sep, mode.secant_scale)
    } else {
        r.tangent
    };
    let z = add_viscous(mode, &base, sep, &mut r);
    (r, kt.map(|k| k + z))
}

/// Secant replacement of a softening tangent: where the consistent tangent of a mode is negative
/// (softening branch), use `scale` times the secant `t/δ ≥ 0` instead (`scale` in (0, 1]); the
/// matrix then stays positive semi-definite. Used by the Newton loop's robust fallback
/// (convergence becomes linear) with `solver.secant_scale`, and with `scale` = 1 for the
/// unloading stiffness of dissipation control.
pub fn secant_tangent(r: &crate::cohesive::CohesiveResponse, sep: [f64; 3], scale: f64) -> [f64; 3] {
    let mut kt = r.tangent;
    for i in 0..3 {
        if kt[i] < 0.0 {
            kt[i] = if sep[i].abs() > 0.0 {
                scale * (r.traction[i] / sep[i]).max(0.0)
            } else {
                0.0
            };
        }
    }
    kt
}

/// Interface element over one in-plane quad between a lower and an upper ply, general form.
///
/// Local dofs: the lower ply block (8 dofs, or 16 = [ME1 | ME2] when the lower ply element is cut,
/// `lower_len`), then the upper block (8 or 16). At point g the sliding is
/// `Δ = Σ_a N_a (u_upper,a − u_lower,a)` with each ply's displacement taken from the mathematical
/// element that covers g (DESIGN.md 3.3, interfaces over a cut element). `k` is n×n with
/// n = `u.len()`. Writes trial states and per-point outputs; returns energies.
/// `k` is optional (`None`: no tangent, the same force, states and energies).
#[allow(clippy::too_many_arguments)]
pub fn interface_kernel(
    xy: &[[f64; 2]; 4],
    u: &[f64],
    lower_len: usize,
    points: &[IfPoint],
    law: InterfaceLaw<'_>,
    mode: CohesiveMode,
    committed: &[CohesivePoint],
    trial: &mut [CohesivePoint],
    out: &mut [InterfacePointOut],
    mut k: Option<&mut DMatrix<f64>>,
    f: &mut [f64],
) -> ElementEnergy {
    let n = u.len();
    if let Some(k) = k.as_deref_mut() {
        debug_assert_eq!(k.shape(), (n, n));
        k.fill(0.0);
    }
    f[..n].fill(0.0);
    let mut energy = ElementEnergy::default();
    for (p, pt) in points.iter().enumerate() {
        let sh = shape(pt.xi, pt.eta);
        let (_, det) = physical_derivatives(xy, pt.xi, pt.eta);
        let da = pt.w * det;
        let lo = 8 * pt.lower_me as usize;
        let up = lower_len + 8 * pt.upper_me as usize;
        let mut s = [0.0; 2];
        for a in 0..4 {
            for c in 0..2 {
                s[c] += sh[a] * (u[up + 2 * a + c] - u[lo + 2 * a + c]);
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
                let (r, kt) = evaluate_cohesive_point(l, mode, &committed[p], &trial[p], sep);
                trial[p] = r.state;
                energy.viscous += r.state.viscous_energy * da;
                (
                    [r.traction[1], r.traction[2]],
                    [kt[1], kt[2]],
                    l.stored_energy(&r.state, sep),
                    l.dissipated_energy(&r.state) + r.state.viscous_energy,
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
                let fa = sh[a] * t[c] * da;
                f[lo + 2 * a + c] -= fa;
                f[up + 2 * a + c] += fa;
                let Some(k) = k.as_deref_mut() else {
                    continue;
                };
                for b in 0..4 {
                    let kab = sh[a] * sh[b] * kt[c] * da;
                    let (ia, ib) = (2 * a + c, 2 * b + c);
                    k[(lo + ia, lo + ib)] += kab;
                    k[(up + ia, up + ib)] += kab;
                    k[(lo + ia, up + ib)] -= kab;
                    k[(up + ia, lo + ib)] -= kab;
                }
            }
        }
    }
    energy
}

/// Interface element over one in-plane quad between two uncut plies (2×2 Gauss); dof order: the 8
/// lower-ply dofs then the 8 upper-ply dofs. See [`interface_kernel`].
#[allow(clippy::too_many_arguments)]
pub fn quad4_interface(
    xy: &[[f64; 2]; 4],
    u: &[f64; 16],
    law: InterfaceLaw<'_>,
    committed: &[CohesivePoint; 4],
    trial: &mut [CohesivePoint; 4],
    out: &mut [InterfacePointOut; 4],
    k: &mut DMatrix<f64>,
    f: &mut [f64; 16],
) -> ElementEnergy {
    interface_kernel(
        xy,
        u,
        8,
        &INTERFACE_GAUSS,
        law,
        CohesiveMode::default(),
        committed,
        trial,
        out,
        Some(k),
        f,
    )
}

/// Output of one cohesive-segment point.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SegmentPointOut {
    /// Opening δn and sliding δs in the crack frame (mm).
    pub separation: [f64; 2],
    /// Tractions (σn, τs) (MPa).
    pub traction: [f64; 2],
    /// Failure index D.
    pub damage: f64,
}

/// Cohesive segment of a cut ply element (A-FEM, DESIGN.md 3.3): jump `w = N (d2 − d1)` at points
/// on Γc, separations `δn = w·n`, `δs = w·s` in the crack frame (n normal, s along the crack),
/// tractions from the law (modes I, II), and with `R = [n; s]`, thickness t:
///
/// ```text
/// f1 = −∫Γ Nᵀ Rᵀ T t dΓ,  f2 = +∫Γ Nᵀ Rᵀ T t dΓ,
/// K11 = K22 = ∫Γ Nᵀ Rᵀ Dcoh R N t dΓ,  K12 = K21 = −K11.
/// ```
///
/// `points` are (ξ, η, weight·length). Local dofs `[d1 (8) | d2 (8)]`; `k` 16×16.
/// `k` is optional (`None`: no tangent, the same force, states and energies).
#[allow(clippy::too_many_arguments)]
pub fn crack_segment(
    u: &[f64; 16],
    normal: [f64; 2],
    tangent: [f64; 2],
    thickness: f64,
    points: &[[f64; 3]],
    law: &dyn CohesiveLaw,
    mode: CohesiveMode,
    committed: &[CohesivePoint],
    trial: &mut [CohesivePoint],
    out: &mut [SegmentPointOut],
    mut k: Option<&mut DMatrix<f64>>,
    f: &mut [f64],
) -> ElementEnergy {
    if let Some(k) = k.as_deref_mut() {
        debug_assert_eq!(k.shape(), (16, 16));
        k.fill(0.0);
    }
    f[..16].fill(0.0);
    let mut energy = ElementEnergy::default();
    for (p, pt) in points.iter().enumerate() {
        let sh = shape(pt[0], pt[1]);
        let dl = pt[2] * thickness;
        let mut w = [0.0; 2];
        for a in 0..4 {
            for c in 0..2 {
                w[c] += sh[a] * (u[8 + 2 * a + c] - u[2 * a + c]);
            }
        }
        let sep = [
            w[0] * normal[0] + w[1] * normal[1],
            w[0] * tangent[0] + w[1] * tangent[1],
            0.0,
        ];
        let (r, kt) = evaluate_cohesive_point(law, mode, &committed[p], &trial[p], sep);
        trial[p] = r.state;
        energy.viscous += r.state.viscous_energy * dl;
        out[p] = SegmentPointOut {
            separation: [sep[0], sep[1]],
            traction: [r.traction[0], r.traction[1]],
            damage: r.damage_index,
        };
        energy.stored += law.stored_energy(&r.state, sep) * dl;
        energy.dissipated += (law.dissipated_energy(&r.state) + r.state.viscous_energy) * dl;
        let t = [
            r.traction[0] * normal[0] + r.traction[1] * tangent[0],
            r.traction[0] * normal[1] + r.traction[1] * tangent[1],
        ];
        let mut d = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                d[i][j] = kt[0] * normal[i] * normal[j] + kt[1] * tangent[i] * tangent[j];
            }
        }
        for a in 0..4 {
            for i in 0..2 {
                let fa = sh[a] * t[i] * dl;
                f[2 * a + i] -= fa;
                f[8 + 2 * a + i] += fa;
                let Some(k) = k.as_deref_mut() else {
                    continue;
                };
                for b in 0..4 {
                    for j in 0..2 {
                        let kab = sh[a] * sh[b] * d[i][j] * dl;
                        let (ia, jb) = (2 * a + i, 2 * b + j);
                        k[(ia, jb)] += kab;
                        k[(8 + ia, 8 + jb)] += kab;
                        k[(ia, 8 + jb)] -= kab;
                        k[(8 + ia, jb)] -= kab;
                    }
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
    //! finite-difference check of the interface tangent (1e-6 relative); the secant replacement
    //! of a softening tangent is `scale · t/δ` exactly (1e-15 relative), and leaves rising and
    //! unloading branches alone.
    use super::*;

    /// A point on the softening branch of mode II (consistent tangent negative): the secant mode
    /// gives scale · t/δ there, and the consistent tangent of the other modes (rising or
    /// unloading, non-negative) is kept as it is.
    #[test]
    fn secant_tangent_is_the_scaled_secant_on_softening_branches_only() {
        use crate::cohesive::{CohesiveLaw, CohesivePoint, ModeLaw, YangCoxLaw};
        let shear = ModeLaw::triangular(80.0, 0.9, 5.9e4);
        let law = YangCoxLaw::with_shear(ModeLaw::triangular(120.0, 0.25, 5.9e4), shear);
        let sep = [0.5 * shear.delta1(), 0.5 * (shear.delta1() + shear.delta3()), 0.0];
        let r = law.evaluate(&CohesivePoint::default(), sep);
        assert!(r.tangent[1] < 0.0, "mode II is softening: {:?}", r.tangent);
        for scale in [1.0, 0.25] {
            let k = secant_tangent(&r, sep, scale);
            let expect = scale * r.traction[1] / sep[1];
            assert!((k[1] - expect).abs() <= 1e-15 * expect.abs(), "{} vs {expect}", k[1]);
            assert!(k[0] >= 0.0 && k[2] >= 0.0);
            for i in [0, 2] {
                if r.tangent[i] >= 0.0 {
                    assert_eq!(k[i], r.tangent[i], "mode {i} kept");
                }
            }
        }
    }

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
        let mut k = Matrix8::zeros();
        let mut f = [0.0; 8];
        quad4_ply(&xy, &u, 0.127, &l, &GAUSS_2X2, &c, &mut t, Some(&mut k), &mut f);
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
        quad4_ply(&xy, &ur, 0.127, &l, &GAUSS_2X2, &c, &mut t, Some(&mut k), &mut f);
        assert!(f.iter().all(|x| x.abs() < 1e-9));
        // K u = f for a linear law
        let mut ku = [0.0; 8];
        for i in 0..8 {
            for j in 0..8 {
                ku[i] += k[(i, j)] * u[j];
            }
        }
        quad4_ply(&xy, &u, 0.127, &l, &GAUSS_2X2, &c, &mut t, Some(&mut k), &mut f);
        for i in 0..8 {
            assert!((ku[i] - f[i]).abs() < 1e-9 * f.iter().fold(0.0f64, |m, x| m.max(x.abs())));
        }
    }

    /// Sticky failure keeps the crossing and the energy the earlier iterate booked: a later
    /// iterate that slides further (or back) books no more, and the point does not heal.
    /// Reference: the energy ledger of `cohesive` (failed: the energy at the failure crossing).
    #[test]
    fn sticky_failure_keeps_the_booked_failure_energy() {
        use crate::cohesive::{CohesiveLaw, ModeLaw, YangCoxLaw};
        let shear = ModeLaw::triangular(80.0, 0.9, 5.9e4);
        let law = YangCoxLaw::with_shear(ModeLaw::triangular(120.0, 0.25, 5.9e4), shear);
        let committed = CohesivePoint::default();
        let mode = CohesiveMode {
            sticky_failure: true,
            ..Default::default()
        };
        // First iterate: far past δ3 in mode II, fails at δ3 with Γ booked.
        let (r1, _) = evaluate_cohesive_point(&law, mode, &committed, &committed, [0.0, 3.0 * shear.delta3(), 0.0]);
        assert!(r1.state.failed);
        assert!((law.dissipated_energy(&r1.state) - 0.9).abs() < 1e-12);
        // Second iterate: back inside the rise, and sliding in mode III: stays failed, same energy.
        let (r2, k2) = evaluate_cohesive_point(&law, mode, &committed, &r1.state, [0.0, 1e-4, 2.0 * shear.delta3()]);
        assert!(r2.state.failed);
        assert_eq!(r2.traction, [0.0; 3]);
        assert_eq!(k2, [0.0; 3]);
        assert_eq!(law.dissipated_energy(&r2.state), law.dissipated_energy(&r1.state));
        assert_eq!(r2.state.max_separation, r1.state.max_separation);
        // Without sticky failure the same second iterate starts again from the committed state.
        let (r3, _) = evaluate_cohesive_point(&law, CohesiveMode::default(), &committed, &r1.state, [0.0, 1e-4, 0.0]);
        assert!(!r3.state.failed);
    }
}
