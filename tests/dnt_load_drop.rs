//! Ultimate failure of the double-notched [90/0]s laminate: the load drop after the peak is
//! computed, case `assets/verification/dnt_short.toml` (every mechanism on, reference calibration,
//! a 60 mm specimen at le = 0.5 mm so that it runs in about a minute).
//!
//! ```text
//!   quarter model, [90/0] half stack, U on x = 30 mm
//!
//!   y=10 ┌──────────────────────────────────────────────┐
//!        │\   90° ply: transverse cracks                 │
//!        │ > notch 5 mm, 60°   ─── split (0° ply) ───→    │ → U
//!   y=5  │/  ligament 5 mm: the 0° fibres rupture across it │
//!   y=0  └──────────────────────────────────────────────┘
//!       x=0 (notch plane)
//! ```
//!
//! References and tolerances:
//! * DESIGN.md 3.5: "the cascade of ruptures across the ligament is the ultimate failure", and
//!   DESIGN.md 5: the run stops at a configured drop below the peak. Asserted: the run ends by
//!   the load drop (`Termination::LoadDrop`, the last stress below `stop_load_fraction` of the
//!   peak) and the ruptured 0° elements sever the ligament: the union of their y extents covers
//!   [0, W/2 − a] = [0, 5] mm (to 1e-9 mm).
//! * The drop happens at the rupture displacement: every increment after the peak is a rupture
//!   step (ΔU_min, one smallest displacement step) or a relaxation step at fixed U, so the last U
//!   exceeds the peak's by at most ΔU_min (relative 1e-9).
//! * Without the rupture step and the relaxation (`relaxation_steps = 0`) a dissipation attempt
//!   that ruptures fibres is re-equilibrated at fixed U instead of rejected. That run follows the
//!   full one bit for bit at least up to the first such attempt, and in a later one (since the
//!   drag retry of dc4170e, which holds the fragments the cascade cuts off) it computes the drop
//!   within one increment: `Termination::LoadDrop`, every increment before the last shared with
//!   the full run bit for bit, its peak the last of them (measured:
//!   248.8 MPa, 19 increments, 7 drag retries, against the full run's 251.6 MPa after three more
//!   halvings of τ). Before the retry it stopped there, `UnstableRupture` or `NoConvergence`. So
//!   the rupture step is what brackets the rupture displacement within ΔU_min (1.1 % more
//!   strength here), no longer what makes the drop computable.
//! * With the rupture step available, a dissipation-controlled attempt that ruptures fibres is
//!   rejected in the round of its first ruptures (`attempts.csv`), not re-equilibrated at fixed
//!   U. Measured at the change: 5 such attempts, 116 Newton iterations
//!   in all (2 372 before the change); 1 781 Newton iterations in all the attempts of the run
//!   against 4 037, 29 s against 105 s (`afem run`, alone on the machine).
//! * `ruptures.csv` (the output file) against the ECS state: the ruptured elements of the
//!   `FibreRupture` components, each listed once, in the increment whose `fibre_ruptures` count
//!   (history.csv) includes it, with a triggering fibre strain above εf = 3.5 % (DESIGN.md 3.5),
//!   the releases summing to the booked `rupture_energy_mj` (relative 1e-9).
//! * Newton phases ended at a cycle (`solver.cycle_check`, `systems/solve.rs` `CycleWatch`): the
//!   run without the check follows the same path bit for bit (every history column but the
//!   iterations and the wall time). Measured: 4 phases ended, 72 iterations saved.
//! * Energy: |W − U − D − R|/W ≤ 1 % in every increment (DESIGN.md 5), the dynamic release R
//!   never negative and never falling (a step at held U does no work, so U + D cannot rise), and
//!   the booked rupture release positive.

use afem::components::{FibreRupture, PlyElement};
use afem::config::CaseConfig;
use afem::pipeline::Termination;
use afem::resources::{History, MeshGeometry};
use afem::run::{run_case, RunOptions};

fn case() -> CaseConfig {
    let p = afem::source_root().join("assets/verification/dnt_short.toml");
    CaseConfig::load(&p).expect("case loads")
}

