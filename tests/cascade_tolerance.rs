//! The intermediate equilibria of a fibre-rupture cascade solved to a looser tolerance
//! (`solver.cascade_tolerance`), case `assets/verification/dnt_short.toml` (the short DNT, every
//! mechanism on, reference calibration, le = 0.5 mm; it ends by the load drop of a rupture step).
//!
//! ```text
//!   rupture step at U_peak + ΔU_min, fixed U:
//!
//!   round 0   equilibrium (full tolerance)  → damage round: first 0° elements rupture
//!   round 1   equilibrium (cascade tol.)    → damage round: more ruptures
//!   …                                        …
//!   round k   equilibrium (cascade tol.)    → damage round: nothing new
//!   polish    the same state on to the full tolerance → damage round again: nothing new → end
//! ```
//!
//! References and tolerances:
//! * The option only touches the equilibria after a rupture: every increment before the rupture
//!   step is the plain run's bit for bit (every history column but the wall time).
//! * The load level still ends at an equilibrium of `solver.residual_tolerance` (1e-6): the
//!   state after the drop is the plain run's. Asserted: the same ruptured elements, the same
//!   transverse cracks and split, and the nominal stress and stored energy of the last increment
//!   to 1e-9 relative (measured: 2e-15 at 1e-3, 1e-15 at 0.5), its residual ≤ 1e-6.
//! * At 1e-3 (the main job's setting) the energy balance of DESIGN.md 5 holds as in the plain
//!   run (|W − U − D − R|/W ≤ 1 % in every increment; measured 0.205 % in both), and the rupture
//!   step takes fewer Newton iterations, the point of the option (measured 316 against 371).
//! * At 0.5 a cascade equilibrium is accepted at about its first iterate, so the last one is
//!   far from equilibrium when its damage round finds nothing new: only the polish pass brings
//!   the state to the plain run's, so this run fails the state comparison without it (measured:
//!   9 polish passes; 12 damage rounds against 11). Its energy balance is not asserted: the
//!   release of a round that inserted cracks but ruptured nothing is not booked by any law, and
//!   at 0.5 it carries the error of the loose states around it (measured 2.5 %, against 0.205 %
//!   at 1e-3, 1e-2, 0.1 and 0.2). What is asserted there is the polish pass's re-booking of the
//!   last rupture round's release down to the final state: without it the release from the
//!   loose state on went unbooked, 12.2 % of the work (measured); bound 5 %.

use std::sync::OnceLock;

use afem::components::{FibreRupture, PlyElement};
use afem::config::CaseConfig;
use afem::pipeline::Termination;
use afem::resources::{History, Measures};
use afem::run::{run_case, RunOptions};

fn case(cascade: Option<f64>) -> CaseConfig {
    let p = afem::source_root().join("assets/verification/dnt_short.toml");
    let mut c = CaseConfig::load(&p).expect("case loads");
    c.solver.cascade_tolerance = cascade;
    // The whole-matrix LDLᵀ, on whose path the references above were measured. The two-domain
    // factorization (`solver.two_domains`) takes another path at rounding level, on which this
    // case's drop runs over two increments (9 ruptures at 159.2 MPa in increment 32, the drop to
    // 69.4 MPa in increment 33; measured on build cf8bc8c): the cascade tolerance then acts before
    // the last increment, and the premise of `assert_same_drop` (everything before the last
    // increment is untouched by it) does not hold there.
    c.solver.two_domains = false;
    c
}

/// What a run leaves to compare: its history, the ruptured 0° elements (ply, quad), its rupture
/// steps' Newton iterations (from `attempts.csv`) and its termination.
struct Run {
    rows: Vec<Measures>,
    ruptured: Vec<(usize, usize)>,
    rupture_step_iterations: usize,
    termination: Termination,
}

fn run(cascade: Option<f64>) -> Run {
    let dir = std::env::temp_dir().join(format!("afem_cascade_tolerance_{}_{cascade:?}", std::process::id()));
    let opts = RunOptions::in_folder(dir.clone(), 1);
    let o = run_case(&case(cascade), &opts, |_| {}).expect("run");
    let world = &o.world;
    let rows = world.resource::<History>().rows.clone();
    let mut ruptured: Vec<(usize, usize)> = Vec::new();
    let mut q = world.try_query::<(&PlyElement, &FibreRupture)>().expect("ply elements");
    for (el, fr) in q.iter(world) {
        if fr.ruptured {
            ruptured.push((el.ply_index, el.quad));
        }
    }
    ruptured.sort_unstable();
    let attempts = std::fs::read_to_string(dir.join("attempts.csv")).expect("attempts.csv");
    let header: Vec<&str> = attempts.lines().next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (control, converged, iterations) = (col("control"), col("converged"), col("newton_iterations"));
    let rupture_step_iterations = attempts
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[control] == "rupture" && f[converged] == "true")
        .map(|f| f[iterations].parse::<usize>().expect("iterations"))
        .sum();
    let _ = std::fs::remove_dir_all(&dir);
    Run {
        rows,
        ruptured,
        rupture_step_iterations,
        termination: o.termination,
    }
}

