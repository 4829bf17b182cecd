//! A dissipation-controlled attempt rejected for fibre ruptures in a damage round that has just
//! inserted cracks: the run goes on from the committed state, case
//! `assets/verification/dnt_short.toml` at le = 0.55 mm (every mechanism on, reference calibration).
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
//! What happens (measured with `afem run assets/verification/dnt_short.toml --element-size 0.55`):
//! the 20th attempt, the first under dissipation control, inserts cracks in its first damage round
//! (new ghost dofs) and ruptures fibres in the same round; it is rejected there, before any
//! re-evaluation, so the global force vector still has the length of the old dof map. The
//! response of that state used to be measured anyway, and the measure panicked on a prescribed dof
//! beyond the force vector ("index out of bounds: the len is 4496 but the index is 4496").
//!
//! References and tolerances (the robustness rules of the project: bad states never panic, and
//! what was computed is kept):
//! * The run returns (no panic) and writes `summary.json` and `history.csv` with every committed
//!   increment.
//! * `attempts.csv` holds at least one attempt rejected for fibre ruptures under dissipation
//!   control, followed by a committed increment (the run went on past it).
//! * Every committed increment closes the energy balance, |W − U − D − R|/W ≤ 1 % (DESIGN.md 5),
//!   so the measures after the rejection are of the committed states, not of the rejected one.

use std::path::Path;

use afem::config::CaseConfig;
use afem::resources::History;
use afem::run::{run_case, RunOptions};

#[test]
fn a_rejection_right_after_an_insertion_leaves_the_run_going() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/verification/dnt_short.toml");
    let mut c = CaseConfig::load(&p).expect("case loads");
    c.mesh.element_size = 0.55;
    let dir = std::env::temp_dir().join(format!("afem_rejection_after_insertion_{}", std::process::id()));
    let opts = RunOptions {
        out_dir: Some(dir.clone()),
        threads: 2,
        rerun: false,
    };
    let o = run_case(&c, &opts, |_| {}).expect("run");
    let rows = &o.world.resource::<History>().rows;
    println!("{:?}: {} increments", o.termination, rows.len());
    assert!(!rows.is_empty());
    assert!(dir.join("summary.json").is_file());
    let history = std::fs::read_to_string(dir.join("history.csv")).expect("history.csv");
    assert_eq!(
        history.lines().count(),
        rows.len() + 1,
        "history.csv: header plus every increment"
    );

    let attempts = std::fs::read_to_string(dir.join("attempts.csv")).expect("attempts.csv");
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
    for r in rows {
        let w = r.external_work_mj;
        if w > 1e-9 {
            let err = (w - r.stored_energy_mj - r.dissipated_energy_mj - r.dynamic_release_mj) / w;
            assert!(
                err.abs() <= 0.01,
                "energy balance {err:.3e} at U = {} mm",
                r.applied_displacement_mm
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
