//! Reference: DESIGN.md 7.4 — shear lag between a cut 90° ply (a, index 0) and a loaded 0° ply
//! (b, index 1) joined by an elastic interface of stiffness K (`assets/verification/shear_lag.toml`:
//! `loaded_plies = [1]`, `fix_uy_everywhere = true`, 5 mm long, one element across, le = 0.02 mm).
//!
//! With u_y suppressed the ply moduli along x are E_a = Q̄11(90°) = E2/(1 − ν12ν21) and
//! E_b = Q̄11(0°) = E1/(1 − ν12ν21). With s the distance from the loaded (cut) end, the exact
//! solution of the 1-D model on [0, L] with both plies held at x = 0 is
//!
//! ```text
//! λ² = K (1/(E_a t_a) + 1/(E_b t_b)),
//! N_a(s) = N_a∞ (1 − cosh(λ(L − s)) / cosh(λL))  ≈ N_a∞ (1 − e^(−λs))   (λL ≈ 31),
//! τ(s) = dN_a/ds = λ N_a∞ sinh(λ(L − s)) / cosh(λL),   τ_max = τ(0) ≈ λ N_a∞.
//! ```
//!
//! N_a∞ is the analytic uniform-strain share of the FE reaction force F (per unit width W):
//! N_a∞ = (F/W) E_a t_a / (E_a t_a + E_b t_b). F is the one global number the check borrows
//! from the FE solution (it fixes the far-field strain; the FE far field is then checked against
//! it too), so the decay shape, its length 1/λ and τ_max are all tested, not fitted.
//!
//! Tolerances (DESIGN.md 7.4 asks for 2 % on N_a and a few % on τ_max; the mesh does better, so
//! the checks are tighter to stay sensitive):
//! * N_a(s) = t_a σx(90°) element averages against the element average of the exact N_a(s),
//!   within 0.5 % of the local value for s ≥ 2 elements (the first two elements, where N_a is
//!   small and steep, within 0.5 % of N_a∞);
//! * the far field (s > 2 mm) within 1e-4 of N_a∞;
//! * τ_max from the end nodes' sliding, K·|u_a − u_b| at x = L, within 1 % of λ N_a∞, and the
//!   interface Gauss-point tractions within 1 % of τ_max from the exact τ(s) at their positions.
//!   The bilinear mesh resolves e^(−λs) with λ·le = 0.126; the Galerkin error is O((λ le)²/12)
//!   ≈ 0.13 % (measured ≈ 0.06 %) and largest at the cut end, where τ peaks — the tolerance is a
//!   few times that. (The largest Gauss-point traction is ≈ 2.6 % below λ N_a∞ simply because
//!   the nearest point sits at s = 0.211 le; it is compared with τ(s) there, not with τ(0).)

use afem::components::{ElementAverage, InterfaceElement, InterfacePoints, PlyElement};
use afem::config::{CaseConfig, GeometryConfig};
use afem::element::shape;
use afem::resources::{Dofs, History, MeshGeometry};
use afem::run::{run_case, RunOptions};

fn q11_1d(case: &CaseConfig, i: usize) -> f64 {
    // Q̄11 of a 0° or 90° ply: the 1-D (u_y = 0) modulus along x.
    let m = case.ply_material(i);
    let nu21 = m.nu12 * m.e2 / m.e1;
    let d = 1.0 - m.nu12 * nu21;
    let a = case.plies[i].angle_deg.rem_euclid(180.0);
    if a.abs() < 1e-12 {
        m.e1 / d
    } else if (a - 90.0).abs() < 1e-12 {
        m.e2 / d
    } else {
        panic!("0° or 90° plies only")
    }
}

