use afem::config::CaseConfig;
use afem::resources::History;
use afem::run::{run_case, RunOptions};
use std::path::Path;

#[test]
fn scratch() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/verification/cut_ply_delamination.toml");
    let nxs: Vec<usize> = std::env::var("NXS")
        .unwrap_or("400".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    for nx in nxs {
        let mut case = CaseConfig::load(&path).unwrap();
        case.mesh.nx = Some(nx);
        if let Ok(n) = std::env::var("INC") {
            case.load.increments = n.parse().unwrap();
        }
        if let Ok(n) = std::env::var("MAXIT") {
            case.solver.max_iterations = n.parse().unwrap();
        }
        case.validate().unwrap();
        let t0 = std::time::Instant::now();
        let out = run_case(
            &case,
            &RunOptions {
                out_dir: None,
                threads: 1,
                rerun: false,
            },
            |_| {},
        )
        .unwrap();
        let h = out.world.resource::<History>();
        println!(
            "nx {nx}: {:?} {} incs, {:.2}s, iters {}, maxbal {:e}",
            out.termination,
            h.rows.len(),
            t0.elapsed().as_secs_f64(),
            out.summary.newton_iterations,
            out.summary.max_energy_balance_error
        );
        let verbose = std::env::var("V").is_ok();
        for (i, r) in h.rows.iter().enumerate() {
            if verbose || i % 10 == 0 {
                println!("{:4} U {:.5} F {:9.4} A {:.4} pz {:.4} Ed {:.5} W {:.5} S {:.5} bal {:.2e} it {}", r.increment, r.applied_displacement_mm, r.reaction_force_n, r.delaminated_area_mm2, r.process_zone_area_mm2, r.delamination_energy_mj, r.external_work_mj, r.stored_energy_mj, r.energy_balance_error, r.newton_iterations);
            }
        }
    }
}

#[test]
fn energy_debug() {
    use afem::components::*;
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/verification/cut_ply_delamination.toml");
    let mut case = CaseConfig::load(&path).unwrap();
    case.mesh.nx = Some(20);
    case.load.max_displacement = 0.01;
    case.load.increments = 1;
    case.validate().unwrap();
    let mut out = run_case(
        &case,
        &RunOptions {
            out_dir: None,
            threads: 1,
            rerun: false,
        },
        |_| {},
    )
    .unwrap();
    let w = &mut out.world;
    let mut q = w.query::<(&PlyElement, &PlyIntegration, &EnergyState)>();
    let mut tot = 0.0;
    for (e, ip, en) in q.iter(w) {
        tot += en.stored;
        if e.quad < 2 {
            println!(
                "ply {} quad {} stored {:e} strain {:?} stress {:?}",
                e.ply_index, e.quad, en.stored, ip.trial[0].strain, ip.trial[0].stress
            );
        }
    }
    let mut q2 = w.query::<(&InterfaceElement, &EnergyState)>();
    let mut ti = 0.0;
    for (_, en) in q2.iter(w) {
        ti += en.stored;
    }
    let h = w.resource::<History>();
    println!("ply stored {tot:e} iface {ti:e} row {:?}", h.rows[0]);
}