/// The plain run (no cascade tolerance), shared by the tests of this file.
fn plain() -> &'static Run {
    static PLAIN: OnceLock<Run> = OnceLock::new();
    PLAIN.get_or_init(|| run(None))
}

/// Every history column but the wall time, written out exactly (serde_json round-trips f64).
fn bits(m: &Measures) -> String {
    let mut m = m.clone();
    m.wall_time_s = 0.0;
    serde_json::to_string(&m).expect("row serializes")
}

fn assert_same_drop(a: &Run, b: &Run, label: &str) {
    assert_eq!(
        a.termination,
        Termination::LoadDrop,
        "{label}: the plain run ends by the load drop"
    );
    assert_eq!(b.termination, a.termination, "{label}: termination");
    assert_eq!(a.rows.len(), b.rows.len(), "{label}: increments");
    let n = a.rows.len();
    // The rupture step is the last increment: everything before it is untouched.
    for i in 0..n - 1 {
        assert_eq!(
            bits(&a.rows[i]),
            bits(&b.rows[i]),
            "{label}: increment {} differs from the plain run's before the rupture step",
            a.rows[i].increment
        );
    }
    let (la, lb) = (&a.rows[n - 1], &b.rows[n - 1]);
    println!(
        "{label}: last increment {:.6} MPa against {:.6} MPa, stored {:.9} against {:.9} mJ, residual {:.2e}, \
         energy error {:.4e} against {:.4e}, ruptured {} against {}, rupture step {} against {} Newton iterations",
        lb.nominal_stress_mpa,
        la.nominal_stress_mpa,
        lb.stored_energy_mj,
        la.stored_energy_mj,
        lb.relative_residual,
        lb.energy_balance_error,
        la.energy_balance_error,
        b.ruptured.len(),
        a.ruptured.len(),
        b.rupture_step_iterations,
        a.rupture_step_iterations
    );
    assert!(
        la.fibre_ruptures > 0,
        "{label}: the plain run's last increment ruptures fibres"
    );
    assert_eq!(b.ruptured, a.ruptured, "{label}: the ruptured elements");
    assert_eq!(lb.transverse_cracks, la.transverse_cracks, "{label}: transverse cracks");
    assert_eq!(lb.split_length_mm, la.split_length_mm, "{label}: split length");
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
    assert!(
        rel(lb.nominal_stress_mpa, la.nominal_stress_mpa) <= 1e-9,
        "{label}: the stress after the drop, {} against {} MPa",
        lb.nominal_stress_mpa,
        la.nominal_stress_mpa
    );
    assert!(
        rel(lb.stored_energy_mj, la.stored_energy_mj) <= 1e-9,
        "{label}: the stored energy after the drop, {} against {} mJ",
        lb.stored_energy_mj,
        la.stored_energy_mj
    );
    assert!(
        lb.relative_residual <= case(None).solver.residual_tolerance,
        "{label}: the load level ended at a relative residual of {:e}",
        lb.relative_residual
    );
}

#[test]
fn cascade_tolerance_keeps_the_path_and_the_state_after_the_drop() {
    let (a, b) = (plain(), run(Some(1e-3)));
    assert_same_drop(a, &b, "1e-3");
    for r in &b.rows {
        assert!(
            r.energy_balance_error.abs() <= 0.01,
            "increment {}: energy balance error {:.3} %",
            r.increment,
            100.0 * r.energy_balance_error
        );
    }
    assert!(
        b.rupture_step_iterations < a.rupture_step_iterations,
        "the rupture step took {} Newton iterations against {} without the cascade tolerance",
        b.rupture_step_iterations,
        a.rupture_step_iterations
    );
}

#[test]
fn a_loose_cascade_is_polished_to_the_same_state() {
    let (a, b) = (plain(), run(Some(0.5)));
    assert_same_drop(a, &b, "0.5");
    // The polish pass re-books the release of the last round's ruptures down to its state;
    // booked only down to the loose state, the rest went unbooked (measured 12.2 %).
    let e = b.rows.last().expect("rows").energy_balance_error.abs();
    assert!(e <= 0.05, "energy balance error after the drop {:.2} %", 100.0 * e);
}