#[test]
fn cut_ply_shear_lag() {
    let path = afem::source_root().join("assets/verification/shear_lag.toml");
    let case = CaseConfig::load(&path).unwrap();
    let (len, width) = match case.geometry {
        GeometryConfig::Strip { length, width } => (length, width),
        _ => panic!("strip expected"),
    };
    assert_eq!(case.boundary.loaded_plies.as_deref(), Some(&[1usize][..]));
    assert!(case.boundary.fix_uy_everywhere);
    assert!(!case.mechanisms.delamination);

    let opts = RunOptions::in_memory(1);
    let mut out = run_case(&case, &opts, |_| {}).expect("run");
    assert!(out.termination.is_success(), "{:?}", out.termination);

    let (ta, tb) = (case.plies[0].thickness, case.plies[1].thickness);
    let (ea, eb) = (q11_1d(&case, 0), q11_1d(&case, 1));
    let k = out.summary.model.interface_stiffness[0][0]; // sliding along x (mode II)
    let lam = (k * (1.0 / (ea * ta) + 1.0 / (eb * tb))).sqrt();
    let f = out.world.resource::<History>().rows.last().unwrap().reaction_force_n;
    let n_inf = f / width * ea * ta / (ea * ta + eb * tb);
    println!(
        "K = {k:.1} N/mm³, λ = {lam:.4} /mm (1/λ = {:.4} mm), F = {f:.5} N, N_a∞ = {n_inf:.5} N/mm",
        1.0 / lam
    );
    assert!(n_inf > 0.0);

    // Exact N_a averaged over s in [s1, s2].
    let n_exact_avg = |s1: f64, s2: f64| {
        let c = (lam * len).cosh();
        let int = ((lam * (len - s1)).sinh() - (lam * (len - s2)).sinh()) / lam;
        n_inf * (1.0 - int / ((s2 - s1) * c))
    };
    let tau_exact = |s: f64| lam * n_inf * (lam * (len - s)).sinh() / (lam * len).cosh();

    let mesh = out.world.resource::<MeshGeometry>().mesh.clone();
    let h = len / mesh.nx as f64;
    let (mut worst_near, mut worst_local, mut worst_far) = (0.0f64, 0.0f64, 0.0f64);
    let mut worst_at = 0.0;
    let mut n_checked = 0;
    let mut q = out.world.query::<(&PlyElement, &ElementAverage)>();
    for (el, avg) in q.iter(&out.world) {
        if el.ply_index != 0 {
            continue;
        }
        let xs = el.nodes.map(|n| mesh.nodes[n][0]);
        let x1 = xs.iter().cloned().fold(f64::INFINITY, f64::min);
        let x2 = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let (s1, s2) = (len - x2, len - x1);
        let n_fe = ta * avg.stress_global[0];
        let n_an = n_exact_avg(s1, s2);
        if s1 >= 2.0 * h - 1e-9 {
            let e = (n_fe - n_an).abs() / n_an;
            if e > worst_local {
                (worst_local, worst_at) = (e, 0.5 * (s1 + s2));
            }
            n_checked += 1;
        } else {
            worst_near = worst_near.max((n_fe - n_an).abs() / n_inf);
        }
        if s1 > 2.0 {
            worst_far = worst_far.max((n_fe - n_inf).abs() / n_inf);
        }
    }
    println!(
        "N_a(s): worst rel. error {worst_local:.3e} (at s = {worst_at:.3} mm) over {n_checked} \
         elements with s ≥ 2 le; first two elements {worst_near:.3e} of N_a∞; far field {worst_far:.2e}"
    );
    assert!(n_checked > 200);
    assert!(worst_local < 5e-3, "N_a(s) off by {worst_local:e} at s = {worst_at}");
    assert!(worst_near < 5e-3, "N_a near the cut off by {worst_near:e} of N_a∞");
    assert!(worst_far < 1e-4, "far field N_a off N_a∞ by {worst_far:e}");

    // τ_max from the sliding of the end nodes.
    let tau_max = lam * n_inf;
    let geo = out.world.resource::<MeshGeometry>().clone();
    let u = out.world.resource::<Dofs>().u.clone();
    let mut worst_end: f64 = 0.0;
    for &n in &geo.mesh.sets.x_max {
        let slide = u[geo.dof(0, n, 0)] - u[geo.dof(1, n, 0)];
        let tau = k * slide.abs();
        println!("end node {n}: τ = K|Δ| = {tau:.4} MPa, λ N_a∞ = {tau_max:.4} MPa");
        worst_end = worst_end.max((tau - tau_max).abs() / tau_max);
    }
    assert!(worst_end < 0.01, "τ_max off λ N_a∞ by {worst_end:e}");

    // Interface Gauss-point tractions against τ(s) at their positions.
    let mut worst_gp: f64 = 0.0;
    let mut gp_max: f64 = 0.0;
    let mut qi = out.world.query::<(&InterfaceElement, &InterfacePoints)>();
    for (ie, ip) in qi.iter(&out.world) {
        let xy = ie.nodes.map(|n| mesh.nodes[n]);
        for (g, o) in afem::element::GAUSS_2X2.iter().zip(ip.out.iter()) {
            let nsh = shape(g[0], g[1]);
            let x: f64 = (0..4).map(|a| nsh[a] * xy[a][0]).sum();
            let tau_fe = o.traction[0].abs();
            gp_max = gp_max.max(tau_fe);
            worst_gp = worst_gp.max((tau_fe - tau_exact(len - x)).abs() / tau_max);
        }
    }
    println!(
        "interface Gauss points: max τ = {gp_max:.4} MPa ({:.2} % below λN_a∞, the nearest point \
         sits at s = 0.211 le), worst |τ_fe − τ(s)| = {worst_gp:.3e} of τ_max",
        100.0 * (1.0 - gp_max / tau_max)
    );
    assert!(worst_gp < 0.01, "interface tractions off τ(s) by {worst_gp:e} of τ_max");
    assert!(gp_max < tau_max * 1.03 && gp_max > tau_max * 0.95);
}
