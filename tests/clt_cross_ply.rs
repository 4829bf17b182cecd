//! Reference: DESIGN.md 7.2 — classical lamination theory (CLT) for the unnotched [90/0] half stack
//! of E-glass/913, and the free-edge shear-lag solution of this model's kinematics (plies as
//! membranes joined by an interface of shear stiffness K, DESIGN.md 2 and 2.2).
//!
//! * (a) A 20 mm wide strip: the free-edge zones (≈ 1/λ = 0.16 mm) are negligible, so the strip
//!   modulus must equal the CLT value Ex = 29 870 MPa within 0.1 % (and the 20 mm shear-lag
//!   prediction within 0.05 %).
//! * (b) The shipped 2 mm strip `assets/cross_ply_strip.toml`: the state is uniform along x and
//!   the plies' Poisson mismatch relaxes through the interface near the free edges y = 0, W.
//!   With ply a (90°) and ply b (0°), imposed εx, y-membrane forces N_ya = −N_yb = N(y) and
//!   interface shear K (v_a − v_b):
//!
//!   ```text
//!   N'' − λ² N = −K εx Δν,   c = 1/(t_a Q22a) + 1/(t_b Q22b),   λ² = K c,
//!   Δν = Q12a/Q22a − Q12b/Q22b                    (global-frame plane-stress Q of each ply)
//!   N(y) = N∞ (1 − cosh(λ(y − W/2)) / cosh(λW/2)),   N∞ = εx Δν / c,
//!   E_strip = [Σ t_k (Q11 − Q12²/Q22)_k + (Δν²/c)(1 − tanh(λW/2)/(λW/2))] / Σ t.
//!   ```
//!
//!   The FE modulus must match E_strip within 0.05 %, and 29 870 MPa within 0.15 %: the 2 mm
//!   strip's free edges lower it by ≈ 0.1 % (DESIGN.md 7.2). The FE y-membrane force of the 90°
//!   ply must follow N(y) (element averages of the analytic profile) within 0.5 % of |N∞| at
//!   least 1 mm from the ends (Galerkin error with λ·le = 0.31 is ≈ (λ le)²/12 ≈ 0.8 % of the
//!   local gradient scale; measured 0.15 %). The same check up to the ends is an ignored test
//!   that documents a library defect (the corner u_y fix pins the interface sliding).
//! * (c) Ply stresses away from the edges and ends (centroids within 0.5 mm of the centre line,
//!   2 mm from the ends): σx(0°) = 1.493 σ and σx(90°) = 0.507 σ within 0.5 %, σ the nominal stress.
//!
//! All reference numbers are computed here from the material card values (E1, E2, ν12, G12, t)
//! and the interface stiffness the model reports; nothing is taken from the FE solution except
//! the quantities being checked.

use std::path::PathBuf;

use afem::components::{ElementAverage, PlyElement};
use afem::config::{CaseConfig, GeometryConfig};
use afem::resources::{History, MeshGeometry};
use afem::run::{run_case, RunOptions, RunOutcome};

/// DESIGN.md 2.1 / 7.2: CLT modulus of the [90/0]s laminate (MPa).
const EX_CLT_DESIGN: f64 = 29_870.0;

fn asset(rel: &str) -> PathBuf {
    afem::source_root().join("assets").join(rel)
}

fn run(case: &CaseConfig) -> RunOutcome {
    let opts = RunOptions::in_memory(1);
    let out = run_case(case, &opts, |_| {}).expect("run_case failed");
    assert!(
        out.termination.is_success(),
        "run did not complete: {:?}",
        out.termination
    );
    out
}

/// Global-frame plane-stress stiffness (Q11, Q22, Q12) of a 0° or 90° ply, computed by hand.
fn ply_q(case: &CaseConfig, i: usize) -> (f64, f64, f64) {
    let m = case.ply_material(i);
    let nu21 = m.nu12 * m.e2 / m.e1;
    let d = 1.0 - m.nu12 * nu21;
    let (q11, q22, q12) = (m.e1 / d, m.e2 / d, m.nu12 * m.e2 / d);
    let a = case.plies[i].angle_deg.rem_euclid(180.0);
    if a.abs() < 1e-12 {
        (q11, q22, q12)
    } else if (a - 90.0).abs() < 1e-12 {
        (q22, q11, q12)
    } else {
        panic!("this test handles 0° and 90° plies only, got {a}°");
    }
}

