//! A rejected equilibrium attempt leaves no trace (DESIGN.md 5: "automatic cut-back of the increment on
//! non-convergence"; `pipeline::run_load_steps`: "the attempt leaves no trace: trial states are rebuilt
//! from the committed ones").
//!
//! Reference: the same model driven through the same *accepted* load levels, without the rejected
//! attempts. Case: the cut-ply delamination strip of `assets/verification/cut_ply_delamination.toml`
//! shortened to 5 mm (h = 0.025 mm), loaded to U = 0.16 mm, so that the interface softens, fails and the
//! delamination grows about 3 mm (the shorter strip keeps the elastic energy small enough for plain
//! displacement control to pass the completion of the cohesive zone with small steps).
//!
//! 1. `first_step_cut_back_equals_the_direct_half_step`: run A has one increment (ΔU = 0.16 mm) and a tight
//!    Newton limit, so that the first attempt fails and is halved — detected by A's first committed
//!    U = 0.08 mm; run B has two increments (ΔU = 0.08 mm), so its first attempt is A's second one. Both
//!    runs use `easy_iterations = 0` (no step growth) and the same smallest step, so after A's extra
//!    rejected attempt they take the same decisions: every history row, every committed displacement,
//!    every interface and ply integration-point state must agree.
//! 2. `rejected_attempts_mid_run_leave_no_trace`: run A replays B's accepted load levels through the
//!    `Increment` schedule exactly as `run_load_steps` does (including its
//!    `pipeline::rollback_attempt` after a rejection), but before every accepted level it makes an
//!    attempt far ahead (ΔU = 0.06 mm, `max_iterations = 1`) that must be rejected, including from
//!    states with a softening zone and a delamination. The rejected attempts are checked to have
//!    produced trial states that differ from the committed ones (failed points, other displacements),
//!    so a leak would show.
//!
//! Intra-ply cracking is off here: inserted cracks are deliberately kept after a rejected attempt
//! (systems/crack.rs), so with it on a rejected attempt can leave a trace.
//!
//! Tolerance: 1e-12 relative (to the largest magnitude of each compared quantity) for displacements,
//! reactions, energies, stresses, strains and maximum separations; exact equality for failure flags,
//! iteration counts and the termination. (The implementation is deterministic, so the agreement is in
//! fact bitwise; the count of bitwise-equal quantities is printed.)

use afem::components::{InterfacePoints, PlyIntegration};
use afem::config::{CaseConfig, GeometryConfig};
use afem::pipeline::{Increment, Termination};
use afem::resources::{Case, Dofs, Equilibrium, History, LoadState, Measures};
use afem::run::{run_case, RunOptions};
use bevy_ecs::world::World;

const LENGTH: f64 = 5.0;
const NX: usize = 200;
const U_MAX: f64 = 0.16;

fn base_case() -> CaseConfig {
    let path = afem::source_root().join("assets/verification/cut_ply_delamination.toml");
    let mut case = CaseConfig::load(&path).expect("case loads");
    case.geometry = GeometryConfig::Strip {
        length: LENGTH,
        width: 1.0,
    };
    case.mesh.nx = Some(NX);
    case.mesh.ny = Some(1);
    case.load.max_displacement = U_MAX;
    case.load.max_increment_factor = 1.0;
    case.solver.easy_iterations = 0;
    // Plain displacement control: the cut-backs under test are of displacement steps.
    case.solver.path_following = afem::config::PathFollowing::Displacement;
    case.validate().expect("valid case");
    case
}

/// Committed state after one accepted increment.
#[derive(Clone, Debug)]
struct Snapshot {
    row: Measures,
    u: Vec<f64>,
    /// Per interface point: max separations (modes I, II, III).
    separations: Vec<f64>,
    failed: Vec<bool>,
    /// Per ply point: global stress and strain.
    ply: Vec<f64>,
    ruptured: Vec<bool>,
}

fn snapshot(world: &World) -> Snapshot {
    let row = world
        .resource::<History>()
        .rows
        .last()
        .expect("a committed row")
        .clone();
    let dofs = world.resource::<Dofs>();
    assert_eq!(dofs.u, dofs.u_committed, "after commit u = u_committed");
    let mut separations = Vec::new();
    let mut failed = Vec::new();
    let mut q = world
        .try_query::<&InterfacePoints>()
        .expect("interface points registered");
    for ip in q.iter(world) {
        for p in ip.committed.iter() {
            separations.extend_from_slice(&p.max_separation);
            failed.push(p.failed);
        }
    }
    let mut ply = Vec::new();
    let mut ruptured = Vec::new();
    let mut q = world
        .try_query::<&PlyIntegration>()
        .expect("ply integration registered");
    for ip in q.iter(world) {
        for p in ip.committed.iter() {
            ply.extend_from_slice(&p.stress);
            ply.extend_from_slice(&p.strain);
            ruptured.push(p.ruptured);
        }
    }
    Snapshot {
        row,
        u: dofs.u_committed.clone(),
        separations,
        failed,
        ply,
        ruptured,
    }
}

