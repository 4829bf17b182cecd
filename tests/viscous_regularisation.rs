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
//! * a failed point carries no viscous traction;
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
    k: Vec<f64>,
    trial: Vec<CohesivePoint>,
    viscous: f64,
    dissipated: f64,
}

fn eval(u: &[f64; 16], committed: &[CohesivePoint], z: f64) -> Out {
    let l = law();
    let pts = interface_gauss();
    let mut trial = committed.to_vec();
    let mut out = vec![InterfacePointOut::default(); pts.len()];
    let (mut k, mut f) = (vec![0.0; 256], vec![0.0; 16]);
    let mode = CohesiveMode {
        viscosity: z,
        ..Default::default()
    };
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
        &mut k,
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
    // Force difference = ζ ∫ Nᵀ N dA (u − u_c) on the relative sliding (lower block negative).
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
    let h = 1e-9;
    let kscale = b.k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for j in 0..16 {
        let (mut up, mut um) = (u, u);
        up[j] += h;
        um[j] -= h;
        let (fp, fm) = (eval(&up, &c, z).f, eval(&um, &c, z).f);
        for i in 0..16 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            assert!(
                (b.k[i * 16 + j] - fd).abs() <= 1e-5 * kscale,
                "K[{i},{j}] {} vs {fd}",
                b.k[i * 16 + j]
            );
        }
    }
    // ζ = 0 is the unregularised kernel, bit for bit.
    let a2 = eval(&u, &c, 0.0);
    assert_eq!(a.f, a2.f);
    assert_eq!(a.viscous, 0.0);
}

#[test]
fn failed_points_carry_no_viscous_traction() {
    let l = law();
    let d3 = l.modes[1].delta3();
    let uc = dofs(1.5 * d3, 0.0);
    let c = committed_at(&uc);
    assert!(c.iter().all(|p| p.failed));
    let u = dofs(2.0 * d3, 0.0);
    let (a, b) = (eval(&u, &c, 0.0), eval(&u, &c, 1e4));
    assert_eq!(a.f, b.f);
    assert_eq!(b.viscous, 0.0);
    assert!(b.trial.iter().all(|p| p.failed));
}
