//! Fibre rupture under dissipation control, case `assets/verification/notched_rupture.toml`.
//!
//! ```text
//!   quarter model, 0° ply (fibres along x), linear elastic, fibre rupture on
//!
//!   y=2 ┌──────────────────────────────┐ ← symmetry (u_y = 0 on y = 0 is the other edge)
//!       │\                             │
//!   y=1 │ > notch 1 mm, 60°            │ → U on x = 6
//!       │/ ligament 1 mm               │
//!   y=0 └──────────────────────────────┘
//!      x=0 (notch plane, u_x = 0)
//! ```
//!
//! References and tolerances:
//! * DESIGN.md 5: on an elastic branch dissipation control has no dissipation to control and
//!   each increment is a displacement step (`solve_equilibrium`), so before the rupture the run
//!   under `path_following = "dissipation"` from U = 0 reproduces the displacement-controlled run:
//!   same U, nominal stress to 1e-9 relative, and σ/U constant (linear elasticity) to 1e-9.
//! * DESIGN.md 3.5: fibre rupture is brittle (the element's fibre modulus drops at once), so the
//!   rupture cascade cannot dissipate a prescribed τ per step: after the first rupture the
//!   increment is re-equilibrated at fixed U, as under displacement control. Asserted: in the
//!   rupture increment U does not fall (before this rule the constraint picked the elastic
//!   unloading root and U fell to 2e-11 mm with one rupture), several elements rupture over more
//!   than one damage round, the load falls below the stop fraction (`Termination::LoadDrop`), and
//!   the ruptured set and the post-drop stress equal the displacement-controlled run's (1e-9).
//! * Energy conservation: at fixed U no work is done in the damage rounds, so the rupture release
//!   booked is the drop of stored energy and |W − U − D|/W ≤ 1e-9 in every increment.
//! * `a_cascade_that_cannot_settle_ends_as_unstable_rupture`: with `solver.max_damage_rounds = 2`
//!   (the cascade needs 5 rounds) every attempt that reaches the rupture strain fails with
//!   ruptures pending, at any step size. The run must end as `Termination::UnstableRupture` (an
//!   ultimate failure), not as a generic non-convergence, just below the rupture displacement
//!   U_r = εf / max(ε11)/U (linear elasticity, from the first increment): U_end < U_r ≤ U_end +
//!   ΔU_min under displacement control, U_r − U_end ≤ 1 % of U_r under dissipation control, with
//!   no rupture committed.

use std::path::PathBuf;

use afem::components::{ElementAverage, FibreRupture};
use afem::config::{CaseConfig, PathFollowing};
use afem::pipeline::Termination;
use afem::resources::{Equilibrium, History, Measures};
use afem::run::{run_case, RunOptions};

fn case() -> CaseConfig {
    let path = afem::source_root().join("assets/verification/notched_rupture.toml");
    CaseConfig::load(&PathBuf::from(path)).expect("case loads")
}

/// Per committed increment: the history row, the damage rounds, the ruptured flags.
struct Inc {
    row: Measures,
    rounds: usize,
    ruptured: Vec<bool>,
}

fn run(case: &CaseConfig) -> (Vec<Inc>, Termination) {
    let mut incs = Vec::new();
    let out = run_case(case, &RunOptions::in_memory(1), |world| {
        let mut q = world.try_query::<&FibreRupture>().expect("FibreRupture components");
        let ruptured = q.iter(world).map(|f| f.ruptured).collect();
        incs.push(Inc {
            row: world.resource::<History>().rows.last().unwrap().clone(),
            rounds: world.resource::<Equilibrium>().rounds,
            ruptured,
        });
    })
    .expect("run");
    (incs, out.termination)
}

