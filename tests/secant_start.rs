//! Where a secant phase starts (`solver.secant_start`, "start" by default) changes how a Newton
//! sequence whose consistent phase failed reaches equilibrium, not the model: on the short DNT
//! (`assets/verification/dnt_short.toml`, every mechanism on, le = 0.5 mm), whose first
//! equilibria after crack insertions often fail in their consistent phase while a front of
//! cohesive points fails one by one, the run whose secant phases start from the consistent
//! phase's best iterate and the run whose secant phases start again from the sequence's start
//! solve the same equations to the same tolerances.
//!
//! ```text
//!   quarter model, [90/0] half stack, U on x = 30 mm
//!
//!   y=10 ┌───────────────────────────────────────────┐
//!        │\   90° ply: transverse cracks              │
//!        │ > notch   ─── split (0° ply) ───→           │ → U
//!   y=5  │/  ligament: the 0° fibres rupture across it  │
//!   y=0  └───────────────────────────────────────────┘
//! ```
//!
//! Reference: DESIGN.md 5 (every converged increment meets the residual tolerance, here the
//! case's stall tolerance 1e-3 at the loosest, and the energy balance |W − U − D − R|/W holds to
//! 1 %). The equilibrium path is the same model's, so the two runs' stress–displacement curves
//! agree up to the peak within the spread of paths that differ at rounding level (measured on
//! the main job, four paths: 290.68–291.67 MPa, 0.34 %): asserted within 1 % of the peak at
//! every U of the rising part, and the peaks within 1 %. The option acts (counted secant
//! restarts, none in the default run) and saves Newton iterations, its purpose (measured at
//! commit time: 881 against 1 064 iterations, 907 against 931 factorizations, peaks 251.09 and
//! 251.56 MPa).

use afem::config::{CaseConfig, SecantStart};
use afem::resources::History;
use afem::run::{run_case, RunOptions, RunOutcome};

fn run(start: SecantStart) -> RunOutcome {
    let p = afem::source_root().join("assets/verification/dnt_short.toml");
    let mut case = CaseConfig::load(&p).expect("case loads");
    case.solver.secant_start = start;
    let o = run_case(&case, &RunOptions::in_memory(1), |_| {}).expect("runs");
    assert!(o.termination.is_success(), "{start:?}: {:?}", o.termination);
    o
}

/// (U, σ) of the rows up to the peak, U strictly increasing (the rising part of the curve).
fn rising(h: &History) -> Vec<(f64, f64)> {
    let ipk = (0..h.rows.len())
        .max_by(|&a, &b| h.rows[a].nominal_stress_mpa.total_cmp(&h.rows[b].nominal_stress_mpa))
        .unwrap();
    let mut out: Vec<(f64, f64)> = Vec::new();
    for r in &h.rows[..=ipk] {
        if out.last().is_none_or(|&(u, _)| r.applied_displacement_mm > u) {
            out.push((r.applied_displacement_mm, r.nominal_stress_mpa));
        }
    }
    out
}

fn interpolate(curve: &[(f64, f64)], u: f64) -> Option<f64> {
    let i = curve.windows(2).position(|w| w[0].0 <= u && u <= w[1].0)?;
    let ((u0, s0), (u1, s1)) = (curve[i], curve[i + 1]);
    Some(s0 + (s1 - s0) * (u - u0) / (u1 - u0))
}

#[test]
fn secant_phases_from_the_best_consistent_iterate_solve_the_same_path_in_fewer_iterations() {
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| run(SecantStart::Start));
        let b = s.spawn(|| run(SecantStart::Best));
        (a.join().unwrap(), b.join().unwrap())
    });
    let (ha, hb) = (a.world.resource::<History>(), b.world.resource::<History>());
    let (sa, sb) = (&a.summary, &b.summary);
    eprintln!(
        "start: {} iterations, {} factorizations, peak {:.3} MPa, {} increments; best: {} iterations, \
         {} factorizations, peak {:.3} MPa, {} increments, {} secant restarts",
        sa.newton_iterations,
        sa.numeric_factorizations,
        sa.peak_nominal_stress_mpa,
        ha.rows.len(),
        sb.newton_iterations,
        sb.numeric_factorizations,
        sb.peak_nominal_stress_mpa,
        hb.rows.len(),
        sb.secant_restarts
    );
    assert_eq!(
        sa.secant_restarts, 0,
        "the default starts every secant phase from the start"
    );
    assert!(sb.secant_restarts > 0, "the option acts on the short DNT");
    assert!(
        sb.newton_iterations < sa.newton_iterations,
        "{} against {} Newton iterations",
        sb.newton_iterations,
        sa.newton_iterations
    );
    let tol = a
        .world
        .resource::<afem::resources::Case>()
        .0
        .solver
        .stall_tolerance
        .unwrap_or(1e-6);
    for (name, h) in [("start", ha), ("best", hb)] {
        for r in &h.rows {
            assert!(
                r.relative_residual <= tol,
                "{name}: increment {} converged at a relative residual {:e} above {tol:e}",
                r.increment,
                r.relative_residual
            );
            assert!(
                r.energy_balance_error.abs() <= 0.01,
                "{name}: increment {} energy balance error {:.3} %",
                r.increment,
                100.0 * r.energy_balance_error
            );
        }
    }
    let (pa, pb) = (sa.peak_nominal_stress_mpa, sb.peak_nominal_stress_mpa);
    assert!((pb - pa).abs() <= 0.01 * pa, "peaks {pb} against {pa} MPa");
    let (ca, cb) = (rising(ha), rising(hb));
    let mut compared = 0;
    for &(u, s) in &cb {
        if let Some(sr) = interpolate(&ca, u) {
            assert!(
                (s - sr).abs() <= 0.01 * pa,
                "at U = {u} mm: {s} MPa against {sr} MPa on the default path"
            );
            compared += 1;
        }
    }
    assert!(compared >= 10, "only {compared} points of the rising curves compared");
}