/// The two-ply laminate: thicknesses and global Q's of ply a (index 0) and ply b (index 1).
struct TwoPly {
    t: [f64; 2],
    q: [(f64, f64, f64); 2],
}

impl TwoPly {
    fn of(case: &CaseConfig) -> Self {
        assert_eq!(case.plies.len(), 2);
        Self {
            t: [case.plies[0].thickness, case.plies[1].thickness],
            q: [ply_q(case, 0), ply_q(case, 1)],
        }
    }
    fn total_t(&self) -> f64 {
        self.t[0] + self.t[1]
    }
    /// CLT modulus (A11 − A12²/A22)/Σt.
    fn clt_modulus(&self) -> f64 {
        let a11 = self.t[0] * self.q[0].0 + self.t[1] * self.q[1].0;
        let a22 = self.t[0] * self.q[0].1 + self.t[1] * self.q[1].1;
        let a12 = self.t[0] * self.q[0].2 + self.t[1] * self.q[1].2;
        (a11 - a12 * a12 / a22) / self.total_t()
    }
    /// c = 1/(t_a Q22a) + 1/(t_b Q22b).
    fn c(&self) -> f64 {
        1.0 / (self.t[0] * self.q[0].1) + 1.0 / (self.t[1] * self.q[1].1)
    }
    /// Δν = Q12a/Q22a − Q12b/Q22b.
    fn dnu(&self) -> f64 {
        self.q[0].2 / self.q[0].1 - self.q[1].2 / self.q[1].1
    }
    fn lambda(&self, k: f64) -> f64 {
        (k * self.c()).sqrt()
    }
    /// Shear-lag strip modulus of a strip of width w (free edges at y = 0 and y = w).
    fn strip_modulus(&self, k: f64, w: f64) -> f64 {
        let uncoupled: f64 = (0..2)
            .map(|i| {
                let (q11, q22, q12) = self.q[i];
                self.t[i] * (q11 - q12 * q12 / q22)
            })
            .sum();
        let x = self.lambda(k) * w / 2.0;
        let dnu = self.dnu();
        (uncoupled + dnu * dnu / self.c() * (1.0 - x.tanh() / x)) / self.total_t()
    }
    /// Element average over [y1, y2] of the 90° ply's y-membrane force N(y) (N/mm).
    fn n_avg(&self, k: f64, w: f64, eps: f64, y1: f64, y2: f64) -> f64 {
        let lam = self.lambda(k);
        let n_inf = eps * self.dnu() / self.c();
        let int_cosh = ((lam * (y2 - w / 2.0)).sinh() - (lam * (y1 - w / 2.0)).sinh()) / lam;
        n_inf * (1.0 - int_cosh / ((y2 - y1) * (lam * w / 2.0).cosh()))
    }
    /// CLT ply stress ratios σx(ply)/σ far from the edges.
    fn clt_stress_ratios(&self) -> [f64; 2] {
        let a22 = self.t[0] * self.q[0].1 + self.t[1] * self.q[1].1;
        let a12 = self.t[0] * self.q[0].2 + self.t[1] * self.q[1].2;
        let eps_y = -a12 / a22; // per unit εx
        let ex = self.clt_modulus();
        [0, 1].map(|i| (self.q[i].0 + self.q[i].2 * eps_y) / ex)
    }
}

fn y_interface_stiffness(out: &RunOutcome) -> f64 {
    // Free-edge relaxation slides the plies along y: the y (mode III) stiffness.
    out.summary.model.interface_stiffness[0][1]
}

fn strip_dims(case: &CaseConfig) -> (f64, f64) {
    match case.geometry {
        GeometryConfig::Strip { length, width } => (length, width),
        _ => panic!("expected a strip"),
    }
}

