//! One A-FEM transverse crack through a single 90° ply strip in tension: strength, toughness and
//! the energy ledger (DESIGN.md 3.1–3.3, 5; case `assets/verification/crack_energy_strip.toml`,
//! 0.4 × 0.5 mm, 4 × 2 elements, u_y = 0 on y = 0, no delamination/plasticity/rupture).
//!
//! Reference (exact for this model): the stress is uniform, σ = E2 ε (E2 = 15 400 MPa), so
//! * the crack starts when the strip stress reaches σ̂n = 120 MPa (quadratic criterion with τ = 0);
//!   bracketed between the last uncracked increment σ_{k−1} and the elastic stress of the
//!   insertion increment σ_{k−1}·U_k/U_{k−1}: bracket ∋ σ̂n, width ≤ 1 %, mid-point within 1 %;
//!   the CrackLog's f gives σ̂n·√f = that elastic stress (1e-6);
//! * the crack runs along the fibres (y) across the whole width through the centroid of its
//!   column (x = 0.25 mm; 1e-9 mm) and its segments add up to the width (1e-12);
//! * post-peak (stable because L < L_c = E(δ3 − δ1)/σ̂n = 0.533 mm, derivation in the case file)
//!   the load falls linearly with slope dσ/dU = −1/((δ3 − δ1)/σ̂n − L/E) (0.5 %), and once the load
//!   is ≤ 0.5 % of the peak the crack energy `crack_energy_mj` = GIc · W · t (2 %);
//! * energy balance |W − U − D|/W ≤ 1 % on every increment. The one visible contribution is the
//!   elastic energy released when the crack (initial stiffness K) is inserted at fixed U:
//!   a relative drop E/(K L) = 3.85e-3, asserted within 10 % at the insertion increment.
//!
//! A strip longer than L_c snaps back: `snap_back_threshold` checks that 0.5 mm (0.94 L_c) still
//! softens while 0.56 mm (1.05 L_c) and 2 mm stop cleanly with NoConvergence at the peak
//! (DESIGN.md 5: no path following yet).
//!
//! Two tests guard library bugs found here and since fixed: `crack_next_to_clamped_end` (ghost
//! dofs used to inherit the Dirichlet condition of their physical node, which locked a crack in an
//! element whose far side touches a loaded or fixed end; now only where the crack crosses the
//! constrained edge) and `full_separation_ends_with_load_drop` (Newton could not converge once the
//! reaction was zero; the residual's reference force now has a floor of 0.1 × the largest
//! converged reaction).

use afem::components::{CohesiveSegment, CrackInstance, CrackKind};
use afem::config::{CaseConfig, GeometryConfig};
use afem::pipeline::Termination;
use afem::resources::{History, Measures};
use afem::run::{run_case, RunOptions};
use afem::systems::crack::CrackLog;

const SN: f64 = 120.0;
const GIC: f64 = 0.25;

fn base() -> CaseConfig {
    let p = afem::source_root().join("assets/verification/crack_energy_strip.toml");
    CaseConfig::load(&p).expect("case")
}

fn dims(c: &CaseConfig) -> (f64, f64) {
    match c.geometry {
        GeometryConfig::Strip { length, width } => (length, width),
        _ => panic!("strip"),
    }
}

struct Run {
    rows: Vec<Measures>,
    termination: Termination,
    world: bevy_ecs::world::World,
    secs: f64,
}

fn run(c: &CaseConfig) -> Run {
    let t0 = std::time::Instant::now();
    let out = run_case(c, &RunOptions::in_memory(1), |_| {}).expect("run");
    Run {
        rows: out.world.resource::<History>().rows.clone(),
        termination: out.termination,
        world: out.world,
        secs: t0.elapsed().as_secs_f64(),
    }
}

/// (k, σ_{k−1}, elastic σ at U_k): the first increment with a crack and the bracket.
fn first_crack(rows: &[Measures]) -> (usize, f64, f64) {
    let k = rows.iter().position(|r| r.cracks > 0).expect("a crack forms");
    assert!(k > 0);
    let (a, b) = (&rows[k - 1], &rows[k]);
    (
        k,
        a.nominal_stress_mpa,
        a.nominal_stress_mpa * b.applied_displacement_mm / a.applied_displacement_mm,
    )
}

