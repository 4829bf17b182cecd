//! Viscous regularisation of the cohesive laws (`[solver] viscosity`, see
//! `afem::element::CohesiveMode::viscosity`), on one interface element (unit-free square, 2×2
//! Gauss) with the Yang–Cox law.
//!
//! Reference (exact for the definition t = t_law(δ) + ζ (δ − δ_c), tangent K_law + ζ, viscous
//! energy ½ ζ |δ − δ_c|² per area):
//! * internal force difference between ζ > 0 and ζ = 0 equals ζ ∫ Nᵀ N dA (u − u_c), to 1e-12;
//! * the tangent with ζ matches central finite differences of the force on the softening
//!   branch (relative 1e-5, the FD step error);
//! * the element's viscous energy equals ½ ζ Σ_g w_g |Δ_g − Δ_c,g|² (1e-12), and it is included
//!   in the dissipated energy;
//! * a failed point carries no viscous traction, except in the steps at held U
//!   (`CohesiveMode::failed_drag`), where it carries exactly the viscous one (1e-12), with the
//!   tangent checked by finite differences (relative 1e-5);
//! * ζ = 0 changes nothing (bit-identical forces).

use afem::cohesive::{CohesivePoint, ModeLaw, YangCoxLaw};
use afem::element::{interface_gauss, interface_kernel, CohesiveMode, InterfaceLaw, InterfacePointOut};

const SQUARE: [[f64; 2]; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];

fn law() -> YangCoxLaw {
    YangCoxLaw::new([
        ModeLaw::triangular(120.0, 0.25, 6e4),
        ModeLaw::triangular(80.0, 0.9, 6e4),
        ModeLaw::triangular(80.0, 0.9, 6e4),
    ])
}

struct Out {
    f: Vec<f64>,
    k: nalgebra::DMatrix<f64>,
    trial: Vec<CohesivePoint>,
    viscous: f64,
    dissipated: f64,
}

fn eval(u: &[f64; 16], committed: &[CohesivePoint], z: f64) -> Out {
    let mode = CohesiveMode {
        viscosity: z,
        ..Default::default()
    };
    eval_mode(u, committed, mode)
}

fn eval_mode(u: &[f64; 16], committed: &[CohesivePoint], mode: CohesiveMode) -> Out {
    let l = law();
    let pts = interface_gauss();
    let mut trial = committed.to_vec();
    let mut out = vec![InterfacePointOut::default(); pts.len()];
    let (mut k, mut f) = (nalgebra::DMatrix::zeros(16, 16), vec![0.0; 16]);
    let e = interface_kernel(
        &SQUARE,
        u,
        8,
        &pts,
        InterfaceLaw::Cohesive(&l),
        mode,
        committed,
        &mut trial,
        &mut out,
        Some(&mut k),
        &mut f,
    );
    Out {
        f,
        k,
        trial,
        viscous: e.viscous,
        dissipated: e.dissipated,
    }
}

/// Upper ply sliding uniformly by (sx, sy) plus a linear variation, lower ply fixed.
fn dofs(sx: f64, sy: f64) -> [f64; 16] {
    let mut u = [0.0; 16];
    for (a, xy) in SQUARE.iter().enumerate() {
        u[8 + 2 * a] = sx * (1.0 + 0.3 * xy[0]);
        u[8 + 2 * a + 1] = sy * (1.0 - 0.2 * xy[1]);
    }
    u
}

/// Committed states from an earlier increment at `u_c`.
fn committed_at(u_c: &[f64; 16]) -> Vec<CohesivePoint> {
    let virgin = vec![CohesivePoint::default(); 4];
    eval(u_c, &virgin, 0.0).trial
}

#[test]
fn viscous_force_tangent_and_energy() {
    let l = law();
    let d1 = l.modes[1].delta1();
    let d3 = l.modes[1].delta3();
    // Committed just past the peak, trial further on the softening branch.
    let uc = dofs(1.2 * d1, 0.3 * d1);
    let c = committed_at(&uc);
    let u = dofs(1.2 * d1 + 0.1 * (d3 - d1), 0.4 * d1);
    let z = 500.0;
    let (a, b) = (eval(&u, &c, 0.0), eval(&u, &c, z));
    let (expect, energy) = viscous_force(&u, &uc, z);
    let scale = expect.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for j in 0..16 {
        assert!(
            ((b.f[j] - a.f[j]) - expect[j]).abs() <= 1e-12 * scale.max(1.0),
            "dof {j}"
        );
    }
    assert!(
        (b.viscous - energy).abs() <= 1e-12 * energy,
        "{} vs {energy}",
        b.viscous
    );
    assert!((b.dissipated - a.dissipated - energy).abs() <= 1e-12 * b.dissipated.max(1e-30));
    // Tangent against central differences.
    check_tangent(&u, &b.k, |u| eval(u, &c, z).f);
    // ζ = 0 is the unregularised kernel, bit for bit.
    let a2 = eval(&u, &c, 0.0);
    assert_eq!(a.f, a2.f);
    assert_eq!(a.viscous, 0.0);
}