#[test]
fn reference_numbers_are_the_design_values() {
    // Guards the hand-computed references against the DESIGN.md numbers.
    let case = CaseConfig::load(&asset("cross_ply_strip.toml")).unwrap();
    let lam = TwoPly::of(&case);
    let ex = lam.clt_modulus();
    assert!((ex - EX_CLT_DESIGN).abs() / EX_CLT_DESIGN < 1e-3, "CLT Ex = {ex}");
    let r = lam.clt_stress_ratios();
    assert!((r[0] - 0.507).abs() < 0.5e-3, "90° ratio {}", r[0]);
    assert!((r[1] - 1.493).abs() < 0.5e-3, "0° ratio {}", r[1]);
    // 1/λ ≈ 0.16 mm with the DESIGN.md 2.2 stiffness (≈ 5.9e4 N/mm³).
    let inv_lambda = 1.0 / lam.lambda(5.9e4);
    assert!((inv_lambda - 0.16).abs() < 0.01, "1/λ = {inv_lambda}");
}

#[test]
fn wide_strip_modulus_is_clt() {
    let mut case = CaseConfig::load(&asset("cross_ply_strip.toml")).unwrap();
    // 20 mm wide: the state is uniform along x, so 4 elements along x suffice; 0.05 mm across.
    case.geometry = GeometryConfig::Strip {
        length: 20.0,
        width: 20.0,
    };
    case.mesh.nx = Some(4);
    case.mesh.ny = Some(400);
    case.validate().unwrap();
    let out = run(&case);
    let e_fe = out.summary.initial_modulus_mpa;
    let lam = TwoPly::of(&case);
    let k = y_interface_stiffness(&out);
    let e_sl = lam.strip_modulus(k, 20.0);
    println!(
        "20 mm strip: FE {e_fe:.3} MPa, shear lag {e_sl:.3}, CLT {:.3}, design {EX_CLT_DESIGN}",
        lam.clt_modulus()
    );
    let err = (e_fe - EX_CLT_DESIGN).abs() / EX_CLT_DESIGN;
    assert!(err < 1e-3, "E = {e_fe} vs CLT {EX_CLT_DESIGN}: {err:e}");
    let err_sl = (e_fe - e_sl).abs() / e_sl;
    assert!(err_sl < 5e-4, "E = {e_fe} vs shear lag {e_sl}: {err_sl:e}");
}

#[test]
fn narrow_strip_modulus_matches_free_edge_shear_lag() {
    let case = CaseConfig::load(&asset("cross_ply_strip.toml")).unwrap();
    let mut out = run(&case);
    let (_, w) = strip_dims(&case);
    let lam = TwoPly::of(&case);
    let k = y_interface_stiffness(&out);
    let e_fe = out.summary.initial_modulus_mpa;
    let e_sl = lam.strip_modulus(k, w);
    let err_sl = (e_fe - e_sl).abs() / e_sl;
    let err_design = (e_fe - EX_CLT_DESIGN).abs() / EX_CLT_DESIGN;
    println!(
        "2 mm strip: FE {e_fe:.3} MPa, shear lag {e_sl:.3} (rel. err {err_sl:.2e}), \
         vs 29870: {:+.4} %, K = {k:.1}, 1/λ = {:.4} mm",
        100.0 * (e_fe - EX_CLT_DESIGN) / EX_CLT_DESIGN,
        1.0 / lam.lambda(k)
    );
    assert!(err_sl < 5e-4, "E = {e_fe} vs shear lag {e_sl}: {err_sl:e}");
    // The 2 mm strip's free edges lower the modulus by ≈ 0.1 % below CLT (DESIGN.md 7.2).
    assert!(err_design < 1.5e-3, "E = {e_fe} vs {EX_CLT_DESIGN}: {err_design:e}");
    assert!(e_fe < lam.clt_modulus(), "free edges must soften the strip");

    // The free-edge profile of the 90° ply's y-membrane force N(y) = t_a σy(90°), away from the
    // ends (see `free_edge_profile_up_to_the_ends` for the x = 0 end).
    let (l, _) = strip_dims(&case);
    let (worst, at) = free_edge_profile_error(&case, &mut out, 1.0, l - 1.0);
    assert!(worst < 5e-3, "N(y) profile off by {worst:e} of N∞ at {at:?}");
}