/// Largest difference relative to the largest magnitude; counts bitwise-equal entries.
fn rel_diff(a: &[f64], b: &[f64], bitwise: &mut (usize, usize)) -> f64 {
    assert_eq!(a.len(), b.len(), "compared vectors differ in length");
    let scale = a.iter().chain(b).fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        bitwise.1 += 1;
        if x.to_bits() == y.to_bits() {
            bitwise.0 += 1;
        }
        worst = worst.max((x - y).abs() / scale);
    }
    worst
}

fn row_values(m: &Measures) -> Vec<f64> {
    vec![
        m.applied_displacement_mm,
        m.reaction_force_n,
        m.nominal_stress_mpa,
        m.delaminated_area_mm2,
        m.process_zone_area_mm2,
        m.delamination_energy_mj,
        m.dissipated_energy_mj,
        m.external_work_mj,
        m.stored_energy_mj,
        m.energy_balance_error,
        m.gauge_displacement_mm,
    ]
}

/// Compares two sequences of snapshots; returns the largest relative difference.
fn compare(a: &[Snapshot], b: &[Snapshot]) -> f64 {
    assert_eq!(a.len(), b.len(), "the runs committed different numbers of increments");
    let mut worst = 0.0f64;
    let mut bitwise = (0, 0);
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let inc = k + 1;
        assert_eq!(x.row.increment, y.row.increment, "increment numbering");
        assert_eq!(
            x.row.newton_iterations, y.row.newton_iterations,
            "increment {inc}: Newton iterations differ"
        );
        assert_eq!(x.failed, y.failed, "increment {inc}: failed flags differ");
        assert_eq!(x.ruptured, y.ruptured, "increment {inc}: rupture flags differ");
        for (what, d) in [
            (
                "history row",
                rel_diff(&row_values(&x.row), &row_values(&y.row), &mut bitwise),
            ),
            ("displacements", rel_diff(&x.u, &y.u, &mut bitwise)),
            (
                "interface max separations",
                rel_diff(&x.separations, &y.separations, &mut bitwise),
            ),
            ("ply stresses/strains", rel_diff(&x.ply, &y.ply, &mut bitwise)),
        ] {
            assert!(
                d <= 1e-12,
                "increment {inc} (U = {} mm): {what} differ by {d:e} (relative)",
                x.row.applied_displacement_mm
            );
            worst = worst.max(d);
        }
    }
    eprintln!(
        "compared {} increments: largest relative difference {worst:e}, {}/{} values bitwise equal",
        a.len(),
        bitwise.0,
        bitwise.1
    );
    worst
}

fn run_with_snapshots(case: &CaseConfig) -> (Termination, Vec<Snapshot>) {
    let mut snaps = Vec::new();
    let out = run_case(case, &RunOptions::in_memory(1), |w| snaps.push(snapshot(w))).expect("run");
    (out.termination, snaps)
}

#[test]
fn first_step_cut_back_equals_the_direct_half_step() {
    // Find a Newton limit that rejects the full first step (U = 0.16 mm) but accepts the half step
    // and still lets the run reach U_max (deterministic; the search only guards against a solver
    // that needs a different number of iterations).
    let mut chosen = None;
    for m in [6, 5, 7, 8, 9, 10, 4, 12, 15] {
        let mut a = base_case();
        a.load.increments = 1;
        a.load.min_increment_fraction = 1.0 / 256.0;
        a.solver.max_iterations = m;
        a.validate().unwrap();
        let (term, snaps) = run_with_snapshots(&a);
        let cut_back = snaps
            .first()
            .is_some_and(|s| s.row.applied_displacement_mm == 0.5 * U_MAX);
        let grown = snaps.last().map(|s| s.row.delaminated_area_mm2).unwrap_or(0.0);
        eprintln!(
            "max_iterations {m}: {term:?}, {} increments, first U {:?}, delaminated {grown:.3} mm²",
            snaps.len(),
            snaps.first().map(|s| s.row.applied_displacement_mm)
        );
        if cut_back && term == Termination::ReachedMaxDisplacement && grown > 1.0 {
            chosen = Some((a, term, snaps));
            break;
        }
    }
    let (a, term_a, snaps_a) = chosen.expect("no Newton limit gave a cut-back of the first step and a completed run");
    // Run B: twice the increments, the same smallest step and Newton limit.
    let mut b = a.clone();
    b.load.increments = 2;
    b.load.min_increment_fraction = 2.0 * a.load.min_increment_fraction;
    b.validate().unwrap();
    let (term_b, snaps_b) = run_with_snapshots(&b);
    assert_eq!(
        snaps_b[0].row.applied_displacement_mm,
        b.load.max_displacement / b.load.increments as f64,
        "run B must take its first nominal step without a cut-back"
    );
    assert!(
        snaps_a.iter().any(|s| s.failed.iter().any(|&f| f)),
        "the comparison must cover failed interface points"
    );
    assert_eq!(term_a, term_b, "terminations differ");
    compare(&snaps_a, &snaps_b);
}

