//! Restart files: a run stopped after a converged increment and resumed from its
//! `checkpoint.bin` computes what the uninterrupted run computes, bit for bit.
//!
//! ```text
//!   uninterrupted:  inc 1 … k … n  ───────────────────────────────→ load drop
//!   stopped:        inc 1 … k  ─ Ctrl-C ─ checkpoint.bin (state after inc k)
//!   resumed:                   └ rebuild from the case, restore, append ─→ load drop
//! ```
//!
//! Reference: the standard "same input, same output bits" (and DESIGN.md 3.3: the checks run on
//! converged states, so a committed increment is a complete state of the model). Case:
//! `assets/verification/dnt_short.toml` (the DNT with every mechanism on, le = 0.5 mm, 60 mm
//! long; it reaches the load drop in about 21 increments, through rejected attempts, the switch
//! to dissipation control, fibre ruptures and the rupture step). It is stopped at the first
//! increment committed after a rejected attempt (the displacement step that ruptures the first
//! fibres, rejected in its first damage round, which had inserted cracks: entities are freed
//! by its rollback), so that the restored state holds rolled-back augmentation and the path
//! after it needs the dissipation control's state and the stepper's halved steps.
//! Tolerance: exact. Every column of `history.csv` but the wall time, and `attempts.csv`,
//! `patterns.jsonl` and `ruptures.csv` byte for byte; the summary's physical figures and work
//! counters equal (one more symbolic analysis: the resumed run analyses its pattern once).
//! Also: a format-1 checkpoint (the first layout) reads with a freed-entity count of 0 and a
//! format-2 one with its count, both with the stepper's later flag off (the format-3 file's
//! last byte, which reaches the stepper when set); a
//! finished run leaves no checkpoint; a folder without one, or with a damaged one, is an
//! error that names the file, not a panic; a resume may change the load schedule and the solver
//! settings (here U_max, set to the checkpoint's U: the run ends there, its first k increments
//! as they were) but not the model (an override of the mesh is refused, naming the field).

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use afem::config::CaseConfig;
use afem::pipeline::INTERRUPTED;
use afem::resources::Measures;
use afem::run::{resume_case, run_case, RunError, RunOptions};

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
    let dir = std::env::temp_dir().join(format!("afem_checkpoint_resume_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The first increment committed after a rejected attempt (attempts.csv: increment, control, …,
/// converged, …, damage_rounds ≥ 1); that the attempt's rollback freed entities (its inserted
/// cracks) is asserted on the checkpoint.
fn increment_after_rollback(dir: &Path) -> usize {
    let text = std::fs::read_to_string(dir.join("attempts.csv")).expect("attempts.csv");
    let mut rejected_with_rounds = false;
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let (inc, converged, rounds) = (
            f[0].parse::<usize>().unwrap(),
            f[5] == "true",
            f[7].parse::<usize>().unwrap(),
        );
        if !converged && rounds >= 1 {
            rejected_with_rounds = true;
        } else if converged && rejected_with_rounds {
            return inc;
        }
    }
    panic!(
        "no rejected attempt with damage rounds before a committed one in {}",
        dir.display()
    );
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary")).expect("json")
}

#[test]
fn resumed_run_equals_the_uninterrupted_one_bit_for_bit() {
    // 1. The uninterrupted run.
    let full = fresh_dir("full");
    let f = run_case(&case(), &opts(&full), |_| {}).expect("full run");
    assert!(f.termination.is_success(), "{:?}", f.termination);
    assert!(
        !full.join(afem::checkpoint::FILE).exists(),
        "a finished run must not leave a checkpoint behind"
    );
    let k = increment_after_rollback(&full);
    let n = f.summary.increments;
    assert!(k + 1 < n, "stop point {k} of {n} increments");

    // 2. The same run, stopped (as by Ctrl-C) once increment k is committed.
    let part = fresh_dir("part");
    INTERRUPTED.store(false, Ordering::SeqCst);
    let p = run_case(&case(), &opts(&part), |w| {
        if w.resource::<Measures>().increment == k {
            INTERRUPTED.store(true, Ordering::SeqCst);
        }
    })
    .expect("stopped run");
    INTERRUPTED.store(false, Ordering::SeqCst);
    assert_eq!(p.summary.increments, k, "stopped after increment {k}");
    assert!(
        part.join(afem::checkpoint::FILE).exists(),
        "Ctrl-C writes the checkpoint"
    );
    // The condition of the exact restart (`afem::checkpoint`): fewer than 128 freed entities,
    // but some (the rolled-back attempt's cracks).
    let ck = afem::checkpoint::read(&part).expect("checkpoint reads");
    assert_eq!(ck.increments, k);
    assert!(
        (1..128).contains(&ck.freed_entities()),
        "{} entities freed before the checkpoint",
        ck.freed_entities()
    );
    // The checkpoint's world holds the stopped run's crack network, entity by entity.
    {
        use afem::components::{CrackInstance, GhostNodeSet};
        let mut restored = afem::checkpoint::world_from(&ck, 2).expect("world from the checkpoint");
        let mut stopped = p.world;
        let cracks = |w: &mut bevy_ecs::world::World| {
            let mut v: Vec<(usize, Vec<usize>, usize)> = w
                .query::<&CrackInstance>()
                .iter(w)
                .map(|c| {
                    let ghosts = w.get::<GhostNodeSet>(c.ghosts).map_or(0, |g| g.nodes.len());
                    (c.ply_index, c.quads.clone(), ghosts)
                })
                .collect();
            v.sort();
            v
        };
        let (a, b) = (cracks(&mut stopped), cracks(&mut restored));
        assert!(!a.is_empty(), "the stopped run has cracks");
        assert_eq!(a, b, "crack instances (ply, quads, ghost nodes) of the restored world");
    }
    // A format-1 file (commit 142c7eb: format 3 without the trailing count of freed entities
    // and the stepper's flag) reads as the same checkpoint with a count of 0 and the flag off; a
    // format-2 file (without the flag) with the flag off; the flag is the last byte of format 3.
    let bytes3 = std::fs::read(part.join(afem::checkpoint::FILE)).expect("checkpoint bytes");
    assert!(
        !ck.stepper.resumed_under_dissipation,
        "no resumption from rest in this run"
    );
    for (format, cut) in [(1u32, 9usize), (2, 1)] {
        let v = fresh_dir(&format!("v{format}"));
        std::fs::create_dir_all(&v).expect("mkdir");
        let mut bytes = bytes3.clone();
        bytes[8..12].copy_from_slice(&format.to_le_bytes());
        bytes.truncate(bytes.len() - cut);
        std::fs::write(v.join(afem::checkpoint::FILE), &bytes).expect("write");
        let old = afem::checkpoint::read(&v).unwrap_or_else(|e| panic!("a format-{format} checkpoint reads: {e}"));
        let freed = if format == 1 { 0 } else { ck.freed_entities() };
        assert_eq!((old.increments, old.freed_entities()), (k, freed), "format {format}");
        assert_eq!(old.stepper, ck.stepper, "format {format}");
        let _ = std::fs::remove_dir_all(&v);
    }
    let v = fresh_dir("v3_flag");
    std::fs::create_dir_all(&v).expect("mkdir");
    let mut bytes = bytes3.clone();
    *bytes.last_mut().expect("bytes") = 1;
    std::fs::write(v.join(afem::checkpoint::FILE), &bytes).expect("write");
    let flagged = afem::checkpoint::read(&v).expect("reads");
    assert!(
        flagged.stepper.resumed_under_dissipation,
        "the trailing flag reaches the stepper"
    );
    let _ = std::fs::remove_dir_all(&v);
    // The partial files hold the first k increments exactly.
    assert_eq!(
        history_without_wall_time(&part)[..],
        history_without_wall_time(&full)[..=k]
    );

    // 3. A copy resumed with an override of the load schedule: U_max set to the checkpoint's
    //    U, so the rest is empty and the run ends at once as having reached U_max (without the
    //    override it goes on to the load drop), its first k increments as they were; an override
    //    of the model is refused.
    let copy = fresh_dir("copy");
    std::fs::create_dir_all(&copy).expect("mkdir");
    for e in std::fs::read_dir(&part).expect("ls") {
        let e = e.expect("entry");
        std::fs::copy(e.path(), copy.join(e.file_name())).expect("copy");
    }
    let stop_here = format!("load.max_displacement={:?}", ck.committed_displacement_mm());
    let shorter = ck
        .case_with(std::slice::from_ref(&stop_here))
        .expect("a load override is allowed");
    let c = afem::run::resume_case_with(&copy, &ck, &shorter, &opts(&copy), |_| {}, |_| {}).expect("resumed copy");
    assert_eq!(c.termination, afem::pipeline::Termination::ReachedMaxDisplacement);
    assert_eq!(
        history_without_wall_time(&copy)[..],
        history_without_wall_time(&full)[..=k]
    );
    assert!(copy.join(format!("case.resumed-{k}.toml")).exists());
    match ck.case_with(&["mesh.element_size=0.4".to_string()]) {
        Err(afem::config::ConfigError::Override { key, .. }) => assert_eq!(key, "mesh.element_size"),
        other => panic!("an override of the mesh must be refused, got {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&copy);

    // 4. Resumed in the same folder.
    let r = resume_case(&part, &opts(&part), |_| {}).expect("resumed run");
    assert_eq!(r.termination, f.termination);
    assert_eq!(
        history_without_wall_time(&part),
        history_without_wall_time(&full),
        "history.csv"
    );
    for name in ["attempts.csv", "patterns.jsonl", "ruptures.csv"] {
        let a = std::fs::read(full.join(name)).expect("file");
        let b = std::fs::read(part.join(name)).expect("file");
        assert!(a == b, "{name} differs after the resume");
    }
    let (sf, sr) = (summary(&full), summary(&part));
    for key in [
        "increments",
        "peak_nominal_stress_mpa",
        "ultimate_strength_mpa",
        "split_initiation_stress_mpa",
        "split_length_at_peak_mm",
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
    assert_eq!(
        sr["symbolic_analyses"].as_u64().unwrap(),
        sf["symbolic_analyses"].as_u64().unwrap() + 1,
        "the resumed run analyses its pattern once more"
    );
    assert!(!part.join(afem::checkpoint::FILE).exists());

    // 5. Bad input: no checkpoint, a damaged one.
    match resume_case(&part, &opts(&part), |_| {}) {
        Err(RunError::Output { path, message }) => {
            assert!(path.ends_with(afem::checkpoint::FILE), "{}", path.display());
            assert!(!message.is_empty());
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("resuming a finished run must fail"),
    }
    std::fs::write(part.join(afem::checkpoint::FILE), b"not a checkpoint").expect("write");
    match resume_case(&part, &opts(&part), |_| {}) {
        Err(e) => assert!(e.to_string().contains(afem::checkpoint::FILE), "{e}"),
        Ok(_) => panic!("a damaged checkpoint must be refused"),
    }
    let _ = std::fs::remove_dir_all(&full);
    let _ = std::fs::remove_dir_all(&part);
}
