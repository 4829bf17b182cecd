//! Ramberg–Osgood single-element shear (DESIGN.md 3.4 and 7.7), at kernel level.
//!
//! Reference: the monotonic Ramberg–Osgood curve of E-glass/913 in-plane shear,
//!
//! ```text
//! γ12 = τ12/G12 + α (τ0/G12) (|τ12|/τ0)^n sgn τ12,   G12 = 4340 MPa, τ0 = 30 MPa, α = 0.01, n = 6.8,
//! ```
//!
//! tabulated in DESIGN.md 3.4 as γ = 0.0138, 0.0215, 0.0381, 0.0729 at τ = 50, 60, 70, 80 MPa.
//! One square bilinear ply element (`quad4_ply`, 2×2 Gauss, 0° ply, so the ply frame is the global
//! frame) is driven in pure in-plane shear by the nodal displacements u = (γ/2·y, γ/2·x) — a
//! homogeneous strain (εx, εy, γxy) = (0, 0, γ) that the bilinear element reproduces exactly — in
//! steps of γ, committing the trial state after each step as the load stepper does.
//!
//! Tolerances:
//! * τ at the four tabulated strains: 0.5 % (the tabulated strains have three digits);
//! * every converged point lies on the curve: |γ_RO(τ) − γ| ≤ 1e-10·γ (return map solved to 1e-14);
//! * the shear stress recovered from the nodal forces equals the Gauss-point stress to 1e-12;
//! * elastic unloading from τ = 70 MPa: secant slope = G12 to 1e-9, tangent matrix = elastic
//!   stiffness to 1e-12, plastic state frozen; reloading is elastic back to 70 MPa and then
//!   rejoins the monotonic curve (1e-10);
//! * the 8×8 element tangent equals central finite differences of the element force on the
//!   plastic branch (and on the elastic unloading branch) to 1e-5 relative to max |K|.

use afem::element::{quad4_ply, GAUSS_2X2};
use afem::material::{PlyLaw, PlyPoint};
use afem::plasticity::{RambergOsgood, ShearState};

const G12: f64 = 4340.0;
const T: f64 = 0.127; // ply thickness (mm)
const L: f64 = 1.0; // element side (mm)
const XY: [[f64; 2]; 4] = [[0.0, 0.0], [L, 0.0], [L, L], [0.0, L]];

fn ro() -> RambergOsgood {
    RambergOsgood {
        g12: G12,
        tau0: 30.0,
        alpha: 0.01,
        n: 6.8,
    }
}

fn law(angle_deg: f64) -> PlyLaw {
    PlyLaw {
        e1: 43900.0,
        e2: 15400.0,
        nu12: 0.3,
        g12: G12,
        angle: angle_deg.to_radians(),
        shear: Some(ro()),
        rupture_strain: None,
    }
}

/// γ on the monotonic curve at stress τ (written out here, independently of the library).
fn gamma_ro(tau: f64) -> f64 {
    let (tau0, alpha, n) = (30.0, 0.01, 6.8);
    tau / G12 + alpha * (tau0 / G12) * (tau.abs() / tau0).powf(n) * tau.signum()
}

/// Nodal displacements of pure shear γ: u = (γ/2·y, γ/2·x).
fn shear_u(xy: &[[f64; 2]; 4], gamma: f64) -> [f64; 8] {
    let mut u = [0.0; 8];
    for a in 0..4 {
        u[2 * a] = 0.5 * gamma * xy[a][1];
        u[2 * a + 1] = 0.5 * gamma * xy[a][0];
    }
    u
}

/// The element and its committed integration-point states.
struct Element {
    law: PlyLaw,
    committed: [PlyPoint; 4],
}

/// Result of one element evaluation.
struct Eval {
    k: afem::element::Matrix8,
    f: [f64; 8],
    trial: [PlyPoint; 4],
}

impl Element {
    fn new(law: PlyLaw) -> Self {
        Self {
            law,
            committed: [PlyPoint::default(); 4],
        }
    }

    fn eval(&self, u: &[f64; 8]) -> Eval {
        let mut e = Eval {
            k: afem::element::Matrix8::zeros(),
            f: [0.0; 8],
            trial: [PlyPoint::default(); 4],
        };
        quad4_ply(
            &XY,
            u,
            T,
            &self.law,
            &GAUSS_2X2,
            &self.committed,
            &mut e.trial,
            Some(&mut e.k),
            &mut e.f,
        );
        e
    }

