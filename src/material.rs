//! Ply constitutive law: plane-stress orthotropic elasticity rotated by the fibre angle, with the
//! Ramberg–Osgood shear plasticity of [`crate::plasticity`] and fibre rupture (DESIGN.md 2.1, 3.4, 3.5).
//!
//! Local frame: 1 = fibre, 2 = in-plane transverse. With ν21 = ν12 E2/E1 and Δ = 1 − ν12 ν21,
//!
//! ```text
//! Q11 = E1/Δ,  Q22 = E2/Δ,  Q12 = ν12 E2/Δ,  Q66 = G12.
//! ```
//!
//! Engineering strains rotate as ε_local = T ε_global with c = cos θ, s = sin θ,
//!
//! ```text
//!        [  c²     s²     c s    ]
//!   T =  [  s²     c²    −c s    ]
//!        [ −2cs   2cs   c² − s²  ]
//! ```
//!
//! and energy invariance gives σ_global = Tᵀ σ_local and D_global = Tᵀ D_local T.

use crate::plasticity::{RambergOsgood, ShearState};

/// Residual fraction of E1 (and ν12) kept after fibre rupture, so that the stiffness stays
/// positive definite.
pub const RUPTURE_RESIDUAL: f64 = 1e-6;

/// Elastic and inelastic data of one ply, as the kernels need them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlyLaw {
    /// Fibre modulus E1 (MPa).
    pub e1: f64,
    /// Transverse modulus E2 (MPa).
    pub e2: f64,
    /// Major Poisson ratio ν12 (-).
    pub nu12: f64,
    /// In-plane shear modulus G12 (MPa).
    pub g12: f64,
    /// Fibre angle θ from global x (radians).
    pub angle: f64,
    /// Ramberg–Osgood shear law, `None` for linear shear.
    pub shear: Option<RambergOsgood>,
    /// Fibre rupture strain εf (-), `None` for no rupture.
    pub rupture_strain: Option<f64>,
}

/// State of one ply integration point (plain data).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlyPoint {
    /// Plastic shear state (Ramberg–Osgood).
    pub shear: ShearState,
    /// Fibres ruptured (permanent once committed).
    pub ruptured: bool,
    /// Global strain [εx, εy, γxy] (-).
    pub strain: [f64; 3],
    /// Global stress [σx, σy, τxy] (MPa).
    pub stress: [f64; 3],
}

/// Result of a constitutive update at one point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlyResponse {
    /// Global stress [σx, σy, τxy] (MPa).
    pub stress: [f64; 3],
    /// Global consistent tangent, row-major 3×3 (MPa).
    pub tangent: [f64; 9],
    /// Recoverable energy density (mJ/mm³).
    pub stored: f64,
    /// Plastic dissipation density so far (mJ/mm³).
    pub dissipated: f64,
}

impl PlyLaw {
    /// Rotation T of engineering strain from global to local (row-major).
    pub fn strain_rotation(&self) -> [f64; 9] {
        let (s, c) = self.angle.sin_cos();
        [
            c * c,
            s * s,
            c * s,
            s * s,
            c * c,
            -c * s,
            -2.0 * c * s,
            2.0 * c * s,
            c * c - s * s,
        ]
    }

    /// Local plane-stress stiffness entries (Q11, Q22, Q12) for intact or ruptured fibres.
    pub fn local_q(&self, ruptured: bool) -> (f64, f64, f64) {
        let (e1, nu12) = if ruptured {
            (self.e1 * RUPTURE_RESIDUAL, self.nu12 * RUPTURE_RESIDUAL)
        } else {
            (self.e1, self.nu12)
        };
        let nu21 = nu12 * self.e2 / e1;
        let d = 1.0 - nu12 * nu21;
        (e1 / d, self.e2 / d, nu12 * self.e2 / d)
    }

    /// Elastic global stiffness D = Tᵀ Q T (row-major), intact fibres.
    pub fn elastic_global(&self) -> [f64; 9] {
        let (q11, q22, q12) = self.local_q(false);
        let local = [q11, q12, 0.0, q12, q22, 0.0, 0.0, 0.0, self.g12];
        rotate_tangent(&self.strain_rotation(), &local)
    }

    /// Local strain [ε1, ε2, γ12] from global.
    pub fn to_local(&self, strain: &[f64; 3]) -> [f64; 3] {
        mat3_vec(&self.strain_rotation(), strain)
    }

    /// Constitutive update: from the committed point and the global strain, the trial point and
    /// the response. Pure and allocation free.
    pub fn update(&self, committed: &PlyPoint, strain: &[f64; 3], trial: &mut PlyPoint) -> PlyResponse {
        self.update_rotated(&self.strain_rotation(), committed, strain, trial)
    }

    /// [`PlyLaw::update`] with the strain rotation `t` = [`PlyLaw::strain_rotation`] computed by
    /// the caller (once per element rather than once per point: the same numbers).
    pub fn update_rotated(
        &self,
        t: &[f64; 9],
        committed: &PlyPoint,
        strain: &[f64; 3],
        trial: &mut PlyPoint,
    ) -> PlyResponse {
        let el = mat3_vec(t, strain);
        let ruptured = committed.ruptured;
        let (q11, q22, q12) = self.local_q(ruptured);
        let s1 = q11 * el[0] + q12 * el[1];
        let s2 = q12 * el[0] + q22 * el[1];
        let (tau, dtau, shear_state, dissipated) = match &self.shear {
            Some(ro) => {
                let r = ro.return_map(&committed.shear, el[2]);
                (r.stress, r.tangent, r.state, ro.dissipation_of(&r.state))
            }
            None => (self.g12 * el[2], self.g12, committed.shear, 0.0),
        };
        let local_stress = [s1, s2, tau];
        let local_tangent = [q11, q12, 0.0, q12, q22, 0.0, 0.0, 0.0, dtau];
        // σ_g = Tᵀ σ_l
        let mut stress = [0.0; 3];
        for i in 0..3 {
            for k in 0..3 {
                stress[i] += t[k * 3 + i] * local_stress[k];
            }
        }
        let tangent = rotate_tangent(t, &local_tangent);
        let stored = 0.5 * (s1 * el[0] + s2 * el[1]) + 0.5 * tau * tau / self.g12;
        trial.shear = shear_state;
        trial.ruptured = ruptured;
        trial.strain = *strain;
        trial.stress = stress;
        PlyResponse {
            stress,
            tangent,
            stored,
            dissipated,
        }
    }
}