#[test]
fn the_rupture_cascade_runs_at_fixed_u_and_the_load_drops() {
    let arc_case = case();
    assert_eq!(arc_case.solver.path_following, PathFollowing::Dissipation);
    let mut disp_case = arc_case.clone();
    disp_case.solver.path_following = PathFollowing::Displacement;
    disp_case.solver.dissipation_from = None;

    let (arc, t_arc) = run(&arc_case);
    let (disp, t_disp) = run(&disp_case);
    for (name, incs) in [("dissipation", &arc), ("displacement", &disp)] {
        println!("{name} control:");
        for i in incs.iter() {
            println!(
                "  U = {:.6} mm  σ = {:9.3} MPa  ruptures {:2}  rounds {:2}  balance {:.2e}",
                i.row.applied_displacement_mm,
                i.row.nominal_stress_mpa,
                i.row.fibre_ruptures,
                i.rounds,
                i.row.energy_balance_error
            );
        }
    }
    assert_eq!(
        t_arc,
        Termination::LoadDrop,
        "dissipation control ends by the load drop"
    );
    assert_eq!(
        t_disp,
        Termination::LoadDrop,
        "displacement control ends by the load drop"
    );
    assert_eq!(arc.len(), disp.len(), "same number of increments");

    let kr = arc
        .iter()
        .position(|i| i.row.fibre_ruptures > 0)
        .expect("fibres rupture");
    assert_eq!(kr + 1, arc.len(), "the run ends in the rupture increment");
    assert!(kr >= 2, "elastic increments before the rupture");

    // Elastic branch: identical to displacement control and linear.
    let modulus = arc[0].row.nominal_stress_mpa / arc[0].row.applied_displacement_mm;
    for (a, d) in arc[..kr].iter().zip(&disp[..kr]) {
        let (ra, rd) = (&a.row, &d.row);
        assert_eq!(
            ra.applied_displacement_mm, rd.applied_displacement_mm,
            "same displacement steps"
        );
        assert!(
            (ra.nominal_stress_mpa - rd.nominal_stress_mpa).abs() <= 1e-9 * rd.nominal_stress_mpa,
            "σ {} vs {} under displacement control",
            ra.nominal_stress_mpa,
            rd.nominal_stress_mpa
        );
        let m = ra.nominal_stress_mpa / ra.applied_displacement_mm;
        assert!(
            (m - modulus).abs() <= 1e-9 * modulus,
            "σ/U {m} vs {modulus}: not linear"
        );
        assert_eq!(ra.fibre_ruptures, 0);
    }

    // The rupture increment: U held, a cascade over several rounds, the load drops.
    let (before, at) = (&arc[kr - 1].row, &arc[kr]);
    assert!(
        at.row.applied_displacement_mm >= before.applied_displacement_mm,
        "U fell from {} to {} mm in the rupture increment: the unloading root",
        before.applied_displacement_mm,
        at.row.applied_displacement_mm
    );
    assert!(
        at.row.fibre_ruptures > 1,
        "a cascade, not one element: {}",
        at.row.fibre_ruptures
    );
    assert!(at.rounds > 2, "the cascade spans damage rounds: {}", at.rounds);
    let peak = arc.iter().map(|i| i.row.nominal_stress_mpa).fold(0.0, f64::max);
    assert!(
        at.row.nominal_stress_mpa < arc_case.load.stop_load_fraction * peak,
        "σ after the rupture {} MPa, peak {peak} MPa",
        at.row.nominal_stress_mpa
    );
    let d_at = &disp[kr];
    assert_eq!(
        at.ruptured, d_at.ruptured,
        "same ruptured elements as under displacement control"
    );
    assert!(
        (at.row.nominal_stress_mpa - d_at.row.nominal_stress_mpa).abs() <= 1e-9 * peak,
        "post-drop σ {} vs {} under displacement control",
        at.row.nominal_stress_mpa,
        d_at.row.nominal_stress_mpa
    );
    assert!(at.row.rupture_energy_mj > 0.0, "the rupture release is booked");

    // Energy conservation in every increment.
    for i in &arc {
        assert!(
            i.row.energy_balance_error.abs() <= 1e-9,
            "energy balance {} at U = {}",
            i.row.energy_balance_error,
            i.row.applied_displacement_mm
        );
    }
}

/// The largest element fibre strain ε11 of the committed state.
fn max_eps11(world: &bevy_ecs::world::World) -> f64 {
    let mut q = world.try_query::<&ElementAverage>().expect("ElementAverage components");
    q.iter(world).map(|a| a.strain_local[0]).fold(f64::MIN, f64::max)
}

#[test]
fn a_cascade_that_cannot_settle_ends_as_unstable_rupture() {
    const EF: f64 = 0.035;
    let mut arc_case = case();
    arc_case.solver.max_damage_rounds = 2;
    let mut disp_case = arc_case.clone();
    disp_case.solver.path_following = PathFollowing::Displacement;
    disp_case.solver.dissipation_from = None;
    let du_min =
        disp_case.load.max_displacement / disp_case.load.increments as f64 * disp_case.load.min_increment_fraction;
    for (name, c) in [("displacement", &disp_case), ("dissipation", &arc_case)] {
        let mut first: Option<(f64, f64)> = None;
        let mut committed_ruptures = 0;
        let out = run_case(c, &RunOptions::in_memory(1), |world| {
            let row = world.resource::<History>().rows.last().unwrap().clone();
            first.get_or_insert((row.applied_displacement_mm, max_eps11(world)));
            committed_ruptures = committed_ruptures.max(row.fibre_ruptures);
        })
        .expect("run");
        let (u1, e1) = first.expect("increments");
        let u_r = EF * u1 / e1;
        println!("{name} control: {:?}; U_r = {u_r:.9} mm", out.termination);
        let Termination::UnstableRupture { at_mm, ruptures, .. } = out.termination else {
            panic!(
                "{name} control ended {:?}, expected an unstable rupture",
                out.termination
            );
        };
        assert!(ruptures > 0, "the failed attempt ruptured fibres");
        assert_eq!(committed_ruptures, 0, "no rupture is committed");
        assert!(at_mm < u_r, "{name}: ended at U = {at_mm} mm, past U_r = {u_r} mm");
        if name == "displacement" {
            assert!(
                u_r <= at_mm + du_min * (1.0 + 1e-9),
                "ended at U = {at_mm} mm, more than ΔU_min = {du_min} mm below U_r = {u_r} mm"
            );
        } else {
            assert!(u_r - at_mm <= 0.01 * u_r, "ended at U = {at_mm} mm, U_r = {u_r} mm");
        }
        assert!(out.summary.completed, "an unstable rupture is an ultimate failure");
    }
}