/// ζ ∫ Nᵀ N dA (u − u_c) on the relative displacement (lower block negative), and the viscous
/// energy ½ ζ ∫ |Δ − Δ_c|² dA.
fn viscous_force(u: &[f64; 16], uc: &[f64; 16], z: f64) -> ([f64; 16], f64) {
    let pts = interface_gauss();
    let mut expect = [0.0; 16];
    let mut energy = 0.0;
    for p in &pts {
        let n = afem::element::shape(p.xi, p.eta);
        let det = afem::element::physical_derivatives(&SQUARE, p.xi, p.eta).1;
        let w = p.w * det;
        let mut d = [0.0; 2];
        for i in 0..4 {
            for c in 0..2 {
                d[c] += n[i] * ((u[8 + 2 * i + c] - u[2 * i + c]) - (uc[8 + 2 * i + c] - uc[2 * i + c]));
            }
        }
        energy += 0.5 * z * (d[0] * d[0] + d[1] * d[1]) * w;
        for i in 0..4 {
            for c in 0..2 {
                expect[8 + 2 * i + c] += n[i] * z * d[c] * w;
                expect[2 * i + c] -= n[i] * z * d[c] * w;
            }
        }
    }
    (expect, energy)
}

/// The element tangent `k` against central differences of `force` at `u` (relative 1e-5 of the
/// largest entry, the step error).
fn check_tangent(u: &[f64; 16], k: &nalgebra::DMatrix<f64>, force: impl Fn(&[f64; 16]) -> Vec<f64>) {
    let h = 1e-9;
    let kscale = k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for j in 0..16 {
        let (mut up, mut um) = (*u, *u);
        up[j] += h;
        um[j] -= h;
        let (fp, fm) = (force(&up), force(&um));
        for i in 0..16 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            assert!(
                (k[(i, j)] - fd).abs() <= 1e-5 * kscale,
                "K[{i},{j}] {} vs {fd}",
                k[(i, j)]
            );
        }
    }
}

/// A committed state failed at every point (mode II slid to 1.5 δ3): (δ3, its dofs, its points).
fn failed_committed() -> (f64, [f64; 16], Vec<CohesivePoint>) {
    let d3 = law().modes[1].delta3();
    let uc = dofs(1.5 * d3, 0.0);
    let c = committed_at(&uc);
    assert!(c.iter().all(|p| p.failed));
    (d3, uc, c)
}

/// In the steps at held U (`CohesiveMode::failed_drag` = ζ), failed points carry the viscous
/// traction too: opening past δ3 from a failed committed state, the force is exactly the viscous
/// one (the law carries nothing), the tangent matches finite differences, and the energy is
/// booked as viscous.
#[test]
fn failed_points_carry_the_viscous_drag_at_held_u() {
    let (d3, uc, c) = failed_committed();
    let u = dofs(2.0 * d3, 0.3 * d3);
    let z = 1e4;
    let mode = CohesiveMode {
        viscosity: z,
        failed_drag: z,
        ..Default::default()
    };
    let (a, b) = (eval(&u, &c, 0.0), eval_mode(&u, &c, mode));
    let (expect, energy) = viscous_force(&u, &uc, z);
    let scale = expect.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(scale > 0.0);
    for j in 0..16 {
        assert!(((b.f[j] - a.f[j]) - expect[j]).abs() <= 1e-12 * scale, "dof {j}");
    }
    assert!(
        (b.viscous - energy).abs() <= 1e-12 * energy,
        "{} vs {energy}",
        b.viscous
    );
    assert!(b.trial.iter().all(|p| p.failed));
    check_tangent(&u, &b.k, |u| eval_mode(u, &c, mode).f);
}

#[test]
fn failed_points_carry_no_viscous_traction() {
    let (d3, _, c) = failed_committed();
    let u = dofs(2.0 * d3, 0.0);
    let (a, b) = (eval(&u, &c, 0.0), eval(&u, &c, 1e4));
    assert_eq!(a.f, b.f);
    assert_eq!(b.viscous, 0.0);
    assert!(b.trial.iter().all(|p| p.failed));
}
