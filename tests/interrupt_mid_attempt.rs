//! Ctrl-C during an attempt: the run stops within one Newton iteration, rolls the attempt back as
//! if it had not been started, and a resumed run computes what the uninterrupted run computes,
//! bit for bit.
//!
//! ```text
//!   uninterrupted:  inc 1 … k ─ attempt k+1 (damage round 1 inserts cracks, round 2 …) ─→ load drop
//!   stopped:        inc 1 … k ─ attempt k+1 … Ctrl-C at evaluation N ─ rolled back ─ checkpoint.bin (after inc k)
//!   resumed:                  └ redoes attempt k+1 from the start ─────────────────────→ load drop
//! ```
//!
//! Reference: the standard "same input, same output bits", and DESIGN.md 3.3 (a committed
//! increment is a complete state; an attempt's trial states are rebuilt from the committed
//! ones). Case: `assets/verification/dnt_short.toml` (every mechanism on, le = 0.5 mm, 60 mm
//! long). The interrupt is raised by a probe system added to the Newton schedule (the same hook
//! a user's mechanism uses) two evaluations after the first crack insertion of an attempt that
//! follows a rolled-back one (on this case a dissipation step, the third try of its
//! increment, after the displacement step that ruptured the first fibres and a dissipation
//! step that did, both rejected), so that the abandoned attempt has augmented the mesh (ghost dofs,
//! crack entities) and its rollback must restore the dof map, the crack network and the
//! ledgers.
//! Tolerance: exact. After the flag is set at most one more evaluation runs (the one that may
//! follow a predictor); the stopped run's `history.csv` and `attempts.csv` are prefixes of the
//! uninterrupted run's (the abandoned attempt is not logged), and its summary counts the
//! assemblies of the attempts before the abandoned one exactly; the checkpoint is the one
//! written on the interrupt (no periodic one); the resumed run's `history.csv`
//! (but the wall time), `attempts.csv`, `patterns.jsonl` and `ruptures.csv` equal the
//! uninterrupted run's byte for byte, and its physical figures and work counters in
//! `summary.json` are equal (one more symbolic analysis: the resumed run analyses its pattern
//! once).

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use afem::config::CaseConfig;
use afem::pipeline::{Increment, NewtonIteration, NewtonStage, Stage, Termination, INTERRUPTED};
use afem::resources::{Dofs, History};
use afem::run::{resume_case, run_case_with, RunOptions};
use bevy_ecs::prelude::*;

mod common;
use common::history_without_wall_time;

fn case() -> CaseConfig {
    let p = afem::source_root().join("assets/verification/dnt_short.toml");
    CaseConfig::load(&p).expect("case loads")
}