/// Largest |N_fe − N| / |N∞| over the 90° ply's elements with centroid x in [x0, x1], and where.
fn free_edge_profile_error(case: &CaseConfig, out: &mut RunOutcome, x0: f64, x1: f64) -> (f64, [f64; 2]) {
    let (l, w) = strip_dims(case);
    let lam = TwoPly::of(case);
    let k = y_interface_stiffness(out);
    let eps = out
        .world
        .resource::<History>()
        .rows
        .last()
        .unwrap()
        .applied_displacement_mm
        / l;
    let n_inf = eps * lam.dnu() / lam.c();
    let mesh = out.world.resource::<MeshGeometry>().mesh.clone();
    let (mut worst, mut at, mut count) = (0.0f64, [0.0; 2], 0usize);
    let mut q = out.world.query::<(&PlyElement, &ElementAverage)>();
    for (el, avg) in q.iter(&out.world) {
        let c = mesh.centroid(el.quad);
        if el.ply_index != 0 || c[0] < x0 || c[0] > x1 {
            continue;
        }
        let ys = el.nodes.map(|n| mesh.nodes[n][1]);
        let y1 = ys.iter().cloned().fold(f64::INFINITY, f64::min);
        let y2 = ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let n_fe = lam.t[0] * avg.stress_global[1];
        let n_an = lam.n_avg(k, w, eps, y1, y2);
        let e = (n_fe - n_an).abs() / n_inf.abs();
        if e > worst {
            (worst, at) = (e, c);
        }
        count += 1;
    }
    println!(
        "free-edge N(y), x in [{x0}, {x1}]: N∞ = {n_inf:.5} N/mm, worst |N_fe − N|/|N∞| = \
         {worst:.3e} at {at:?} over {count} elements"
    );
    assert!(count > 0);
    (worst, at)
}

/// The same profile check over the whole strip, ends included. Fails at present: the strip's
/// rigid-body fix pins u_y at the corner node (0, 0) in *every* ply (src/model.rs, strip branch
/// of the boundary conditions), which also forbids the plies' relative y-sliding there — a real
/// deformation mode, largest exactly at a free edge — and puts a spurious point load on the
/// interface: the corner element's N is −0.265 N/mm instead of −0.041 N/mm (≈ 77 % of N∞).
#[test]
fn free_edge_profile_up_to_the_ends() {
    let case = CaseConfig::load(&asset("cross_ply_strip.toml")).unwrap();
    let mut out = run(&case);
    let (l, _) = strip_dims(&case);
    let (worst, at) = free_edge_profile_error(&case, &mut out, 0.0, l);
    assert!(worst < 0.02, "N(y) profile off by {worst:e} of N∞ at {at:?}");
}

#[test]
fn ply_stresses_away_from_edges() {
    let case = CaseConfig::load(&asset("cross_ply_strip.toml")).unwrap();
    let mut out = run(&case);
    let (l, w) = strip_dims(&case);
    let sigma = out.world.resource::<History>().rows.last().unwrap().nominal_stress_mpa;
    assert!(sigma > 0.0);
    let mesh = out.world.resource::<MeshGeometry>().mesh.clone();
    let targets = [0.507, 1.493]; // ply 0 = 90°, ply 1 = 0°
    let mut n = [0usize; 2];
    let mut worst = [0.0f64; 2];
    let mut q = out.world.query::<(&PlyElement, &ElementAverage)>();
    for (el, avg) in q.iter(&out.world) {
        let c = mesh.centroid(el.quad);
        if (c[1] - w / 2.0).abs() > 0.5 || c[0] < 2.0 || c[0] > l - 2.0 {
            continue;
        }
        let p = el.ply_index;
        let ratio = avg.stress_global[0] / sigma;
        worst[p] = worst[p].max((ratio - targets[p]).abs() / targets[p]);
        n[p] += 1;
    }
    println!(
        "σ = {sigma:.4} MPa; worst rel. deviation of σx/σ: 90° {:.3e} ({} el.), 0° {:.3e} ({} el.)",
        worst[0], n[0], worst[1], n[1]
    );
    assert!(n[0] > 100 && n[1] > 100, "too few elements selected: {n:?}");
    assert!(worst[0] < 5e-3, "σx(90°)/σ off 0.507 by {:e}", worst[0]);
    assert!(worst[1] < 5e-3, "σx(0°)/σ off 1.493 by {:e}", worst[1]);
}
