//! Reference: DESIGN.md 6 — "parallel assembly must give bit-identical results for any thread
//! count"; the schedules are chained and single-threaded, the element kernels are reduced in a
//! fixed order.
//!
//! `afem run assets/dnt_baseline.toml --increments 4 --max-displacement 0.08 --quiet --no-rerun`
//! with `--threads 1` and `--threads 2` (separate processes: the thread pool is global and sized
//! once per process) into two folders: `history.csv` must be byte-identical once the
//! `wall_time_s` column is removed (floats are written in shortest round-trip form, so this is a
//! bit-for-bit comparison of every measure), and `summary.json` must agree on every field except
//! wall times, stage timers, the thread count, the memory peak and the restart files written
//! (their number follows the wall clock, `--checkpoint-interval`). Tolerance: exact. The
//! baseline is large enough for the two-domain factorization (`solver.two_domains`, switched on
//! here), whose halves run in parallel on two threads and in turn on one: it is asserted to act.

use std::path::{Path, PathBuf};
use std::process::Command;

fn out_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("determinism").join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(threads: usize) -> PathBuf {
    let case = afem::source_root().join("assets/dnt_baseline.toml");
    let dir = out_dir(&format!("threads_{threads}"));
    let out = Command::new(env!("CARGO_BIN_EXE_afem"))
        .args([
            "run",
            case.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--threads",
            &threads.to_string(),
            "--set",
            "solver.two_domains=true",
            "--increments",
            "4",
            "--max-displacement",
            "0.08",
            "--quiet",
            "--no-rerun",
        ])
        .output()
        .expect("cannot start afem");
    assert_eq!(
        out.status.code(),
        Some(0),
        "run with {threads} threads failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir
}

/// history.csv without the `wall_time_s` column (located by its header name).
fn history_without_wall_time(dir: &Path) -> (String, usize) {
    let text = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "wall_time_s")
        .expect("history.csv has no wall_time_s column");
    let mut out = String::new();
    let mut rows = 0;
    for line in std::iter::once(header.join(",")).chain(lines.map(str::to_string)) {
        let mut fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), header.len(), "ragged row: {line}");
        fields.remove(col);
        out.push_str(&fields.join(","));
        out.push('\n');
        rows += 1;
    }
    (out, rows - 1)
}

fn summary_without_timings(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    println!("{}: threads = {}", dir.display(), v["threads"]);
    let obj = v.as_object_mut().unwrap();
    for k in [
        "wall_time_s",
        "stage_times_s",
        "threads",
        "peak_memory_mib",
        "checkpoints_written",
        "checkpoint_time_s",
    ] {
        assert!(obj.remove(k).is_some(), "summary.json has no `{k}`");
    }
    v
}

#[test]
fn one_and_two_threads_give_identical_histories() {
    let d1 = run(1);
    let d2 = run(2);
    for (d, n) in [(&d1, 1), (&d2, 2)] {
        let text = std::fs::read_to_string(d.join("summary.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["threads"], serde_json::json!(n), "the run did not use {n} threads");
        // The baseline's 24 k dofs are factorized as two domains (`--set solver.two_domains=true`,
        // src/domains.rs), one per
        // thread on two, one after the other on one: that path is under test here too.
        let split = v["two_domain_factorizations"].as_u64().unwrap_or(0);
        assert!(split > 0, "no two-domain factorization with {n} threads");
    }
    let (h1, rows1) = history_without_wall_time(&d1);
    let (h2, rows2) = history_without_wall_time(&d2);
    println!("{rows1} rows with 1 thread, {rows2} with 2");
    assert!(rows1 >= 4, "expected at least 4 increments, got {rows1}");
    if h1 != h2 {
        for (i, (a, b)) in h1.lines().zip(h2.lines()).enumerate() {
            if a != b {
                panic!("history.csv differs at line {i}:\n1 thread:  {a}\n2 threads: {b}");
            }
        }
        panic!("history.csv differs in length: {rows1} vs {rows2} rows");
    }
    let s1 = summary_without_timings(&d1);
    let s2 = summary_without_timings(&d2);
    assert_eq!(s1, s2, "summary.json differs between thread counts");
    assert_eq!(s1["increments"], serde_json::json!(rows1));
}