#[test]
fn single_crack_strength_and_toughness() {
    let c = base();
    let (len, width) = dims(&c);
    let t = c.plies[0].thickness;
    let m = c.ply_material(0);
    let coh = m.cohesive.expect("cohesive");
    assert_eq!((coh.sigma_n, coh.g_ic), (SN, GIC));
    let (e, k) = (m.e2, c.cracking.stiffness);
    let (d1, d3) = (SN / k, 2.0 * GIC / SN);
    let l_c = e * (d3 - d1) / SN;
    assert!(len < l_c, "stable softening needs L < L_c = {l_c}");
    let r = run(&c);
    assert_eq!(r.termination, Termination::LoadDrop, "{:?}", r.termination);
    let rows = &r.rows;

    // Strength.
    let (kf, s_lo, s_hi) = first_crack(rows);
    let du0 = c.load.max_displacement / c.load.increments as f64;
    let step = rows[kf].applied_displacement_mm - rows[kf - 1].applied_displacement_mm;
    assert!(
        (step - du0).abs() <= 1e-12,
        "insertion increment not cut back: {step} vs {du0}"
    );
    let mid = 0.5 * (s_lo + s_hi);
    eprintln!(
        "first crack at increment {}: σ ∈ [{s_lo:.3}, {s_hi:.3}] MPa, mid {mid:.3} ({:+.3} % of σ̂n)",
        rows[kf].increment,
        100.0 * (mid / SN - 1.0)
    );
    assert!(s_lo < SN && SN <= s_hi);
    assert!((s_hi - s_lo) / SN <= 0.01);
    assert!((mid - SN).abs() <= 0.01 * SN);
    let log = r.world.get_resource::<CrackLog>().expect("crack log").clone();
    assert_eq!(
        log.insertions.len(),
        2,
        "one crack across the two rows: {:?}",
        log.insertions
    );
    for &(inc, ply, _, _, f) in &log.insertions {
        assert_eq!((inc, ply), (rows[kf].increment, 0));
        assert!(
            (SN * f.sqrt() / s_hi - 1.0).abs() <= 1e-6,
            "σ̂n√f = {} vs {s_hi}",
            SN * f.sqrt()
        );
    }
    // Geometry of the crack.
    let mut w = r.world;
    let cracks: Vec<CrackInstance> = w.query::<&CrackInstance>().iter(&w).cloned().collect();
    assert_eq!(cracks.len(), 1);
    assert_eq!(cracks[0].kind, CrackKind::Transverse);
    assert_eq!(cracks[0].quads.len(), 2);
    assert!(
        cracks[0].tips.iter().all(|t| t.neighbour.is_none()),
        "both tips on the free edges"
    );
    let segs: Vec<CohesiveSegment> = w.query::<&CohesiveSegment>().iter(&w).cloned().collect();
    let mut total = 0.0;
    for s in &segs {
        assert!(
            (s.a[0] - 0.25).abs() <= 1e-9 && (s.b[0] - 0.25).abs() <= 1e-9,
            "{:?} {:?}",
            s.a,
            s.b
        );
        total += ((s.b[0] - s.a[0]).powi(2) + (s.b[1] - s.a[1]).powi(2)).sqrt();
    }
    assert!((total - width).abs() <= 1e-12 * width);

    // Energy ledger at the insertion: elastic release E/(K L).
    let release = e / (k * len);
    let err_ins = rows[kf].energy_balance_error;
    eprintln!("energy balance at insertion {err_ins:.4e} (E/(K L) = {release:.4e})");
    assert!((err_ins / release - 1.0).abs() <= 0.1);
    let worst = rows.iter().map(|r| r.energy_balance_error).fold(0.0, f64::max);
    assert!(worst <= 0.01, "energy balance {worst:e}");

    // Softening slope (two rows well inside the softening branch).
    let peak = rows.iter().map(|r| r.nominal_stress_mpa).fold(0.0, f64::max);
    let soft: Vec<&Measures> = rows[kf..]
        .iter()
        .filter(|r| r.nominal_stress_mpa < 0.9 * peak && r.nominal_stress_mpa > 0.2 * peak)
        .collect();
    assert!(
        soft.len() >= 10,
        "the softening branch is followed: {} rows",
        soft.len()
    );
    let (p, q) = (soft[0], soft[soft.len() - 1]);
    let slope = (q.nominal_stress_mpa - p.nominal_stress_mpa) / (q.applied_displacement_mm - p.applied_displacement_mm);
    let slope_exact = -1.0 / ((d3 - d1) / SN - len / e);
    eprintln!("softening slope {slope:.5e} MPa/mm (exact {slope_exact:.5e})");
    assert!((slope / slope_exact - 1.0).abs() <= 0.005);

    // Toughness.
    let last = rows.last().unwrap();
    let expect = GIC * width * t;
    eprintln!(
        "end: U = {:.5e} mm, σ = {:.4} MPa ({:.3} % of peak {peak:.3}), crack energy {:.6e} mJ vs GIc·W·t = {expect:.6e} ({:+.3} %), W = {:.6e}, balance {:.3e}; worst balance {worst:.3e}; {} increments in {:.2} s",
        last.applied_displacement_mm,
        last.nominal_stress_mpa,
        100.0 * last.nominal_stress_mpa / peak,
        last.crack_energy_mj,
        100.0 * (last.crack_energy_mj / expect - 1.0),
        last.external_work_mj,
        last.energy_balance_error,
        rows.len(),
        r.secs
    );
    assert!(peak <= 1.01 * SN, "peak {peak}");
    assert!(last.nominal_stress_mpa <= 0.005 * peak);
    assert!((last.crack_energy_mj / expect - 1.0).abs() <= 0.02);
    // Nothing else dissipates.
    assert!(last.plastic_energy_mj == 0.0 && last.delamination_energy_mj == 0.0);
    assert!((last.dissipated_energy_mj - last.crack_energy_mj).abs() <= 1e-12);
}

