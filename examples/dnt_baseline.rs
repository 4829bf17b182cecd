//! The main job as a program: the double-notched [90/0]s E-glass/913 tension test, logged to Rerun.
//!
//! What it shows: loading `assets/dnt_baseline.toml`, running it through the library with all
//! mechanisms (A-FEM splits and transverse cracks, delamination, Ramberg–Osgood shear, fibre
//! rupture), watching each increment through the callback, and writing `history.csv`,
//! `summary.json` and `dnt_baseline.rrd` to `out/dnt_baseline_example/` (open it with
//! `rerun out/dnt_baseline_example/dnt_baseline.rrd`).
//!
//! Run: `cargo run --release --example dnt_baseline` (`AFEM_EXAMPLE_SHORT=1`: coarse mesh, first
//! part of the curve only).
//!
//! 1. load the case (optionally shortened);
//! 2. run it with output files and a per-increment callback;
//! 3. print the summary.

use std::path::PathBuf;

use afem::config::CaseConfig;
use afem::resources::Measures;
use afem::run::{run_case, RunOptions};

fn main() {
    // Step 1.
    let short = std::env::var_os("AFEM_EXAMPLE_SHORT").is_some();
    let root = afem::source_root();
    let mut case = CaseConfig::load(&root.join("assets/dnt_baseline.toml")).expect("case");
    if short {
        case.mesh.element_size = 0.4;
        case.load.max_displacement = 0.15;
        case.load.increments = 6;
    }
    // Step 2.
    let out = PathBuf::from("out/dnt_baseline_example");
    let opts = RunOptions {
        out_dir: Some(out.clone()),
        threads: 2,
        rerun: true,
        checkpoint_interval_s: None,
    };
    let o = run_case(&case, &opts, |w| {
        let m = w.resource::<Measures>();
        println!(
            "increment {:3}: U {:.4} mm, σ {:6.1} MPa, split {:5.2} mm, transverse cracks {:3}, delaminated {:.3} mm²",
            m.increment,
            m.applied_displacement_mm,
            m.nominal_stress_mpa,
            m.split_length_mm,
            m.transverse_cracks,
            m.delaminated_area_mm2
        );
    })
    .expect("run");
    // Step 3.
    println!(
        "{}: {} increments, peak {:.1} MPa, {}; wrote {}",
        o.summary.case,
        o.summary.increments,
        o.summary.peak_nominal_stress_mpa,
        o.summary.termination,
        out.display()
    );
}