    /// Evaluates at pure shear γ, commits, and returns (τ at the Gauss points, τ from the nodal
    /// forces, the evaluation).
    fn step(&mut self, gamma: f64) -> (f64, f64, Eval) {
        let e = self.eval(&shear_u(&XY, gamma));
        let tau = e.trial[0].stress[2];
        for p in &e.trial {
            // Homogeneous strain: every Gauss point carries the same state.
            assert!((p.stress[2] - tau).abs() <= 1e-12 * tau.abs().max(1.0));
            assert!(p.stress[0].abs() <= 1e-9 && p.stress[1].abs() <= 1e-9);
            assert!((p.strain[2] - gamma).abs() <= 1e-15);
        }
        // Node 2 at (L, L): f_x = ∫ dN2/dy τ t dA = τ t L / 2.
        let tau_force = e.f[4] / (0.5 * T * L);
        self.committed = e.trial;
        (tau, tau_force, e)
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn monotonic_shear_follows_the_ramberg_osgood_curve() {
    // Step sizes: coarse (Δγ = 0.001) and fine (Δγ = 0.0001); the tabulated strains are hit exactly.
    let checks = [(0.0138, 50.0), (0.0215, 60.0), (0.0381, 70.0), (0.0729, 80.0)];
    for (steps, dg) in [(80usize, 0.001), (800, 0.0001)] {
        let mut el = Element::new(law(0.0));
        let mut grid: Vec<f64> = (1..=steps).map(|i| i as f64 * dg).collect();
        grid.extend(checks.iter().map(|c| c.0));
        grid.sort_by(f64::total_cmp);
        grid.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let mut found = Vec::new();
        let mut prev_kappa = 0.0;
        for &g in &grid {
            let (tau, tau_f, _) = el.step(g);
            assert!(rel(tau_f, tau) < 1e-12, "force-recovered τ {tau_f} vs {tau}");
            let on_curve = gamma_ro(tau);
            assert!(
                (on_curve - g).abs() <= 1e-10 * g,
                "Δγ {dg}: γ {g}, τ {tau}, γ_RO(τ) {on_curve}"
            );
            // Monotonic loading: plastic strain grows and equals γ − τ/G.
            let s: ShearState = el.committed[0].shear;
            assert!(s.accumulated > prev_kappa);
            assert!((s.plastic_strain - (g - tau / G12)).abs() <= 1e-12);
            prev_kappa = s.accumulated;
            if let Some(&(gc, tref)) = checks.iter().find(|c| (c.0 - g).abs() < 1e-12) {
                found.push((gc, tref, tau));
            }
        }
        assert_eq!(found.len(), 4);
        for (gc, tref, tau) in &found {
            println!(
                "Δγ = {dg}: γ = {gc}: τ = {tau:.4} MPa (reference {tref}, error {:+.3} %)",
                100.0 * (tau - tref) / tref
            );
            assert!(rel(*tau, *tref) < 5e-3, "γ = {gc}: τ = {tau} vs {tref}");
        }
    }
}

#[test]
fn unloading_from_70_mpa_is_elastic_and_reloading_rejoins_the_curve() {
    let g70 = gamma_ro(70.0);
    let mut el = Element::new(law(0.0));
    let n = 50;
    for i in 1..=n {
        el.step(g70 * i as f64 / n as f64);
    }
    let top = el.committed[0];
    assert!(rel(top.stress[2], 70.0) < 1e-10, "τ = {}", top.stress[2]);
    let plastic = top.shear;
    assert!(rel(plastic.plastic_strain, g70 - 70.0 / G12) < 1e-10);
    let elastic_d = law(0.0).elastic_global();

    // Unload in steps of Δγ = −0.001 down to τ ≈ −20 MPa (still inside the elastic range ±70).
    let mut prev = (g70, top.stress[2]);
    let mut g = g70;
    let mut tau = top.stress[2];
    while tau > -20.0 {
        g -= 0.001;
        let (t, t_f, e) = el.step(g);
        tau = t;
        assert!(rel(t_f, t) < 1e-12 || t.abs() < 1e-9);
        let slope = (prev.1 - t) / (prev.0 - g);
        assert!(rel(slope, G12) < 1e-9, "unloading slope {slope}");
        assert_eq!(el.committed[0].shear, plastic, "plastic state changed");
        assert!((t - G12 * (g - plastic.plastic_strain)).abs() <= 1e-9);
        // Elastic tangent: K = ∫ Bᵀ D_el B t dA, compare with the point tangent via a fresh
        // elastic (linear-shear) law on the same displacements.
        let lin = PlyLaw {
            shear: None,
            ..law(0.0)
        };
        let el_lin = Element::new(lin);
        let e_lin = el_lin.eval(&shear_u(&XY, g));
        let kmax = e_lin.k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for (a, b) in e.k.iter().zip(&e_lin.k) {
            assert!((a - b).abs() <= 1e-12 * kmax, "unloading tangent {a} vs elastic {b}");
        }
        assert_eq!(elastic_d[8], G12);
        prev = (g, t);
    }
    println!(
        "unloaded elastically from τ = 70 to τ = {tau:.3} MPa at γ = {g:.5} (γp = {:.6})",
        plastic.plastic_strain
    );

    // Reload: elastic up to the previous maximum (τ = 70 at γ70) ...
    let mut steps = Vec::new();
    let mut gg = g;
    while gg + 0.001 < g70 {
        gg += 0.001;
        steps.push(gg);
    }
    steps.push(g70);
    for &gg in &steps {
        let (t, _, _) = el.step(gg);
        assert_eq!(el.committed[0].shear, plastic, "reloading below 70 MPa must be elastic");
        assert!((t - G12 * (gg - plastic.plastic_strain)).abs() <= 1e-9);
    }
    assert!(rel(el.committed[0].stress[2], 70.0) < 1e-10);
    // ... then plastic again, on the virgin monotonic curve, up to τ = 80 MPa.
    let g80 = gamma_ro(80.0);
    let mut gg = g70;
    let mut last = 0.0;
    while gg < g80 {
        gg = (gg + 0.001).min(g80);
        let (t, _, e) = el.step(gg);
        assert!(el.committed[0].shear.accumulated > plastic.accumulated);
        assert!(
            (gamma_ro(t) - gg).abs() <= 1e-10 * gg,
            "reloading off the curve: γ {gg}, τ {t}"
        );
        assert!(e.trial[0].shear.accumulated > 0.0);
        last = t;
    }
    assert!(rel(last, 80.0) < 1e-10, "τ at γ_RO(80) after reloading = {last}");
    println!("reloaded onto the curve: τ = {last:.6} MPa at γ = {g80:.6}");
}

/// Central finite differences of the element force against the 8×8 tangent at the trial state
/// `u` from the element's committed state.
fn check_tangent(el: &Element, u: &[f64; 8], what: &str) -> f64 {
    let e0 = el.eval(u);
    let kmax = e0.k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let h = 1e-7;
    let mut worst = 0.0f64;
    for j in 0..8 {
        let (mut up, mut um) = (*u, *u);
        up[j] += h;
        um[j] -= h;
        let (fp, fm) = (el.eval(&up).f, el.eval(&um).f);
        for i in 0..8 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            let err = (fd - e0.k[(i, j)]).abs() / kmax;
            worst = worst.max(err);
            assert!(
                err < 1e-5,
                "{what}: K[{i}][{j}] = {} vs FD {fd} (relative {err:.2e})",
                e0.k[(i, j)]
            );
        }
    }
    println!("{what}: max |K − K_FD| / max|K| = {worst:.2e}");
    worst
}

#[test]
fn element_tangent_matches_finite_differences() {
    // 0° ply: committed on the curve at γ = 0.03, trial step to γ = 0.036 plus a general
    // perturbation of all eight dofs (normal strains, rotation, a non-homogeneous mode).
    let mut el = Element::new(law(0.0));
    for i in 1..=30 {
        el.step(0.001 * i as f64);
    }
    let mut u = shear_u(&XY, 0.036);
    let pert = [0.0, 0.0, 4e-4, -1e-4, 7e-4, 2e-4, -3e-4, 5e-4];
    for (a, p) in u.iter_mut().zip(pert) {
        *a += p;
    }
    let trial = el.eval(&u);
    for p in &trial.trial {
        assert!(
            p.shear.accumulated > el.committed[0].shear.accumulated,
            "trial point is not on the plastic branch"
        );
    }
    check_tangent(&el, &u, "0° ply, plastic branch");
    // Reverse direction on the plastic branch (negative shear from the virgin state).
    let virgin = Element::new(law(0.0));
    check_tangent(&virgin, &shear_u(&XY, -0.03), "0° ply, negative plastic branch");
    // Elastic unloading branch: from the committed state at γ = 0.03 back to γ = 0.025.
    let uu = shear_u(&XY, 0.025);
    let e = el.eval(&uu);
    assert_eq!(e.trial[0].shear, el.committed[0].shear);
    check_tangent(&el, &uu, "0° ply, elastic unloading branch");
    // A 45° ply in the same element under tension: the plastic shear couples all components.
    let mut el45 = Element::new(law(45.0));
    let mut u45 = [0.0; 8];
    for a in 0..4 {
        u45[2 * a] = 0.02 * XY[a][0];
        u45[2 * a + 1] = -0.015 * XY[a][1];
    }
    el45.committed = el45.eval(&u45).trial;
    for a in 0..4 {
        u45[2 * a] = 0.024 * XY[a][0] + 1e-3 * XY[a][1];
        u45[2 * a + 1] = -0.018 * XY[a][1];
    }
    check_tangent(&el45, &u45, "45° ply, plastic branch");
}
