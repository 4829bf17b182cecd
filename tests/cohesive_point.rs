//! The interface element kernel `afem::element::quad4_interface` with the Yang & Cox law (DESIGN.md 3.1,
//! 7.1 "check every branch against finite differences"; element.rs: sliding Δ = N (u_upper − u_lower),
//! K = ∫ [Nᵀ k N, −Nᵀ k N; −Nᵀ k N, Nᵀ k N] dA, f = ∫ [−Nᵀ t; Nᵀ t] dA).
//!
//! Reference: (1) the kernel's own internal force, differentiated by central finite differences
//! (step 1e-9 mm, far from every kink of the law, so the difference quotient of the piecewise-linear
//! law is exact up to round-off); (2) the single-point law `YangCoxLaw::evaluate` through the public API:
//! a uniform sliding Δ over the element must integrate to the point traction times the area on every
//! node set (each node carrying ∫N_a dA = A/4 on a parallelogram), with the point energies times the
//! area, on a unit square and on a distorted quad (area by the shoelace formula).
//!
//! Law: E-glass/913 strengths and toughnesses (σ̂n = 120 MPa, GIc = 0.25 N/mm, τ̂ = 80 MPa,
//! GIIc = GIIIc = 0.9 N/mm) with mode II triangular at K = 5.9e4 N/mm³ and mode III trapezoidal
//! (plateau 0.5 δ1) at 0.8 K, so that a mix-up of the x and y components would show. Branches:
//! rising (elastic), plateau (mode III), softening, secant unloading after softening, elastic
//! unloading below δ1, failed, and mixtures of them over the four Gauss points, with both signs of
//! sliding, on a distorted element.
//!
//! Tolerances: tangent vs finite differences 1e-5 relative to the largest tangent entry (measured
//! ~1e-9); uniform-sliding forces and energies 1e-12 relative; symmetry of the tangent 1e-12 relative.

use afem::cohesive::{CohesiveLaw, CohesivePoint, ModeLaw, YangCoxLaw};
use afem::element::{physical_derivatives, quad4_interface, shape, InterfaceLaw, InterfacePointOut, GAUSS_2X2};

const K: f64 = 5.9e4;
const TAU: f64 = 80.0;
const G2: f64 = 0.9;

fn law() -> YangCoxLaw {
    let k3 = 0.8 * K;
    YangCoxLaw::new([
        ModeLaw::triangular(120.0, 0.25, K),
        ModeLaw::triangular(TAU, G2, K),
        ModeLaw::trapezoidal(TAU, G2, k3, 0.5 * TAU / k3),
    ])
}

const DISTORTED: [[f64; 2]; 4] = [[0.0, 0.0], [1.3, 0.2], [1.1, 1.4], [-0.2, 0.9]];
const SQUARE: [[f64; 2]; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];

