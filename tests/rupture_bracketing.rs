//! Under displacement control the peak before a fibre-rupture cascade is bracketed within the
//! smallest step, so that the strength does not depend on the load step.
//!
//! ```text
//!   σ │        ╭●  peak: the last increment before the rupture step (U_r − ΔU_min)
//!     │      ╱  ┆
//!     │    ╱    ┆╲ rupture step at U_r: the cascade across the ligament (held U, viscous)
//!     │  ╱      ┆  ╲___
//!     └─────────┴──────── U
//!   a displacement step whose damage round ruptures fibres is rejected and cut back
//! ```
//!
//! Reference: DESIGN.md 3.5 (the cascade of ruptures across the ligament is the ultimate
//! failure, so the strength is the load at which the first 0° element ruptures) and DESIGN.md 5
//! (automatic cut-back). Case: `assets/verification/dnt_short.toml` (every mechanism on, le =
//! 0.5 mm, the rupture step available: `viscosity` and `relaxation_steps` set) with
//! `path_following = "displacement"`, at two load steps, ΔU = 0.04 and 0.02 mm
//! (`load.increments` 25 and 50). Before this rule such a step ran its cascade at its full ΔU
//! and the strength was the last increment before it, up to a whole step short of the peak
//! (measured with the same two runs: 249.38 against 252.21 MPa, 1.1 % apart, every rupture in
//! an ordinary displacement increment, no rupture step).
//! Checks:
//! * exact: no ordinary displacement increment ruptures fibres (every rupture is booked in a
//!   rupture step or a relaxation step after it), and the rupture step's U is the peak
//!   increment's U plus ΔU_min (to 1e-12 mm): the rupture is bracketed within the smallest step;
//! * the two strengths agree within 0.5 % (measured 0.26 %: 251.55 against 252.21 MPa; what is
//!   left is the path, the viscous pseudo-time step ΔU/U_max and the load levels at which
//!   cracks were inserted differing between the two step sizes).

use afem::config::{CaseConfig, PathFollowing};
use afem::resources::Measures;
use afem::run::{run_case, RunOptions};

struct Run {
    rows: Vec<Measures>,
    du_min: f64,
    peak: f64,
    rupture_steps: usize,
}

fn run(increments: usize) -> Run {
    let p = afem::source_root().join("assets/verification/dnt_short.toml");
    let mut c = CaseConfig::load(&p).expect("case loads");
    c.solver.path_following = PathFollowing::Displacement;
    c.load.increments = increments;
    c.validate().expect("valid case");
    assert!(
        c.solver.rupture_step_available(),
        "the case configures the rupture step"
    );
    let du_min = c.load.max_displacement / increments as f64 * c.load.min_increment_fraction;
    let o = run_case(&c, &RunOptions::in_memory(2), |_| {}).expect("run");
    assert!(o.termination.is_success(), "{:?}", o.termination);
    let rows = o.world.resource::<afem::resources::History>().rows.clone();
    Run {
        rows,
        du_min,
        peak: o.summary.peak_nominal_stress_mpa,
        rupture_steps: o.summary.rupture_steps,
    }
}

#[test]
fn the_peak_is_bracketed_within_the_smallest_step_at_any_load_step() {
    let runs = [run(25), run(50)];
    for (r, inc) in runs.iter().zip([25, 50]) {
        assert!(r.rupture_steps >= 1, "{inc} increments: no rupture step");
        // The first increment with ruptures, and the one before it.
        let first = r
            .rows
            .iter()
            .position(|x| x.fibre_ruptures > 0)
            .expect("fibres rupture");
        let (before, at) = (&r.rows[first - 1], &r.rows[first]);
        // The history's U does not move in the steps at held U, and a rupture step is a
        // displacement of exactly ΔU_min: an ordinary step would have moved U by a whole
        // (possibly halved) step, at least 2 ΔU_min.
        let du = at.applied_displacement_mm - before.applied_displacement_mm;
        eprintln!(
            "{inc} increments: peak {:.3} MPa; first ruptures ({}) in increment {} at U = {:.6} mm, \
             {:.3e} mm after the increment before (ΔU_min {:.3e} mm); {} rupture steps",
            r.peak, at.fibre_ruptures, at.increment, at.applied_displacement_mm, du, r.du_min, r.rupture_steps
        );
        assert!(
            (du - r.du_min).abs() <= 1e-12,
            "{inc} increments: the first ruptures came {du} mm after the last intact increment, not in a \
             rupture step of ΔU_min = {} mm",
            r.du_min
        );
        // The strength is the increment just before the rupture step.
        let peak_row = r
            .rows
            .iter()
            .max_by(|a, b| a.nominal_stress_mpa.total_cmp(&b.nominal_stress_mpa))
            .unwrap();
        assert_eq!(
            peak_row.increment, before.increment,
            "{inc} increments: the peak is not the bracketed one"
        );
    }
    let (a, b) = (runs[0].peak, runs[1].peak);
    let diff = (a - b).abs() / b;
    eprintln!(
        "strength at ΔU = 0.04 mm {a:.3} MPa, at 0.02 mm {b:.3} MPa: {:.3} % apart",
        100.0 * diff
    );
    assert!(diff < 5e-3, "strengths {a} and {b} MPa differ by {:.2} %", 100.0 * diff);
}
