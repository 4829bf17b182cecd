//! The energy look-ahead (`solver.energy_lookahead`, off by default) changes when a Newton phase stops, not which
//! equilibrium it reaches: on the in-plane double cantilever of DESIGN.md 7.6
//! (`assets/verification/dcb_split.toml` at le = 0.1 mm, 120 × 19 elements), whose split grows
//! by augmentation under displacement control, the run that judges the energy criterion at the
//! iterate itself (the energy |δu_k·r_k| of the next correction, solved with the last factor)
//! and the run that judges it by the correction before (|δu_{k−1}·r_{k−1}|, the textbook
//! lagged form) end alike.
//!
//! ```text
//!   δ/2 ↑  ┌──────────────────────────────────────┐▒
//!          │          upper arm, h = 1 mm         │▒
//!          ╞═══notch═══╡~~split (augmentation)~~> │▒ clamped
//!          │          lower arm                   │▒
//!   δ/2 ↓  └──────────────────────────────────────┘▒
//! ```
//!
//! Reference: both runs satisfy the residual tolerance (1e-6 of the reaction) and the energy
//! tolerance (1e-10 of the first correction's energy) at every converged increment, so with
//! the same increments and the same cracks their loads agree to the convergence tolerance.
//! Asserted: the same number of increments and cut elements; the reaction at every δ within
//! 1e-6 relative (the residual tolerance); every converged increment's relative residual at or
//! below 1e-6 in both runs; the look-ahead acts (counted) and saves Newton iterations, each
//! look-ahead that accepts an iterate saving the one more iteration the lagged criterion takes
//! (measured at commit time: 776 against 837 iterations, 502 against 563 factorizations, 61
//! look-aheads, the reactions within 6.8e-14).

mod common;

use afem::components::CutElement;
use afem::resources::History;
use afem::run::{run_case, RunOptions, RunOutcome};

fn run(lookahead: bool) -> RunOutcome {
    let mut case = common::dcb_case_le01();
    case.solver.energy_lookahead = lookahead;
    let o = run_case(&case, &RunOptions::in_memory(1), |_| {}).unwrap();
    assert!(
        o.termination.is_success(),
        "look-ahead {lookahead}: {:?}",
        o.termination
    );
    o
}

#[test]
fn the_lookahead_reaches_the_same_equilibria_in_fewer_iterations() {
    let mut lagged = run(false);
    let mut ahead = run(true);
    let (sl, sa) = (&lagged.summary, &ahead.summary);
    println!(
        "lagged: {} iterations, {} factorizations, {} assemblies; look-ahead: {} iterations, {} factorizations, \
         {} assemblies, {} look-aheads",
        sl.newton_iterations,
        sl.numeric_factorizations,
        sl.assemblies,
        sa.newton_iterations,
        sa.numeric_factorizations,
        sa.assemblies,
        sa.energy_lookaheads
    );
    assert_eq!(sl.energy_lookaheads, 0);
    assert!(sa.energy_lookaheads > 0, "the look-ahead acts on the DCB");
    assert!(
        sa.newton_iterations < sl.newton_iterations,
        "{} against {} iterations",
        sa.newton_iterations,
        sl.newton_iterations
    );
    let cuts = |o: &mut RunOutcome| o.world.query::<&CutElement>().iter(&o.world).count();
    assert_eq!(cuts(&mut lagged), cuts(&mut ahead));
    let (hl, ha) = (lagged.world.resource::<History>(), ahead.world.resource::<History>());
    for r in hl.rows.iter().chain(&ha.rows) {
        assert!(
            r.relative_residual <= 1e-6,
            "δ {:.4} mm: relative residual {:e}",
            r.applied_displacement_mm,
            r.relative_residual
        );
    }
    let worst = common::assert_same_reactions(hl, ha, 1e-6);
    println!("largest relative difference of the reaction: {worst:.3e}");
}
