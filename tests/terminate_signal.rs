//! SIGTERM (what `kill PID` and a batch scheduler's time limit send) stops `afem run` as Ctrl-C
//! does: at the last converged increment, with the summary, the validation table and the
//! checkpoint written there, and `afem resume` goes on from it to the end.
//!
//! ```text
//!   afem run dnt_short ── inc 1 … k … ── SIGTERM ─▶ exit 3, summary "interrupted", checkpoint.bin (inc k')
//!   afem resume ──────────────────────── inc k'+1 … ─▶ exit 0, "ultimate failure"
//! ```
//!
//! Reference: DESIGN.md ("results already computed are never lost"; CLI exit codes 0 ok, 3
//! stopped early) and the issue's robustness clause (an interrupted run leaves valid files up to
//! the last converged increment). Case: `assets/verification/dnt_short.toml` (every mechanism on,
//! le = 0.5 mm, about 21 increments to the load drop). The signal is sent once `history.csv`
//! has 8 rows; the periodic checkpoint is written only after the first increment
//! (`--checkpoint-interval 1e9`), so a checkpoint at the last increment is the one the signal
//! wrote.
//! Tolerance: exact. Exit code 3; `termination` "stopped early: interrupted", `completed`
//! false; the checkpoint's increment count equals the summary's and the history's rows (at
//! least 8, fewer than the run's end); `validation.md` written; the run prints the `afem resume`
//! command for its folder; the resumed run exits 0 at
//! ultimate failure, its first k' history rows unchanged.
#![cfg(unix)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn afem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_afem"))
}

fn scratch() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("terminate_signal");
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn rows(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("history.csv"))
        .map(|t| t.lines().skip(1).map(str::to_string).collect())
        .unwrap_or_default()
}

/// Waits (polling every 20 ms, at most 10 min) until `dir/history.csv` has `n` rows while
/// `child` runs, then sends `child` SIGTERM.
fn terminate_after_rows(child: &mut std::process::Child, dir: &Path, n: usize) {
    let start = Instant::now();
    while rows(dir).len() < n {
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the process ended before {n} increments"
        );
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "{n} increments not reached in 10 min"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).expect("SIGTERM sent");
}

#[test]
fn sigterm_stops_at_the_last_increment_and_the_run_resumes() {
    let case = afem::source_root().join("assets/verification/dnt_short.toml");
    let out = scratch();
    let mut child = afem()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .args([
            "--threads",
            "1",
            "--quiet",
            "--no-rerun",
            "--checkpoint-interval",
            "1e9",
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("the binary starts");
    terminate_after_rows(&mut child, &out, 8);
    let output = child.wait_with_output().expect("the run ends");
    let status = output.status;
    assert_eq!(status.code(), Some(3), "exit code of a stopped run: {status:?}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains(&format!("`afem resume {}`", out.display())),
        "the run says how to go on: {stdout}"
    );

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary.json")).expect("json");
    assert_eq!(summary["termination"], "stopped early: interrupted");
    assert_eq!(summary["completed"].as_bool(), Some(false));
    let k = summary["increments"].as_u64().expect("increments") as usize;
    let stopped = rows(&out);
    assert_eq!(stopped.len(), k, "history rows = summary increments");
    assert!(k >= 8, "stopped after {k} increments");
    let ck = afem::checkpoint::read(&out).expect("the signal wrote the checkpoint");
    assert_eq!(ck.increments, k, "the checkpoint holds the last converged increment");
    assert!(out.join("validation.md").exists(), "validation table written");

    let status = afem()
        .arg("resume")
        .arg(&out)
        .args(["--threads", "1", "--quiet", "--no-rerun"])
        .status()
        .expect("resume runs");
    assert_eq!(status.code(), Some(0), "the resumed run reaches ultimate failure");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary.json")).expect("json");
    let end = summary["termination"].as_str().expect("termination");
    assert!(end.starts_with("ultimate failure"), "{end}");
    let all = rows(&out);
    assert!(all.len() > k, "the resumed run went on");
    // The stopped rows stay (the wall-time column included: they are not rewritten).
    assert_eq!(all[..k], stopped[..]);
    let _ = std::fs::remove_dir_all(&out);
}

/// A study sent SIGTERM (to its own process only, as `kill PID` does) starts no further variant
/// and stops the running one at its last converged increment: the study forwards the signal.
#[test]
fn sigterm_to_a_study_stops_its_running_variant() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("terminate_signal_study");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let case = afem::source_root().join("assets/verification/dnt_short.toml");
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        format!(
            "case = {:?}\nname = \"stopped\"\njobs = 1\nthreads = 1\n\n[[variants]]\nname = \"first\"\n\n[[variants]]\nname = \"second\"\n",
            case.to_str().expect("utf-8 path")
        ),
    )
    .expect("study written");
    let out = dir.join("out");
    let mut child = afem()
        .arg("study")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("the binary starts");
    terminate_after_rows(&mut child, &out.join("first"), 3);
    let status = child.wait().expect("the study ends");
    assert_eq!(
        status.code(),
        Some(3),
        "a study with a stopped variant exits 3: {status:?}"
    );
    let csv = std::fs::read_to_string(out.join("study.csv")).expect("study.csv written");
    let lines: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(lines.len(), 1, "only the first variant ran: {csv}");
    assert!(
        lines[0].starts_with("first,3,\"stopped early: interrupted\""),
        "{}",
        lines[0]
    );
    assert!(!out.join("second").exists(), "the second variant did not start");
    let ck = afem::checkpoint::read(&out.join("first")).expect("the variant wrote its checkpoint");
    assert_eq!(ck.increments, rows(&out.join("first")).len());
    let _ = std::fs::remove_dir_all(&dir);
}