#[test]
fn rejected_attempts_mid_run_leave_no_trace() {
    // Reference run B: the stepper's own choice of load levels.
    let mut b = base_case();
    b.load.increments = 64;
    b.load.min_increment_fraction = 1.0 / 64.0;
    b.solver.max_iterations = 25;
    b.validate().unwrap();
    let (term_b, snaps_b) = run_with_snapshots(&b);
    assert_eq!(term_b, Termination::ReachedMaxDisplacement);
    let levels: Vec<f64> = snaps_b.iter().map(|s| s.row.applied_displacement_mm).collect();

    // Run A: the same levels through the Increment schedule, with a rejected attempt before each.
    let (mut world, _) = afem::model::build_world(&b, 1).expect("model builds");
    let delta1 = match world.resource::<afem::resources::InterfaceModels>().0[0] {
        afem::resources::InterfaceModel::Cohesive(l) => l.modes[1].delta1(),
        _ => panic!("delamination must be on"),
    };
    let mut snaps_a = Vec::new();
    let (mut rejected, mut rejected_with_failures, mut rejected_from_damage) = (0, 0, 0);
    for &level in &levels {
        let committed = world.resource::<LoadState>().committed;
        let damaged_before = world
            .try_query::<&InterfacePoints>()
            .unwrap()
            .iter(&world)
            .any(|ip| ip.committed.iter().any(|p| p.max_separation[1] > delta1));
        // The rejected attempt: far ahead, one Newton iteration allowed.
        world.resource_mut::<Case>().0.solver.max_iterations = 1;
        world.resource_mut::<LoadState>().applied = committed + 0.06;
        world.run_schedule(Increment);
        let eq = world.resource::<Equilibrium>().clone();
        assert!(
            !eq.converged,
            "harness: the attempt to U = {} mm was expected to be rejected",
            committed + 0.06
        );
        // As `run_load_steps` does on a rejection.
        afem::pipeline::rollback_attempt(&mut world);
        rejected += 1;
        if damaged_before {
            rejected_from_damage += 1;
        }
        let trace = world
            .try_query::<&InterfacePoints>()
            .unwrap()
            .iter(&world)
            .any(|ip| ip.trial.iter().zip(&ip.committed).any(|(t, c)| t.failed && !c.failed));
        let dofs = world.resource::<Dofs>();
        assert_ne!(
            dofs.u, dofs.u_committed,
            "the rejected attempt moved the trial displacements"
        );
        if trace {
            rejected_with_failures += 1;
        }
        assert_eq!(world.resource::<LoadState>().committed, committed);
        assert_eq!(world.resource::<History>().rows.len(), snaps_a.len());
        // The accepted attempt, with the reference settings.
        world.resource_mut::<Case>().0.solver.max_iterations = b.solver.max_iterations;
        world.resource_mut::<LoadState>().applied = level;
        world.run_schedule(Increment);
        assert!(
            world.resource::<Equilibrium>().converged,
            "U = {level} mm did not converge after a rejected attempt (it did without)"
        );
        snaps_a.push(snapshot(&world));
    }
    eprintln!(
        "{rejected} rejected attempts, {rejected_from_damage} from damaged states, \
         {rejected_with_failures} with failed trial points"
    );
    assert!(rejected_from_damage >= levels.len() / 2);
    assert!(rejected_with_failures >= 10);
    assert!(snaps_b.last().unwrap().failed.iter().filter(|&&f| f).count() > 100);
    compare(&snaps_a, &snaps_b);
}