/// The stability limit L_c = E(δ3 − δ1)/σ̂n = 0.533 mm (case file) is sharp: a 0.5 mm strip
/// (0.94 L_c) follows the softening branch down to < 5 % of the peak; 0.56 mm (1.05 L_c) and
/// 2 mm snap back — no equilibrium past the peak at a larger U — and the run must stop cleanly
/// (NoConvergence, DESIGN.md 5: no path following yet) with the crack inserted, the last converged
/// load at the peak (1 %) and no crack energy dissipated (< 1 % of GIc·W·t).
#[test]
fn snap_back_threshold() {
    let base_case = base();
    let m = base_case.ply_material(0);
    let l_c = m.e2 * (2.0 * GIC / SN - SN / base_case.cracking.stiffness) / SN;
    for (len, nx, stable) in [(0.5, 5, true), (0.56, 6, false), (2.0, 8, false)] {
        let mut c = base();
        c.geometry = GeometryConfig::Strip {
            length: len,
            width: 0.5,
        };
        c.mesh.nx = Some(nx);
        c.cracking.single_crack_at = Some([if len > 1.0 { 1.1 } else { 0.25 }, 0.1]);
        c.load.max_displacement = 0.015 * len;
        c.load.increments = (1000.0 * len) as usize;
        let r = run(&c);
        let rows = &r.rows;
        let kf = rows.iter().position(|r| r.cracks > 0).expect("a crack forms");
        let log = r.world.get_resource::<CrackLog>().expect("crack log");
        let f = log.insertions[0].4;
        let peak = rows.iter().map(|r| r.nominal_stress_mpa).fold(0.0, f64::max);
        let min_after = rows[kf..]
            .iter()
            .map(|r| r.nominal_stress_mpa)
            .fold(f64::INFINITY, f64::min);
        let last = rows.last().unwrap();
        eprintln!(
            "L = {len} mm (L/L_c = {:.3}): crack inserted in increment {} at σ̂n√f = {:.3} MPa; peak {peak:.3}, lowest load after it {min_after:.3} MPa; last σ = {:.3} at U = {:.5e} mm, crack energy {:.3e} mJ; {:?}; {:.2} s",
            len / l_c,
            rows[kf].increment,
            SN * f.sqrt(),
            last.nominal_stress_mpa,
            last.applied_displacement_mm,
            last.crack_energy_mj,
            r.termination,
            r.secs
        );
        assert!((f.sqrt() - 1.0).abs() <= 0.01, "inserted at σ̂n");
        assert_eq!(len < l_c, stable);
        if stable {
            assert!(min_after <= 0.05 * peak, "softening followed");
        } else {
            assert!(
                matches!(r.termination, Termination::NoConvergence(_)),
                "{:?}",
                r.termination
            );
            assert!(last.cracks == 1);
            assert!(
                (last.nominal_stress_mpa / SN - 1.0).abs() <= 0.01,
                "stopped at the peak"
            );
            assert!(
                last.crack_energy_mj <= 0.01 * GIC * 0.5 * c.plies[0].thickness,
                "no softening followed"
            );
        }
    }
}