fn shoelace(xy: &[[f64; 2]; 4]) -> f64 {
    (0..4)
        .map(|k| {
            let (a, b) = (xy[k], xy[(k + 1) % 4]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

/// Branch of one mode at one point.
#[derive(Clone, Copy, Debug)]
enum Branch {
    /// Loading on the rise, virgin history: |s| = q·δ1.
    Rising(f64),
    /// Loading on the plateau (mode III): |s| = δ1 + q (δ2 − δ1), history just below.
    Plateau(f64),
    /// Loading on the softening branch: |s| = δ2 + q (δ3 − δ2), history at 0.9 |s|.
    Softening(f64),
    /// Secant unloading: history δmax = δ2 + q (δ3 − δ2), |s| = 0.5 δmax.
    Secant(f64),
    /// Elastic unloading below the peak: history 0.9 δ1, |s| = q · 0.9 δ1.
    ElasticUnload(f64),
}

/// (sliding, committed δmax) of one mode for a branch; `sign` gives the sliding's sign.
fn setup(m: &ModeLaw, b: Branch, sign: f64) -> (f64, f64) {
    let (d1, d2, d3) = (m.delta1(), m.delta2(), m.delta3());
    let (s, hist) = match b {
        Branch::Rising(q) => (q * d1, 0.0),
        Branch::Plateau(q) => {
            let s = d1 + q * (d2 - d1);
            (s, d1 + 0.5 * q * (d2 - d1))
        }
        Branch::Softening(q) => {
            let s = d2 + q * (d3 - d2);
            (s, (0.9 * s).max(d2 + 0.5 * q * (d3 - d2)))
        }
        Branch::Secant(q) => {
            let h = d2 + q * (d3 - d2);
            (0.5 * h, h)
        }
        Branch::ElasticUnload(q) => (q * 0.9 * d1, 0.9 * d1),
    };
    (sign * s, hist)
}

/// Nodal sliding Δ_a (4 nodes × 2) that gives the Gauss-point slidings `s[p]`: solves N(ξ_p) Δ = s.
fn nodal_sliding(s: &[[f64; 2]; 4]) -> [[f64; 2]; 4] {
    let mut m = nalgebra::Matrix4::<f64>::zeros();
    for (p, g) in GAUSS_2X2.iter().enumerate() {
        let n = shape(g[0], g[1]);
        for a in 0..4 {
            m[(p, a)] = n[a];
        }
    }
    let inv = m.try_inverse().expect("Gauss-point interpolation is invertible");
    let mut d = [[0.0; 2]; 4];
    for c in 0..2 {
        let rhs = nalgebra::Vector4::new(s[0][c], s[1][c], s[2][c], s[3][c]);
        let x = inv * rhs;
        for a in 0..4 {
            d[a][c] = x[a];
        }
    }
    d
}

/// Element dofs (lower 8, upper 8) from a smooth lower-ply field and nodal slidings.
fn element_dofs(xy: &[[f64; 2]; 4], d: &[[f64; 2]; 4]) -> [f64; 16] {
    let mut u = [0.0; 16];
    for a in 0..4 {
        let (x, y) = (xy[a][0], xy[a][1]);
        let lower = [1e-3 * x - 4e-4 * y + 2e-4, 3e-4 * x + 7e-4 * y - 1e-4];
        for c in 0..2 {
            u[2 * a + c] = lower[c];
            u[8 + 2 * a + c] = lower[c] + d[a][c];
        }
    }
    u
}

struct Eval {
    k: nalgebra::DMatrix<f64>,
    f: [f64; 16],
    trial: [CohesivePoint; 4],
    out: [InterfacePointOut; 4],
    stored: f64,
    dissipated: f64,
}

fn eval(xy: &[[f64; 2]; 4], u: &[f64; 16], l: InterfaceLaw<'_>, c: &[CohesivePoint; 4]) -> Eval {
    let mut e = Eval {
        k: nalgebra::DMatrix::from_element(16, 16, f64::NAN),
        f: [f64::NAN; 16],
        trial: [CohesivePoint::default(); 4],
        out: [InterfacePointOut::default(); 4],
        stored: 0.0,
        dissipated: 0.0,
    };
    let en = quad4_interface(xy, u, l, c, &mut e.trial, &mut e.out, &mut e.k, &mut e.f);
    e.stored = en.stored;
    e.dissipated = en.dissipated;
    e
}

/// Largest |K − K_fd| relative to max |K|, and the asymmetry of K.
fn fd_error(xy: &[[f64; 2]; 4], u: &[f64; 16], l: InterfaceLaw<'_>, c: &[CohesivePoint; 4]) -> (f64, f64, f64) {
    let base = eval(xy, u, l, c);
    let h = 1e-9;
    let scale = base.k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut worst = 0.0f64;
    for j in 0..16 {
        let (mut up, mut um) = (*u, *u);
        up[j] += h;
        um[j] -= h;
        let (fp, fm) = (eval(xy, &up, l, c).f, eval(xy, &um, l, c).f);
        for i in 0..16 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            worst = worst.max((base.k[(i, j)] - fd).abs());
        }
    }
    let mut asym = 0.0f64;
    for i in 0..16 {
        for j in 0..16 {
            asym = asym.max((base.k[(i, j)] - base.k[(j, i)]).abs());
        }
    }
    (worst / scale.max(1e-300), asym / scale.max(1e-300), scale)
}

/// Builds (dofs, committed states, expected slidings) for per-point (mode II, mode III) branches.
fn scenario(
    xy: &[[f64; 2]; 4],
    l: &YangCoxLaw,
    branches: [(Branch, Branch); 4],
) -> ([f64; 16], [CohesivePoint; 4], [[f64; 2]; 4]) {
    let signs = [[1.0, -1.0], [-1.0, 1.0], [1.0, 1.0], [-1.0, -1.0]];
    let mut s = [[0.0; 2]; 4];
    let mut c = [CohesivePoint::default(); 4];
    for p in 0..4 {
        let (b2, b3) = branches[p];
        let (s2, h2) = setup(&l.modes[1], b2, signs[p][0]);
        let (s3, h3) = setup(&l.modes[2], b3, signs[p][1]);
        s[p] = [s2, s3];
        c[p].max_separation = [0.0, h2, h3];
        assert!(
            l.damage_index(&c[p]) < 1.0 && !l.meets_failure(&c[p]),
            "scenario history must not be failed"
        );
    }
    let u = element_dofs(xy, &nodal_sliding(&s));
    (u, c, s)
}

fn check_scenario(name: &str, branches: [(Branch, Branch); 4], expect_negative: bool) {
    let l = law();
    let (u, c, s) = scenario(&DISTORTED, &l, branches);
    let e = eval(&DISTORTED, &u, InterfaceLaw::Cohesive(&l), &c);
    // The kernel saw the slidings we built and evaluated the law at them.
    let mut negative = false;
    for p in 0..4 {
        for comp in 0..2 {
            assert!(
                (e.out[p].sliding[comp] - s[p][comp]).abs() <= 1e-12 * s[p][comp].abs().max(1e-6),
                "{name}: point {p} sliding {:?} vs {:?}",
                e.out[p].sliding,
                s[p]
            );
        }
        let sep = [0.0, e.out[p].sliding[0], e.out[p].sliding[1]];
        let r = l.evaluate(&c[p], sep);
        // The kernel also records the separation (the start of the next viscous rate; no
        // viscosity here).
        let mut expect = r.state;
        expect.separation = sep;
        assert_eq!(e.trial[p], expect, "{name}: point {p} trial state");
        assert!(!r.state.failed, "{name}: point {p} must not fail");
        assert_eq!(e.out[p].traction, [r.traction[1], r.traction[2]]);
        assert_eq!(e.out[p].damage, r.damage_index);
        negative |= r.tangent[1] < 0.0 || r.tangent[2] < 0.0;
    }
    assert_eq!(negative, expect_negative, "{name}: softening tangent present?");
    let (err, asym, scale) = fd_error(&DISTORTED, &u, InterfaceLaw::Cohesive(&l), &c);
    eprintln!("{name}: tangent vs central differences {err:.2e}, asymmetry {asym:.1e} (max |K| {scale:.3e})");
    assert!(err < 1e-5, "{name}: tangent differs from finite differences by {err:e}");
    assert!(asym < 1e-12, "{name}: tangent not symmetric ({asym:e})");
}

use Branch::*;

#[test]
fn tangent_matches_finite_differences_on_the_rising_branch() {
    check_scenario(
        "rising",
        [
            (Rising(0.3), Rising(0.7)),
            (Rising(0.8), Rising(0.2)),
            (Rising(0.5), Rising(0.5)),
            (Rising(0.1), Rising(0.9)),
        ],
        false,
    );
}

#[test]
fn tangent_matches_finite_differences_on_the_softening_branch() {
    check_scenario(
        "softening",
        [
            (Softening(0.05), Softening(0.10)),
            (Softening(0.12), Softening(0.04)),
            (Softening(0.08), Softening(0.08)),
            (Softening(0.03), Softening(0.13)),
        ],
        true,
    );
    check_scenario(
        "plateau (mode III) with softening mode II",
        [
            (Softening(0.06), Plateau(0.3)),
            (Softening(0.10), Plateau(0.7)),
            (Rising(0.4), Plateau(0.5)),
            (Softening(0.02), Plateau(0.2)),
        ],
        true,
    );
}

#[test]
fn tangent_matches_finite_differences_on_the_unloading_branches() {
    check_scenario(
        "secant unloading",
        [
            (Secant(0.1), Secant(0.2)),
            (Secant(0.3), Secant(0.05)),
            (Secant(0.2), Secant(0.2)),
            (Secant(0.05), Secant(0.3)),
        ],
        false,
    );
    check_scenario(
        "elastic unloading below the peak",
        [
            (ElasticUnload(0.5), ElasticUnload(0.2)),
            (ElasticUnload(0.9), ElasticUnload(0.6)),
            (ElasticUnload(0.3), ElasticUnload(0.3)),
            (ElasticUnload(0.7), ElasticUnload(0.8)),
        ],
        false,
    );
    check_scenario(
        "every branch at once",
        [
            (Rising(0.6), Softening(0.07)),
            (Secant(0.15), Plateau(0.4)),
            (Softening(0.09), ElasticUnload(0.5)),
            (ElasticUnload(0.4), Secant(0.1)),
        ],
        true,
    );
}

#[test]
fn failed_points_carry_nothing_and_elastic_interfaces_match_too() {
    let l = law();
    let (u, mut c, _) = scenario(
        &DISTORTED,
        &l,
        [
            (Secant(0.1), Secant(0.2)),
            (Secant(0.3), Secant(0.05)),
            (Secant(0.2), Secant(0.2)),
            (Secant(0.05), Secant(0.3)),
        ],
    );
    for p in c.iter_mut() {
        p.failed = true;
    }
    let e = eval(&DISTORTED, &u, InterfaceLaw::Cohesive(&l), &c);
    assert!(e.k.iter().all(|&x| x == 0.0), "failed: zero tangent");
    assert!(e.f.iter().all(|&x| x == 0.0), "failed: zero force");
    assert_eq!(e.stored, 0.0);
    // Failed points keep their dissipation: Σ_p G(δmax,p) · w_p det J(ξ_p) (2×2 Gauss is exact for
    // the bilinear det J, so the weights sum to the shoelace area).
    let mut expect = 0.0;
    let mut weights = 0.0;
    for (p, g) in GAUSS_2X2.iter().enumerate() {
        let (_, det) = physical_derivatives(&DISTORTED, g[0], g[1]);
        expect += l.dissipated_energy(&c[p]) * g[2] * det;
        weights += g[2] * det;
    }
    assert!((weights - shoelace(&DISTORTED)).abs() < 1e-14);
    assert!(
        (e.dissipated - expect).abs() <= 1e-12 * expect,
        "failed: dissipated {} vs {expect}",
        e.dissipated
    );
    // Elastic interface law: tangent and uniform-sliding force.
    let el = InterfaceLaw::Elastic { kx: K, ky: 0.8 * K };
    let (err, asym, _) = fd_error(&DISTORTED, &u, el, &c);
    assert!(err < 1e-5 && asym < 1e-12, "elastic: {err:e}, {asym:e}");
}

/// Uniform sliding Δ over `xy`: every node of the upper ply gets t·A/4 (parallelograms), the lower
/// ply the opposite, the sum is t·A; energies are the point energies times A.
fn check_uniform(xy: &[[f64; 2]; 4], committed: CohesivePoint, delta: [f64; 2], name: &str) {
    let l = law();
    let d = [delta; 4];
    let u = element_dofs(xy, &d);
    let c = [committed; 4];
    let e = eval(xy, &u, InterfaceLaw::Cohesive(&l), &c);
    let area = shoelace(xy);
    let r = l.evaluate(&committed, [0.0, delta[0], delta[1]]);
    let t = [r.traction[1], r.traction[2]];
    let tmax = t[0].abs().max(t[1].abs()).max(1e-300);
    let parallelogram = {
        let (a, b, cc, dd) = (xy[0], xy[1], xy[2], xy[3]);
        ((a[0] + cc[0]) - (b[0] + dd[0])).abs() < 1e-14 && ((a[1] + cc[1]) - (b[1] + dd[1])).abs() < 1e-14
    };
    for (comp, &tc) in t.iter().enumerate() {
        let (mut up, mut lo) = (0.0, 0.0);
        for a in 0..4 {
            up += e.f[8 + 2 * a + comp];
            lo += e.f[2 * a + comp];
            if parallelogram {
                assert!(
                    (e.f[8 + 2 * a + comp] - tc * area / 4.0).abs() <= 1e-12 * tmax * area,
                    "{name}: node {a} comp {comp}: {} vs t·A/4 = {}",
                    e.f[8 + 2 * a + comp],
                    tc * area / 4.0
                );
            }
        }
        assert!(
            (up - tc * area).abs() <= 1e-12 * tmax * area,
            "{name}: Σ f_upper[{comp}] = {up} vs t·A = {}",
            tc * area
        );
        assert!(
            (up + lo).abs() <= 1e-12 * tmax * area,
            "{name}: the pair is self-equilibrated"
        );
    }
    let stored = l.stored_energy(&r.state, [0.0, delta[0], delta[1]]) * area;
    let dissipated = l.dissipated_energy(&r.state) * area;
    assert!(
        (e.stored - stored).abs() <= 1e-12 * stored.abs().max(0.5 * TAU * TAU / K * area),
        "{name}: stored {} vs {stored}",
        e.stored
    );
    assert!(
        (e.dissipated - dissipated).abs() <= 1e-12 * dissipated.abs().max(G2 * area),
        "{name}: dissipated {} vs {dissipated}",
        e.dissipated
    );
    for p in 0..4 {
        assert_eq!(e.trial[p].failed, r.state.failed, "{name}: point {p} failure flag");
        for i in 0..3 {
            let (a, b) = (e.trial[p].max_separation[i], r.state.max_separation[i]);
            assert!(
                (a - b).abs() <= 1e-12 * b.abs(),
                "{name}: point {p} δmax[{i}] {a} vs {b}"
            );
        }
    }
}

#[test]
fn uniform_sliding_integrates_to_point_traction_times_area() {
    let l = law();
    let (m2, m3) = (l.modes[1], l.modes[2]);
    let virgin = CohesivePoint::default();
    let soft = CohesivePoint {
        max_separation: [0.0, m2.delta1() + 0.05 * (m2.delta3() - m2.delta1()), m3.delta2()],
        failed: false,
        ..Default::default()
    };
    let failed = CohesivePoint {
        max_separation: [0.0, m2.delta3(), 0.0],
        failed: true,
        failure_energy: m2.toughness,
        ..Default::default()
    };
    let cases: [(&str, CohesivePoint, [f64; 2]); 5] = [
        ("rising", virgin, [0.6 * m2.delta1(), -0.3 * m3.delta1()]),
        ("peak", virgin, [m2.delta1(), 0.0]),
        (
            "softening",
            soft,
            [-(m2.delta1() + 0.1 * (m2.delta3() - m2.delta1())), 1.05 * m3.delta2()],
        ),
        (
            "secant unloading",
            soft,
            [0.5 * soft.max_separation[1], -0.4 * m3.delta2()],
        ),
        ("failed", failed, [2.0 * m2.delta3(), 0.1 * m3.delta1()]),
    ];
    let sheared = [[0.0, 0.0], [1.2, 0.0], [1.5, 0.8], [0.3, 0.8]];
    for (name, c, delta) in cases {
        check_uniform(&SQUARE, c, delta, &format!("unit square, {name}"));
        check_uniform(&sheared, c, delta, &format!("parallelogram, {name}"));
        check_uniform(&DISTORTED, c, delta, &format!("distorted quad, {name}"));
    }
    // The unit square at the peak carries exactly τ̂ · 1 mm² along x.
    let u = element_dofs(&SQUARE, &[[m2.delta1(), 0.0]; 4]);
    let e = eval(&SQUARE, &u, InterfaceLaw::Cohesive(&l), &[virgin; 4]);
    let fx: f64 = (0..4).map(|a| e.f[8 + 2 * a]).sum();
    assert!((fx - TAU).abs() < 1e-12 * TAU, "peak force {fx} N vs τ̂·A = {TAU} N");
}
