//! Chord steps in the secant phases (`solver.secant_factor_reuse`) change how an equilibrium is
//! found, not which one: on the in-plane double cantilever of DESIGN.md 7.6
//! (`assets/verification/dcb_split.toml` at le = 0.1 mm, 120 × 19 elements), whose split grows
//! by augmentation through secant phases, the run that factorizes the secant matrix every 4th
//! iteration and the one that factorizes it at every iteration end alike, under displacement
//! control and under dissipation control (the second test).
//!
//! ```text
//!   δ/2 ↑  ┌──────────────────────────────────────┐▒
//!          │          upper arm, h = 1 mm         │▒
//!          ╞═══notch═══╡~~split (augmentation)~~> │▒ clamped
//!          │          lower arm                   │▒
//!   δ/2 ↓  └──────────────────────────────────────┘▒
//! ```
//!
//! Reference: both runs satisfy the same Newton tolerances (relative residual 1e-6 of the
//! reaction) at every converged increment, so with the same increments and the same cracks
//! their loads agree to the convergence tolerance. Asserted: the same number of increments and
//! cut elements, the reaction at every δ within 1e-6 relative (the residual tolerance; measured
//! 2.4e-8 at commit time: 792 iterations and factorizations against 742 iterations, 500
//! factorizations and 242 chord steps); the chord run takes chord steps, and fewer numeric
//! factorizations per Newton iteration than the run without them (which takes none). The energy
//! not accounted for at the end is printed, not asserted (the DCB's known miss, see
//! `tests/dcb_split.rs`).

mod common;

use afem::components::CutElement;
use afem::config::CaseConfig;
use afem::resources::History;
use afem::run::{run_case, RunOptions, RunOutcome};

fn case(reuse: usize) -> CaseConfig {
    let mut case = common::dcb_case_le01();
    case.solver.secant_factor_reuse = reuse;
    case
}

fn run_config(c: &CaseConfig) -> RunOutcome {
    let o = run_case(c, &RunOptions::in_memory(1), |_| {}).unwrap();
    assert!(
        o.termination.is_success(),
        "reuse {}: {:?}",
        c.solver.secant_factor_reuse,
        o.termination
    );
    o
}

fn run(reuse: usize) -> RunOutcome {
    run_config(&case(reuse))
}

/// Prints the work of the two runs (factorize every iteration, and with chord steps).
fn print_work(s1: &afem::run::Summary, s4: &afem::run::Summary) {
    println!(
        "reuse 1: {} iterations, {} factorizations, {} chord steps; reuse 4: {} iterations, {} factorizations, {} chord steps",
        s1.newton_iterations,
        s1.numeric_factorizations,
        s1.chord_steps,
        s4.newton_iterations,
        s4.numeric_factorizations,
        s4.chord_steps
    );
}

fn cut_elements(o: &mut RunOutcome) -> usize {
    o.world.query::<&CutElement>().iter(&o.world).count()
}

#[test]
fn chord_steps_reach_the_same_equilibria() {
    let mut every = run(1);
    let mut chord = run(4);
    let (s1, s4) = (&every.summary, &chord.summary);
    print_work(s1, s4);
    assert_eq!(s1.chord_steps, 0);
    assert!(s4.chord_steps > 0, "the DCB's secant phases take chord steps");
    let per_it = |s: &afem::run::Summary| s.numeric_factorizations as f64 / s.newton_iterations as f64;
    assert!(per_it(s4) < per_it(s1), "{} against {}", per_it(s4), per_it(s1));
    assert_eq!(cut_elements(&mut every), cut_elements(&mut chord));
    let (h1, h4) = (every.world.resource::<History>(), chord.world.resource::<History>());
    let worst = common::assert_same_reactions(h1, h4, 1e-6);
    println!("largest relative difference of the reaction: {worst:.3e}");
    for h in [h1, h4] {
        let r = h.rows.last().unwrap();
        let balance = r.external_work_mj - r.stored_energy_mj - r.dissipated_energy_mj;
        println!(
            "energy not accounted for at the end: {:.3e} of the work",
            balance / r.external_work_mj
        );
    }
}

/// Under dissipation control (from δ = 0.2 mm, a fixed τ = 0.004 mJ per increment, no growth of
/// τ, so that both runs take the same increments) the secant phases' chord steps solve the
/// bordered system with the last factor and the border terms assembled with it. Asserted: the
/// same number of increments and cut elements, U, P and the dissipated energy at every increment
/// within 1e-5 relative (both runs meet the residual tolerance 1e-6 of the reaction and the
/// constraint; measured at most 1.1e-6), chord steps taken and fewer factorizations (measured:
/// 634 iterations, 538 factorizations, 126 chord steps against 655 iterations and 685
/// factorizations).
#[test]
fn bordered_chord_steps_reach_the_same_equilibria() {
    let run_dissipation = |reuse: usize| {
        let mut c = case(reuse);
        c.solver.path_following = afem::config::PathFollowing::Dissipation;
        c.solver.dissipation_from = Some(0.2);
        c.solver.dissipation_step = Some(0.004);
        c.solver.easy_iterations = 0;
        let o = run_config(&c);
        assert!(o.summary.path_following.dissipation_steps > 10, "reuse {reuse}");
        o
    };
    let mut every = run_dissipation(1);
    let mut chord = run_dissipation(4);
    let (s1, s4) = (&every.summary, &chord.summary);
    print_work(s1, s4);
    assert_eq!(s1.chord_steps, 0);
    assert!(s4.chord_steps > 0);
    assert!(s4.numeric_factorizations < s1.numeric_factorizations);
    assert_eq!(cut_elements(&mut every), cut_elements(&mut chord));
    let (h1, h4) = (every.world.resource::<History>(), chord.world.resource::<History>());
    assert_eq!(h1.rows.len(), h4.rows.len());
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-12);
    let mut worst: f64 = 0.0;
    for (a, b) in h1.rows.iter().zip(&h4.rows) {
        let d = rel(a.applied_displacement_mm, b.applied_displacement_mm)
            .max(rel(a.reaction_force_n, b.reaction_force_n))
            .max(rel(a.dissipated_energy_mj, b.dissipated_energy_mj));
        assert!(
            d <= 1e-5,
            "U {} / {} mm, P {} / {} N",
            a.applied_displacement_mm,
            b.applied_displacement_mm,
            a.reaction_force_n,
            b.reaction_force_n
        );
        worst = worst.max(d);
    }
    println!("largest relative difference of U, P, D: {worst:.3e}");
}
