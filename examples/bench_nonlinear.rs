//! Benchmark of the nonlinear solver and of augmentation (issues: cohesive/Newton, A-FEM).
//!
//! Runs, and prints one CSV row each:
//! * `cut_ply`: `assets/verification/cut_ply_delamination.toml` (delamination of a cut 90° ply);
//! * `dnt_delamination`: the DNT baseline with delamination only (no cracking, linear shear, no rupture);
//! * `dnt_all`: the DNT baseline with every mechanism (A-FEM cracking included), shortened.
//!
//! Figures: increments, Newton iterations (total, mean per increment), time per iteration split
//! into element kernels / scatter / numeric factorization / solve, symbolic analyses, augmentation
//! rounds and insertions with the time spent inserting, wall time and peak memory.
//!
//! Run: `cargo run --release --example bench_nonlinear -- [--short]` (`--short` for CI).
//!
//! 1. load each case and apply the variant's switches;
//! 2. run it in process without output files;
//! 3. print the counters and stage timers.

use afem::config::CaseConfig;
use afem::resources::{GlobalSystem, History, StageTimers};
use afem::run::{peak_rss_mib, run_case, RunOptions};

fn main() {
    let short = std::env::args().any(|a| a == "--short");
    let root = afem::source_root();
    println!("case,increments,newton_iterations,mean_iterations,ms_per_iteration,elements_ms,scatter_ms,numeric_ms,solve_ms,symbolic_analyses,pattern_builds,augment_rounds,insertions,augment_s,termination,wall_s,peak_rss_mib");
    let variants: [(&str, &str); 3] = [
        ("cut_ply", "assets/verification/cut_ply_delamination.toml"),
        ("dnt_delamination", "assets/dnt_baseline.toml"),
        ("dnt_all", "assets/dnt_baseline.toml"),
    ];
    for (name, file) in variants {
        let mut case = CaseConfig::load(&root.join(file)).expect("case");
        match name {
            "dnt_delamination" => {
                case.mechanisms.intra_ply_cracking = false;
                case.mechanisms.shear_nonlinearity = false;
                case.mechanisms.fibre_rupture = false;
            }
            "dnt_all" => {
                case.load.max_displacement = if short { 0.2 } else { 0.3 };
                case.load.increments = if short { 10 } else { 15 };
            }
            _ => {}
        }
        if short {
            case.mesh.element_size = case.mesh.element_size.max(0.4);
            if name == "cut_ply" {
                case.load.max_displacement *= 0.3;
                case.load.increments = (case.load.increments / 3).max(1);
            }
        }
        let opts = RunOptions::in_memory(2);
        let o = run_case(&case, &opts, |_| {}).expect("run");
        let w = &o.world;
        let t = *w.resource::<StageTimers>();
        let h = w.resource::<History>();
        let sys = w.resource::<GlobalSystem>();
        let iters: usize = h.rows.iter().map(|r| r.newton_iterations).sum();
        let incs = h.rows.len().max(1);
        let log = w.get_resource::<afem::systems::crack::CrackLog>();
        let (rounds, ins, aug) = log
            .map(|l| (l.rounds, l.insertions.len(), l.time_s))
            .unwrap_or((0, 0, 0.0));
        let per = |x: f64| 1e3 * x / iters.max(1) as f64;
        println!(
            "{name},{},{iters},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{},{},{rounds},{ins},{aug:.3},\"{}\",{:.2},{:.0}",
            h.rows.len(),
            iters as f64 / incs as f64,
            per(t.elements + t.scatter + t.numeric + t.solve),
            per(t.elements),
            per(t.scatter),
            per(t.numeric),
            per(t.solve),
            sys.counters.symbolic_analyses,
            sys.pattern_builds,
            o.summary.termination,
            o.summary.wall_time_s,
            peak_rss_mib()
        );
    }
}