#[test]
fn the_ligament_ruptures_and_the_load_drops() {
    let c = case();
    let du_min = c.load.max_displacement / c.load.increments as f64 * c.load.min_increment_fraction;
    let dir = std::env::temp_dir().join(format!("afem_dnt_load_drop_{}", std::process::id()));
    let opts = RunOptions::in_folder(dir.clone(), 1);
    let o = run_case(&c, &opts, |_| {}).expect("run");
    let world = &o.world;
    let rows = &world.resource::<History>().rows;
    let ipk = (0..rows.len()).fold(0, |b, i| {
        if rows[i].nominal_stress_mpa > rows[b].nominal_stress_mpa {
            i
        } else {
            b
        }
    });
    let (peak, u_peak) = (rows[ipk].nominal_stress_mpa, rows[ipk].applied_displacement_mm);
    let last = rows.last().unwrap();
    println!(
        "{:?}: {} rows, peak {peak:.2} MPa at U = {u_peak:.6} mm (row {ipk}), last {:.3} MPa at U = {:.6} mm, \
         {} ruptures; rupture release {:.3} mJ, dynamic release {:.3} mJ of W = {:.3} mJ; rupture steps {}, relaxation steps {}",
        o.termination,
        rows.len(),
        last.nominal_stress_mpa,
        last.applied_displacement_mm,
        last.fibre_ruptures,
        last.rupture_energy_mj,
        last.dynamic_release_mj,
        last.external_work_mj,
        o.summary.rupture_steps,
        o.summary.relaxation_steps
    );
    assert!(o.summary.rupture_steps > 0, "the drop needs a rupture step");
    assert_eq!(o.termination, Termination::LoadDrop);
    assert!(last.nominal_stress_mpa < c.load.stop_load_fraction * peak);
    assert!(
        last.applied_displacement_mm - u_peak <= du_min * (1.0 + 1e-9),
        "the drop took U from {u_peak} to {} mm, more than ΔU_min = {du_min} mm",
        last.applied_displacement_mm
    );

    // The ruptured 0° elements sever the ligament y ∈ [0, W/2 − a].
    let ligament = 0.5 * 20.0 - 5.0;
    let nodes = &world.resource::<MeshGeometry>().mesh.nodes;
    let mut spans: Vec<(f64, f64)> = Vec::new();
    let mut q = world.try_query::<(&PlyElement, &FibreRupture)>().expect("ply elements");
    for (el, fr) in q.iter(world) {
        if el.ply_index == 1 && fr.ruptured {
            let ys = el.nodes.map(|n| nodes[n][1]);
            let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            spans.push((lo, hi));
        }
    }
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut covered = 0.0f64;
    for (lo, hi) in &spans {
        if *lo <= covered + 1e-9 {
            covered = covered.max(*hi);
        }
    }
    assert!(
        covered >= ligament - 1e-9,
        "the ruptured 0° elements cover y ∈ [0, {covered}] mm of the ligament [0, {ligament}] mm"
    );

    // ruptures.csv lists every ruptured element once, in the increment that history.csv counts it
    // in, with the strain that triggered it (above εf = 3.5 %, DESIGN.md 3.5) and a release that
    // sums to the booked rupture energy.
    let text = std::fs::read_to_string(dir.join("ruptures.csv")).expect("ruptures.csv");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("increment,ply,quad,x_mm,y_mm,fibre_strain,released_mj")
    );
    let listed: Vec<(usize, usize, usize, f64, f64, f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().expect("number");
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                num(3),
                num(4),
                num(5),
                num(6),
            )
        })
        .collect();
    let mut ruptured: Vec<(usize, usize)> = {
        let mut q = world.try_query::<(&PlyElement, &FibreRupture)>().expect("ply elements");
        q.iter(world)
            .filter(|(_, fr)| fr.ruptured)
            .map(|(el, _)| (el.ply_index, el.quad))
            .collect()
    };
    ruptured.sort_unstable();
    let mut in_file: Vec<(usize, usize)> = listed.iter().map(|r| (r.1, r.2)).collect();
    in_file.sort_unstable();
    assert_eq!(in_file, ruptured, "ruptures.csv against the FibreRupture components");
    for (k, r) in rows.iter().enumerate() {
        let n = listed.iter().filter(|l| l.0 <= k + 1).count();
        assert_eq!(
            n,
            r.fibre_ruptures,
            "row {k}: ruptures listed up to increment {}",
            k + 1
        );
    }
    for l in &listed {
        assert!(l.5 > 0.035, "{l:?}: ruptured below the rupture strain");
    }
    let released: f64 = listed.iter().map(|l| l.6).sum();
    assert!(
        (released - last.rupture_energy_mj).abs() <= 1e-9 * last.rupture_energy_mj,
        "released {released} mJ against the booked {} mJ",
        last.rupture_energy_mj
    );
    println!("first ruptures: {:?}", &listed[..listed.len().min(3)]);

    // attempts.csv: under dissipation control with the rupture step available, an attempt that
    // ruptures fibres is rejected in the damage round of its first ruptures (the cascade is left
    // to the rupture step), and the cascade is taken by a rupture step.
    let text = std::fs::read_to_string(dir.join("attempts.csv")).expect("attempts.csv");
    let attempts: Vec<Vec<String>> = text
        .lines()
        .skip(1)
        .map(|l| l.splitn(11, ',').map(str::to_string).collect())
        .collect();
    let with_ruptures: Vec<&Vec<String>> = attempts
        .iter()
        .filter(|a| a[1] == "dissipation" && a[9].parse::<usize>().unwrap() > 0)
        .collect();
    assert!(
        !with_ruptures.is_empty(),
        "the loading reached the rupture strain under dissipation control"
    );
    for a in &with_ruptures {
        assert_eq!(a[5], "false", "{a:?}");
        assert!(a[10].contains("rejected"), "{a:?}");
    }
    assert!(attempts.iter().any(|a| a[1] == "rupture" && a[5] == "true"));
    println!(
        "{} dissipation attempts rejected at their first ruptures, {} Newton iterations in them",
        with_ruptures.len(),
        with_ruptures
            .iter()
            .map(|a| a[8].parse::<usize>().unwrap())
            .sum::<usize>()
    );
    let _ = std::fs::remove_dir_all(&dir);

    // Energy.
    for (k, r) in rows.iter().enumerate() {
        assert!(
            r.energy_balance_error <= 0.01,
            "row {k}: balance {}",
            r.energy_balance_error
        );
        assert!(r.dynamic_release_mj >= -1e-12 * r.external_work_mj.abs(), "row {k}");
        if k > 0 {
            assert!(rows[k - 1].dynamic_release_mj <= r.dynamic_release_mj + 1e-12 * r.external_work_mj);
        }
    }
    assert!(last.rupture_energy_mj > 0.0);

    let strip = |r: &afem::resources::Measures| {
        let mut r = r.clone();
        r.newton_iterations = 0;
        r.wall_time_s = 0.0;
        afem::output::history_row(&r, 0)
    };

    // Without the rupture step and the relaxation (`relaxation_steps = 0`) a dissipation attempt
    // that ruptures fibres is not rejected but re-equilibrated at fixed U. The bare run follows
    // the full one bit for bit at least up to the first such attempt (the full run rejects it and
    // halves τ; measured: the bare run's attempt failed there too, and the halved τ gave the same
    // increment). In a later such attempt the cascade runs round by round at fixed U, and since
    // the drag retry (`systems::solve::newton_with_fallback`) it converges: the bare run ends by
    // the load drop in its last increment, every earlier one shared with the full run, the last
    // of them its peak. Before the retry its Newton phases ran away and it stopped where the
    // full run first held U ("unstable rupture" or "no convergence").
    let first_rupture_attempt: usize = attempts
        .iter()
        .find(|a| a[5] == "false" && a.iter().any(|f| f.contains("fibre ruptures under dissipation control")))
        .map(|a| a[0].parse().unwrap())
        .expect("the full run rejected an attempt that ruptured fibres");
    let mut bare = c.clone();
    bare.solver.relaxation_steps = 0;
    let o2 = run_case(&bare, &RunOptions::in_memory(1), |_| {}).expect("run");
    let rows2 = &o2.world.resource::<History>().rows;
    println!(
        "without the rupture step: {:?}, {} increments, peak {} MPa, {} drag retries (full run: first \
         rupture attempt in increment {first_rupture_attempt}, peak {peak} MPa)",
        o2.termination,
        rows2.len(),
        o2.summary.peak_nominal_stress_mpa,
        o2.summary.drag_retries
    );
    let shared = rows2.len() - 1;
    assert!(
        shared >= first_rupture_attempt - 1,
        "the bare run left before the first rupture attempt"
    );
    for (k, (a, b)) in rows.iter().zip(rows2).take(shared).enumerate() {
        assert_eq!(strip(a), strip(b), "row {k}: the bare run left the full run's path");
    }
    assert_eq!(
        o2.termination,
        Termination::LoadDrop,
        "the bare run ended {:?}",
        o2.termination
    );
    let last2 = rows2.last().unwrap();
    assert!(last2.fibre_ruptures > 0 && last2.nominal_stress_mpa < c.load.stop_load_fraction * peak);
    assert_eq!(
        o2.summary.peak_nominal_stress_mpa,
        rows[shared - 1].nominal_stress_mpa,
        "the bare run's peak is the last shared increment"
    );
    assert!(o2.summary.peak_nominal_stress_mpa <= peak);
    assert!(
        o2.summary.drag_retries > 0,
        "the fixed-U cascade converged without the drag retry"
    );
    for r in rows2 {
        assert!(
            r.energy_balance_error <= 0.01,
            "bare run, increment {}: {}",
            r.increment,
            r.energy_balance_error
        );
    }

    // Without the cycle check (`solver.cycle_check = false`) the same path, bit for bit: every
    // history column but the iterations and the wall time; the check only ends Newton phases
    // that cycle to their limit, and it counts what it saved.
    let mut full = c.clone();
    full.solver.cycle_check = false;
    let o3 = run_case(&full, &RunOptions::in_memory(1), |_| {}).expect("run");
    let rows3 = &o3.world.resource::<History>().rows;
    assert_eq!(o3.termination, o.termination);
    assert_eq!(rows3.len(), rows.len());
    for (k, (a, b)) in rows.iter().zip(rows3).enumerate() {
        assert_eq!(strip(a), strip(b), "row {k}: the path moved with the cycle check");
    }
    println!(
        "cycle check: {} phases ended, {} iterations saved; {} against {} iterations in converged increments",
        o.summary.cycles_ended,
        o.summary.cycle_iterations_saved,
        o.summary.newton_iterations,
        o3.summary.newton_iterations
    );
    assert_eq!(o3.summary.cycles_ended, 0);
    // The extrapolated secant steps (`solver.secant_extrapolation`, default 20) are exercised
    // on this case: its secant phases converge linearly (measured at build 51516c9: 379 steps
    // kept over the run).
    assert!(o.summary.secant_extrapolations > 0);
    println!("secant steps extrapolated: {}", o.summary.secant_extrapolations);
    assert!(o.summary.cycles_ended > 0, "this case has cycling phases (measured: 4)");
}
