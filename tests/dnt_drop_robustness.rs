//! The load drop of the double-notched laminate on variants of `assets/verification/dnt_short.toml`
//! (every mechanism on, reference calibration): the run reaches the drop by itself, through the
//! rejections, rupture steps and relaxation steps it needs on the way.
//!
//! ```text
//!   quarter model, [90/0] half stack, U on x = 30 mm
//!
//!   y=10 ┌──────────────────────────────────────────────┐
//!        │\   90° ply: transverse cracks                 │
//!        │ > notch   ─── split (0° ply) ───→              │ → U
//!   y=5  │/  ligament: 0° fibres rupture                  │
//!   y=0  └──────────────────────────────────────────────┘
//! ```
//!
//! Two failures these variants showed (measured with `afem run assets/verification/dnt_short.toml`
//! and the options named):
//! * `--element-size 0.55`: the 20th attempt, the first under dissipation control, inserts cracks
//!   in its first damage round (new ghost dofs) and ruptures fibres in the same round; it is
//!   rejected there, before any re-evaluation, so the global force vector still had the length of
//!   the old dof map. The response of that state used to be measured anyway, and the measure
//!   panicked ("index out of bounds: the len is 4496 but the index is 4496"). Now only converged
//!   increments are measured.
//! * `--element-size 0.55` and `--increments 44`: after the rupture step, a relaxation step at
//!   held U failed at every pseudo-time step down to 1/1024, Newton cycling with period 5 at a
//!   relative residual of 6e-3 (the run ended "stopped early: no convergence" at 161 MPa, of a
//!   258 MPa peak). The iterates moved a ghost dof of the 90° ply at the notch flank,
//!   (0.32, 5.56) mm, by 0.8 mm along x and back: a sliver between a failed transverse crack,
//!   the delaminated interface and the free flank, held by nothing but contact. The viscous term
//!   of the steps at held U now acts on failed points too (`solver.viscous_failed_points`), and
//!   both variants end at the load drop.
//!
//! References and tolerances (the robustness rules of the project: bad states never panic, and
//! what was computed is kept; DESIGN.md 3.5 and 5: the run ends at the load drop):
//! * The run ends with `Termination::LoadDrop`, its last stress below `stop_load_fraction` of the
//!   peak, and it writes `summary.json` and `history.csv` with every committed increment.
//! * At le = 0.55 mm, `attempts.csv` holds at least one attempt rejected for fibre ruptures under
//!   dissipation control, followed by a committed increment.
//! * Every committed increment closes the energy balance, |W − U − D − R|/W ≤ 1 % (DESIGN.md 5).

use afem::config::CaseConfig;
use afem::pipeline::Termination;
use afem::resources::History;
use afem::run::{run_case, RunOptions};

/// Runs the short DNT with `edit` applied; checks the drop, the files and the energy balance, and
/// returns attempts.csv.
fn run_variant(name: &str, edit: impl Fn(&mut CaseConfig)) -> String {
    let p = afem::source_root().join("assets/verification/dnt_short.toml");
    let mut c = CaseConfig::load(&p).expect("case loads");
    edit(&mut c);
    let dir = std::env::temp_dir().join(format!("afem_dnt_drop_{name}_{}", std::process::id()));
    let opts = RunOptions::in_folder(dir.clone(), 2);
    let o = run_case(&c, &opts, |_| {}).expect("run");
    let rows = &o.world.resource::<History>().rows;
    let peak = rows.iter().map(|r| r.nominal_stress_mpa).fold(0.0, f64::max);
    let last = rows.last().expect("increments");
    println!(
        "{name}: {:?}: {} increments, peak {peak:.2} MPa, last {:.2} MPa",
        o.termination,
        rows.len(),
        last.nominal_stress_mpa
    );
    assert_eq!(o.termination, Termination::LoadDrop, "{name}");
    assert!(last.nominal_stress_mpa < c.load.stop_load_fraction * peak);
    assert!(dir.join("summary.json").is_file());
    let history = std::fs::read_to_string(dir.join("history.csv")).expect("history.csv");
    assert_eq!(
        history.lines().count(),
        rows.len() + 1,
        "history.csv: header plus every increment"
    );
    for r in rows {
        let w = r.external_work_mj;
        if w > 1e-9 {
            let err = (w - r.stored_energy_mj - r.dissipated_energy_mj - r.dynamic_release_mj) / w;
            assert!(
                err.abs() <= 0.01,
                "{name}: energy balance {err:.3e} at U = {} mm",
                r.applied_displacement_mm
            );
        }
    }
    let attempts = std::fs::read_to_string(dir.join("attempts.csv")).expect("attempts.csv");
    let _ = std::fs::remove_dir_all(&dir);
    attempts
}

#[test]
fn a_rejection_right_after_an_insertion_and_the_drop_at_le_0_55() {
    let attempts = run_variant("le055", |c| c.mesh.element_size = 0.55);
    let lines: Vec<&str> = attempts.lines().skip(1).collect();
    let rejected = lines
        .iter()
        .position(|l| l.contains("fibre ruptures under dissipation control (rejected"))
        .expect("an attempt rejected for fibre ruptures under dissipation control");
    assert!(
        lines[rejected + 1..]
            .iter()
            .any(|l| l.split(',').nth(5) == Some("true")),
        "no increment was committed after the rejected attempt {}",
        lines[rejected]
    );
}

#[test]
fn the_drop_with_44_increments() {
    run_variant("inc44", |c| c.load.increments = 44);
}