fn opts(dir: &Path) -> RunOptions {
    RunOptions {
        out_dir: Some(dir.to_path_buf()),
        threads: 2,
        rerun: false,
        checkpoint_interval_s: Some(0.0),
    }
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("afem_interrupt_mid_attempt_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Every evaluation of the Newton schedule: (committed increments, dofs), and the evaluation at
/// which to raise the interrupt.
#[derive(Resource, Default)]
struct Probe {
    /// (committed increments, dofs, dof topology) per evaluation.
    seen: Vec<(usize, usize, u64)>,
    /// Evaluations before each attempt (one entry per run of the increment schedule).
    attempt_starts: Vec<usize>,
    interrupt_at: Option<usize>,
}

fn probe_attempt(mut probe: ResMut<Probe>) {
    let n = probe.seen.len();
    probe.attempt_starts.push(n);
}

fn probe_evaluation(mut probe: ResMut<Probe>, history: Res<History>, dofs: Res<Dofs>) {
    probe.seen.push((history.rows.len(), dofs.map.n_dofs, dofs.topology));
    if probe.interrupt_at == Some(probe.seen.len()) {
        INTERRUPTED.store(true, Ordering::SeqCst);
    }
}

fn add_probe(interrupt_at: Option<usize>) -> impl FnOnce(&mut World) {
    move |w: &mut World| {
        w.insert_resource(Probe {
            interrupt_at,
            ..Default::default()
        });
        let mut schedules = w.resource_mut::<Schedules>();
        schedules.add_systems(NewtonIteration, probe_evaluation.after(NewtonStage::Scatter));
        schedules.add_systems(Increment, probe_attempt.before(Stage::Equilibrium));
    }
}

fn text(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The attempt to interrupt (its row in `attempts.csv`, from 0): the first with two or more
/// damage rounds (it inserts cracks) after a rejected one (on this case the displacement step
/// that ruptures the first fibres, rejected in its first damage round, which had inserted
/// cracks: so the state before it already holds rolled-back augmentation).
fn attempt_to_interrupt(dir: &Path) -> usize {
    let mut rejected_with_rounds = false;
    for (a, l) in text(dir, "attempts.csv").lines().skip(1).enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let (converged, rounds) = (f[5] == "true", f[7].parse::<usize>().unwrap());
        if rounds >= 2 && rejected_with_rounds {
            return a;
        }
        if !converged && rounds >= 1 {
            rejected_with_rounds = true;
        }
    }
    panic!(
        "no attempt with damage rounds after a rejected one in {}",
        dir.display()
    );
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&text(dir, "summary.json")).expect("json")
}

#[test]
fn an_attempt_interrupted_midway_is_redone_by_the_resumed_run_bit_for_bit() {
    // 1. The uninterrupted run, with the probe counting evaluations.
    INTERRUPTED.store(false, Ordering::SeqCst);
    let full = fresh_dir("full");
    let f = run_case_with(&case(), &opts(&full), add_probe(None), |_| {}).expect("full run");
    assert!(f.termination.is_success(), "{:?}", f.termination);
    let probe = f.world.resource::<Probe>();
    let seen = &probe.seen;

    // 2. Where to interrupt: two evaluations after the first insertion of the chosen attempt
    //    (the dofs grew past those of its start), for increment k + 1.
    let a = attempt_to_interrupt(&full);
    let (start, end) = (probe.attempt_starts[a], probe.attempt_starts[a + 1]);
    let (k, dofs_k, _) = seen[start];
    let grown = start
        + seen[start..end]
            .iter()
            .position(|&(_, n, _)| n > dofs_k)
            .expect("the attempt inserts cracks");
    let n = grown + 2 + 1; // 1-based index of the evaluation that raises the flag
    assert!(n <= end, "the chosen evaluation is inside the attempt");

    // 3. The stopped run.
    let part = fresh_dir("part");
    // No periodic checkpoint: the one written on the interrupt, after the rollback, is tested.
    let stop_opts = RunOptions {
        checkpoint_interval_s: Some(1e9),
        ..opts(&part)
    };
    let p = run_case_with(&case(), &stop_opts, add_probe(Some(n)), |_| {}).expect("stopped run");
    INTERRUPTED.store(false, Ordering::SeqCst);
    assert_eq!(p.termination, Termination::Interrupted);
    let evaluations = p.world.resource::<Probe>().seen.len();
    assert!(
        evaluations <= n + 1,
        "{} evaluations ran after the interrupt (at most one may follow a predictor)",
        evaluations - n
    );
    assert_eq!(p.summary.increments, k, "stopped at the last converged increment");
    assert_eq!(
        history_without_wall_time(&part)[..],
        history_without_wall_time(&full)[..=k]
    );
    let (attempts_full, attempts_part) = (text(&full, "attempts.csv"), text(&part, "attempts.csv"));
    assert!(
        attempts_full.starts_with(&attempts_part) && attempts_full.len() > attempts_part.len(),
        "the stopped run's attempts.csv is a prefix of the full run's (the abandoned attempt is not logged)"
    );
    // The abandoned attempt is not counted: the stopped run's assemblies (one per evaluation)
    // are those of the attempts before it.
    assert_eq!(p.summary.assemblies, start, "assemblies of the stopped run");
    let ck = afem::checkpoint::read(&part).expect("the interrupt writes the checkpoint");
    assert_eq!(ck.increments, k);
    assert!(ck.freed_entities() < 128, "{} entities freed", ck.freed_entities());

    // 4. Resumed: the rest of the run as the uninterrupted one computed it.
    let r = resume_case(&part, &opts(&part), |_| {}).expect("resumed run");
    assert_eq!(r.termination, f.termination);
    assert_eq!(
        history_without_wall_time(&part),
        history_without_wall_time(&full),
        "history.csv"
    );
    for name in ["attempts.csv", "patterns.jsonl", "ruptures.csv"] {
        assert!(
            text(&full, name) == text(&part, name),
            "{name} differs after the resume"
        );
    }
    let (sf, sr) = (summary(&full), summary(&part));
    for key in [
        "increments",
        "ultimate_strength_mpa",
        "split_initiation_stress_mpa",
        "split_length_at_peak_mm",
        "transverse_crack_density_per_mm",
        "delamination_wedge_angle_deg",
        "max_energy_balance_error",
        "newton_iterations",
        "numeric_factorizations",
        "assemblies",
        "chord_steps",
        "rupture_steps",
        "dofs_end",
        "cracks",
        "path_following",
    ] {
        assert_eq!(sf[key], sr[key], "summary.json {key}");
    }
    // The resumed run analyses its pattern once at its start; the uninterrupted run did so too
    // at the start of the abandoned attempt when the attempt before it had been rolled back
    // after augmenting (a new dof topology), else it factorized on the pattern it had.
    let rebuilt_at_start = seen[start - 1].2 != seen[start].2;
    assert_eq!(
        sr["symbolic_analyses"].as_u64().unwrap(),
        sf["symbolic_analyses"].as_u64().unwrap() + u64::from(!rebuilt_at_start),
        "symbolic analyses of the resumed run (the uninterrupted run rebuilt at the attempt's start: {rebuilt_at_start})"
    );
    let _ = std::fs::remove_dir_all(&full);
    let _ = std::fs::remove_dir_all(&part);
}