/// y = A x for a row-major 3×3.
pub fn mat3_vec(a: &[f64; 9], x: &[f64; 3]) -> [f64; 3] {
    [
        a[0] * x[0] + a[1] * x[1] + a[2] * x[2],
        a[3] * x[0] + a[4] * x[1] + a[5] * x[2],
        a[6] * x[0] + a[7] * x[1] + a[8] * x[2],
    ]
}

/// Tᵀ D T for row-major 3×3 matrices.
pub fn rotate_tangent(t: &[f64; 9], d: &[f64; 9]) -> [f64; 9] {
    let mut dt = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            let mut s = 0.0;
            for k in 0..3 {
                s += d[i * 3 + k] * t[k * 3 + j];
            }
            dt[i * 3 + j] = s;
        }
    }
    let mut out = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            let mut s = 0.0;
            for k in 0..3 {
                s += t[k * 3 + i] * dt[k * 3 + j];
            }
            out[i * 3 + j] = s;
        }
    }
    out
}

/// Out-of-plane shear modulus of a ply for sliding along a global direction at angle `dir` (radians):
/// 1/G = cos²φ/G13 + sin²φ/G23 with φ the angle between the sliding direction and the fibres.
pub fn transverse_shear_modulus(g13: f64, g23: f64, fibre_angle: f64, dir: f64) -> f64 {
    let phi = dir - fibre_angle;
    let (s, c) = phi.sin_cos();
    1.0 / (c * c / g13 + s * s / g23)
}

/// Physical interface shear stiffness K = 3 / (t_a/G_a + t_b/G_b) (N/mm³, DESIGN.md 2.2).
pub fn interface_stiffness(t_a: f64, g_a: f64, t_b: f64, g_b: f64) -> f64 {
    3.0 / (t_a / g_a + t_b / g_b)
}

#[cfg(test)]
mod tests {
    //! Reference: classical lamination theory (DESIGN.md 2.1): the [90/0]s E-glass/913 laminate has
    //! Ex = 29.87 GPa (0.1 %); finite-difference check of the rotated tangent (1e-6 relative).
    use super::*;

    fn law(angle_deg: f64) -> PlyLaw {
        PlyLaw {
            e1: 43900.0,
            e2: 15400.0,
            nu12: 0.3,
            g12: 4340.0,
            angle: angle_deg.to_radians(),
            shear: Some(RambergOsgood {
                g12: 4340.0,
                tau0: 30.0,
                alpha: 0.01,
                n: 6.8,
            }),
            rupture_strain: None,
        }
    }

    #[test]
    fn clt_cross_ply_modulus() {
        // Equal thicknesses: A = (D90 + D0)/2; Ex = (A11 − A12²/A22).
        let a = law(90.0).elastic_global();
        let b = law(0.0).elastic_global();
        let a11 = 0.5 * (a[0] + b[0]);
        let a12 = 0.5 * (a[1] + b[1]);
        let a22 = 0.5 * (a[4] + b[4]);
        let ex = a11 - a12 * a12 / a22;
        assert!((ex - 29870.0).abs() / 29870.0 < 1e-3, "Ex = {ex}");
        let nuxy = a12 / a22;
        assert!((nuxy - 0.156).abs() < 0.002, "nuxy = {nuxy}");
        // Symmetric rotated stiffness.
        let d = law(30.0).elastic_global();
        for i in 0..3 {
            for j in 0..3 {
                assert!((d[i * 3 + j] - d[j * 3 + i]).abs() < 1e-9 * d[0]);
            }
        }
    }

    #[test]
    fn tangent_matches_finite_differences() {
        let l = law(30.0);
        let committed = PlyPoint::default();
        let strain = [0.004, -0.002, 0.015];
        let mut tr = PlyPoint::default();
        let r = l.update(&committed, &strain, &mut tr);
        let h = 1e-7;
        for j in 0..3 {
            let mut sp = strain;
            let mut sm = strain;
            sp[j] += h;
            sm[j] -= h;
            let rp = l.update(&committed, &sp, &mut tr);
            let rm = l.update(&committed, &sm, &mut tr);
            for i in 0..3 {
                let fd = (rp.stress[i] - rm.stress[i]) / (2.0 * h);
                let an = r.tangent[i * 3 + j];
                assert!(
                    (fd - an).abs() <= 1e-6 * r.tangent[0].abs().max(1.0),
                    "D[{i}{j}] fd {fd} an {an}"
                );
            }
        }
    }

    #[test]
    fn physical_interface_stiffness_e_glass() {
        // DESIGN.md 2.2: about 5.9e4 N/mm³ for E-glass/913 90/0.
        let g23 = 15400.0 / 2.6;
        let ga = transverse_shear_modulus(4340.0, g23, 90f64.to_radians(), 0.0);
        let gb = transverse_shear_modulus(4340.0, g23, 0.0, 0.0);
        let k = interface_stiffness(0.127, ga, 0.127, gb);
        assert!((k - 5.9e4).abs() / 5.9e4 < 0.01, "K = {k}");
    }
}
