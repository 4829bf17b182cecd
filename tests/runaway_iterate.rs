//! A runaway Newton iterate ends its phase as diverged (`afem::systems::solve::runaway_displacement`).
//!
//! Reference: the model's own size. A small-strain model of a specimen whose load end moves U ≤ U_max
//! (here 0.02 mm on a 20 mm strip, about 1 mm on the DNT) has no equilibrium with a dof farther from its
//! start than the model's largest extent (DESIGN 4: the DNT quarter is L/2 × W/2 = 50 × 10 mm; a strip
//! is modelled whole), so an iterate there ends the Newton phase before its solve (measured on the
//! fine DNT: nodes at 80–121 mm, ghost copies at 3.5e6 mm, and every factorization, LU included,
//! failed that solve's residual check). Checks (exact): the limit is max(length, width) of the model,
//! 20 mm for the cross-ply strip and 50 mm for the DNT quarter; an iterate with every |u| at most the
//! limit is not flagged, one dof beyond it (either sign) is, with its |u| reported; and the strip run
//! to U_max converges with no phase ended that way, its largest |u| being the end displacement U_max
//! (to 1e-12 relative: the strip's displacements are U x/L along x, and the Poisson contraction is
//! smaller).

use afem::config::CaseConfig;
use afem::resources::Dofs;
use afem::run::{run_case, RunOptions};
use afem::systems::solve::runaway_displacement;

fn case(name: &str) -> CaseConfig {
    CaseConfig::load(&afem::source_root().join(name)).expect("case loads")
}

/// Flags for an iterate with every dof at `inside`·limit and one at `outside`·limit.
fn probe(case: &CaseConfig, expected_limit: f64) {
    let (mut world, _) = afem::model::build_world(case, 1).expect("model builds");
    assert_eq!(runaway_displacement(&world), None, "the start state is flagged");
    let n = world.resource::<Dofs>().u.len();
    let k = n / 2;
    {
        let mut d = world.resource_mut::<Dofs>();
        d.u.iter_mut()
            .enumerate()
            .for_each(|(i, u)| *u = if i % 2 == 0 { 1.0 } else { -1.0 } * expected_limit);
    }
    assert_eq!(runaway_displacement(&world), None, "an iterate at the limit is flagged");
    for sign in [1.0, -1.0] {
        world.resource_mut::<Dofs>().u[k] = sign * 1.000001 * expected_limit;
        let (umax, limit) = runaway_displacement(&world).expect("an iterate beyond the limit is not flagged");
        assert_eq!(limit, expected_limit, "limit");
        assert_eq!(umax, 1.000001 * expected_limit, "reported |u|");
    }
}

#[test]
fn the_limit_is_the_model_size() {
    probe(&case("assets/cross_ply_strip.toml"), 20.0);
    probe(&case("assets/dnt_baseline.toml"), 50.0);
}

#[test]
fn a_converging_run_is_never_flagged() {
    let c = case("assets/cross_ply_strip.toml");
    let out = run_case(&c, &RunOptions::in_memory(1), |_| {}).expect("runs");
    assert!(
        out.summary.completed,
        "the strip run completes: {}",
        out.summary.termination
    );
    assert_eq!(
        out.summary.runaway_iterates, 0,
        "a phase of a converging run was ended as runaway"
    );
    let umax = out
        .world
        .resource::<Dofs>()
        .u
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let u_end = c.load.max_displacement;
    assert!(
        ((umax - u_end) / u_end).abs() < 1e-12,
        "largest |u| {umax} mm against the end displacement {u_end} mm"
    );
}
