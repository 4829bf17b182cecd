//! Benchmark of the elastic DNT system (issue: foundation performance).
//!
//! Builds the DNT quarter model of `assets/dnt_baseline.toml` with every damage mechanism off, at
//! le = 0.2 and 0.1 mm (or the sizes given as arguments), and prints: dofs, non-zeros, pattern
//! build, symbolic analysis, assembly (element kernels + scatter, median of 5), numeric LDLᵀ
//! factorization and triangular solve (median of 5 each) as the run does them (two domains and a
//! separator, `src/domains.rs`, where the system splits; the separator's dof count) and on the
//! whole matrix, one full elastic increment, and peak resident memory.
//!
//! Run: `cargo run --release --example bench_elastic -- [--threads N] [le ...]`
//!
//! 1. load the case and switch the mechanisms off;
//! 2. build the world (entities, dof map);
//! 3. run the Newton schedule once (pattern, slots, symbolic analysis, first assembly);
//! 4. time repeated assemblies, factorizations and solves (two domains, then the whole matrix);
//! 5. time one elastic increment through the whole pipeline.

use std::time::Instant;

use afem::config::CaseConfig;
use afem::model::build_world;
use afem::pipeline::{run_load_steps, NewtonIteration, TangentAssembly};
use afem::resources::{GlobalSystem, StageTimers};
use afem::run::peak_rss_mib;
use afem::solver::LinearSolver;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let mut threads = 2;
    let mut sizes = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--threads" {
            threads = args.next().and_then(|v| v.parse().ok()).unwrap_or(2);
        } else if let Ok(h) = a.parse::<f64>() {
            sizes.push(h);
        }
    }
    if sizes.is_empty() {
        sizes = vec![0.2, 0.1];
    }
    let path = afem::source_root().join("assets/dnt_baseline.toml");
    println!("threads {threads}");
    println!(
        "le_mm,dofs,free_dofs,nnz,pattern_s,symbolic_s,assembly_s,separator_dofs,numeric_s,solve_s,numeric_whole_s,solve_whole_s,increment_s,peak_rss_mib"
    );
    for h in sizes {
        // 1. case
        let mut case = CaseConfig::load(&path).expect("baseline case");
        case.mesh.element_size = h;
        case.mechanisms.delamination = false;
        case.mechanisms.intra_ply_cracking = false;
        case.mechanisms.shear_nonlinearity = false;
        case.mechanisms.fibre_rupture = false;
        case.load.increments = 1;
        case.load.max_displacement = 0.02;
        // 2. world
        let (mut world, report) = build_world(&case, threads).expect("model");
        // 3. first Newton schedule run: pattern + symbolic + assembly
        world.run_schedule(NewtonIteration);
        let t = *world.resource::<StageTimers>();
        let nnz = world.resource::<GlobalSystem>().pattern.nnz_full();
        // 4. assembly, factorization, solve
        let mut asm = Vec::new();
        for _ in 0..5 {
            let t0 = Instant::now();
            world.run_schedule(NewtonIteration);
            world.run_schedule(TangentAssembly);
            asm.push(t0.elapsed().as_secs_f64());
        }
        let time = |solver: &mut LinearSolver, values: &[f64]| {
            let (mut numeric, mut solve) = (Vec::new(), Vec::new());
            for _ in 0..5 {
                let t0 = Instant::now();
                solver.factorize(values).expect("factorize");
                numeric.push(t0.elapsed().as_secs_f64());
                let mut b = vec![1.0; solver.n()];
                let t1 = Instant::now();
                solver.solve(values, &mut b).expect("solve");
                solve.push(t1.elapsed().as_secs_f64());
            }
            (median(numeric), median(solve))
        };
        let (separator, (numeric, solve), (numeric_whole, solve_whole)) = {
            let mut sys = world.resource_mut::<GlobalSystem>();
            let sys = &mut *sys;
            let solver = sys.solver.as_mut().expect("solver");
            let separator = solver.split().map_or(0, |s| s.0);
            let split = time(solver, &sys.values);
            let mut whole = LinearSolver::new(&sys.pattern, Default::default()).expect("symbolic");
            (separator, split, time(&mut whole, &sys.values))
        };
        // 5. one elastic increment through the pipeline (predictor + check iteration)
        let t0 = Instant::now();
        let _ = run_load_steps(&mut world, |_| {});
        let inc = t0.elapsed().as_secs_f64();
        println!(
            "{h},{},{},{nnz},{:.4},{:.4},{:.4},{separator},{:.4},{:.4},{:.4},{:.4},{:.4},{:.0}",
            report.dofs,
            report.free_dofs,
            t.pattern,
            t.symbolic,
            median(asm),
            numeric,
            solve,
            numeric_whole,
            solve_whole,
            inc,
            peak_rss_mib()
        );
    }
}