/// Regression (bug found by this file, fixed in 7397f53, systems/crack.rs `finalize`): a crack
/// in the element next to the clamped end x = 0 (centroid x = 0.05 mm) or next to the loaded end
/// (x = 0.35 mm) behaves like the interior one — peak ≤ 1.01 σ̂n, load below 0.5 % of the peak
/// before U = δ3 + 2e-4 mm, crack energy GIc·W·t (2 %). Before the fix every ghost dof inherited
/// its physical node's Dirichlet condition: the ghosts of the x = 0 nodes, which carry the field of
/// the sub-domain on the far side of the crack (it does not touch x = 0), were clamped to
/// u_x = 0, so the crack could not open — the strip kept loading to σ = 205.7 MPa = 171 % of σ̂n
/// at U_max = 6e-3 mm with 15.6 % of GIc·W·t dissipated; next to the loaded end the ghosts got
/// u_x = U (same lock, 15.5 %) and the reported stress missed their reactions.
#[test]
fn crack_next_to_clamped_or_loaded_end() {
    for x in [0.05, 0.35] {
        let mut c = base();
        c.cracking.single_crack_at = Some([x, 0.1]);
        let r = run(&c);
        let rows = &r.rows;
        let peak = rows.iter().map(|r| r.nominal_stress_mpa).fold(0.0, f64::max);
        let t = c.plies[0].thickness;
        let d3 = 2.0 * GIC / SN;
        let open = rows
            .iter()
            .find(|r| r.cracks > 0 && r.nominal_stress_mpa <= 0.005 * peak)
            .map(|r| (r.applied_displacement_mm, r.crack_energy_mj));
        eprintln!(
            "crack at x = {x}: peak {peak:.3} MPa, open at (U, crack energy) = {open:?}, {:?}",
            r.termination
        );
        let segs: Vec<CohesiveSegment> = {
            let mut w = r.world;
            let v = w.query::<&CohesiveSegment>().iter(&w).cloned().collect();
            v
        };
        assert!(segs.iter().all(|s| (s.a[0] - x).abs() <= 1e-9), "crack at x = {x}");
        assert!(peak <= 1.01 * SN, "peak {peak} MPa: the crack cannot open");
        let (u, ec) = open.expect("the load falls to ~0");
        assert!(u <= d3 + 2e-4);
        assert!((ec / (GIC * 0.5 * t) - 1.0).abs() <= 0.02);
    }
}

/// Regression (bug found by this file, fixed in 7397f53 by a floor on the residual's reference
/// force): once every crack point has failed the reaction is zero and the run must end with
/// Termination::LoadDrop (stop_load_fraction = 1e-6), crack energy GIc·W·t (1e-3). Before the fix
/// systems/solve.rs measured `rel = ‖r‖ / max(F_ref, 1e-12)` with F_ref the current reaction: at
/// full separation F_ref ≈ 1e-16 N and the round-off residual ≈ 3.6e-17 N gave rel ≈ 3.6e-5 >
/// 1e-6, so the broken state never converged (NoConvergence; last converged σ = 0.035 MPa).
#[test]
fn full_separation_ends_with_load_drop() {
    let mut c = base();
    c.load.stop_load_fraction = 1e-6;
    let r = run(&c);
    eprintln!(
        "{:?}, last σ = {:.4e}",
        r.termination,
        r.rows.last().unwrap().nominal_stress_mpa
    );
    assert_eq!(r.termination, Termination::LoadDrop);
    let last = r.rows.last().unwrap();
    let expect = GIC * 0.5 * c.plies[0].thickness;
    assert!((last.crack_energy_mj / expect - 1.0).abs() <= 1e-3);
}
