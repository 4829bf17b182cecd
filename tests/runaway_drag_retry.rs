//! A Newton sequence that runs away is retried with the drag on failed cohesive points
//! (`systems::solve::newton_with_fallback`), and the fine DNT's displacement step that used to hand
//! the run to dissipation control converges.
//!
//! ```text
//!   dnt_fine (le = 0.1 mm), quarter model, first 12 displacement steps of 0.02 mm
//!
//!   y=10 ┌──────────────────────────────────────────────┐
//!        │\   90° ply: transverse cracks                 │
//!        │ >○ notch-flank chip: a 90° corner cut off by  │ → U = 0.24 mm
//!   y=5  │/   a failed crack, delaminated beneath        │
//!   y=0  └──────────────────────────────────────────────┘
//! ```
//!
//! Reference (measured with `afem run assets/dnt_fine.toml`, builds 2276dd3 to 713ed39, README
//! "Mesh: the fine case"): the step from U = 0.22 to 0.24 mm failed. Its consistent phase ended at
//! its limit, and its secant phase ran away along the rigid mode of that chip (ghost copies at
//! 3.5e6 mm; since 2276dd3 the phase ends when a dof passes the model's size, 50 mm: "a
//! displacement of 5.045e1 mm"). The stepper then switched to dissipation control for the rest of
//! the run. The drag ζ_f = η/Δt on failed points (the viscous term of the steps at held U) holds
//! such a fragment where the committed state had it.
//!
//! Checks (counts exact; the balance to DESIGN.md 5's 1 %):
//! * the run, stopped at U = 0.24 mm, commits all 12 displacement steps, and no attempt fails
//!   (`attempts.csv` has 12 rows, every one converged, under displacement control);
//! * at least one sequence ran away (`runaway_iterates` ≥ 1) and was retried (`drag_retries` ≥ 1,
//!   at most one retry per runaway);
//! * every committed increment closes the energy balance |W − U − D − R|/W ≤ 1 %, the drag's
//!   energy booked with the viscous energy, which is positive at the end.

use std::sync::atomic::Ordering;

use afem::config::CaseConfig;
use afem::pipeline::INTERRUPTED;
use afem::resources::History;
use afem::run::{run_case, RunOptions};

#[test]
fn the_fine_dnt_step_that_ran_away_converges_with_the_drag_retry() {
    let p = afem::source_root().join("assets/dnt_fine.toml");
    let c = CaseConfig::load(&p).expect("case loads");
    // U_max stays that of the case (it sets the pseudo-time Δt = ΔU/U_max of the viscous term):
    // the run is stopped after its 12th increment, as by Ctrl-C.
    let dir = std::env::temp_dir().join(format!("afem_drag_retry_{}", std::process::id()));
    let opts = RunOptions::in_folder(dir.clone(), 2);
    let o = run_case(&c, &opts, |w| {
        if w.resource::<History>().rows.len() >= 12 {
            INTERRUPTED.store(true, Ordering::SeqCst);
        }
    })
    .expect("run");
    INTERRUPTED.store(false, Ordering::SeqCst);
    let s = &o.summary;
    let rows = &o.world.resource::<History>().rows;
    assert_eq!(rows.len(), 12, "committed increments");
    let last = rows.last().expect("rows");
    assert!(
        (last.applied_displacement_mm - 0.24).abs() < 1e-12,
        "the run ends at U = {} mm",
        last.applied_displacement_mm
    );
    let attempts = std::fs::read_to_string(dir.join("attempts.csv")).expect("attempts.csv");
    let lines: Vec<&str> = attempts.lines().skip(1).collect();
    assert_eq!(lines.len(), 12, "attempts (a failed one would add a row):\n{attempts}");
    for l in &lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f[1], "displacement", "control of attempt {l}");
        assert_eq!(f[5], "true", "attempt {l} did not converge");
    }
    assert!(
        s.runaway_iterates >= 1,
        "no sequence ran away: the test no longer reaches the chip"
    );
    assert!(
        s.drag_retries >= 1 && s.drag_retries <= s.runaway_iterates,
        "drag retries {} for {} runaway phases",
        s.drag_retries,
        s.runaway_iterates
    );
    for r in rows {
        assert!(
            r.energy_balance_error <= 0.01,
            "increment {}: energy balance error {}",
            r.increment,
            r.energy_balance_error
        );
    }
    assert!(
        last.viscous_energy_mj > 0.0,
        "viscous energy {}",
        last.viscous_energy_mj
    );
    let _ = std::fs::remove_dir_all(&dir);
}
