//! Results do not depend on the ECS's bookkeeping: the same case run in a world that holds extra
//! resources and extra archetypes (created before the first increment, through the
//! `run_case_with` hook a user would use) gives bit-identical histories.
//!
//! Reference: the standard "same input, same output bits". bevy_ecs 0.20 stores resources as
//! entities with their own archetypes, and a query visits archetypes in an order that depends on
//! every archetype created before it. Before the sums over elements ran in the stable
//! `AssemblyOrder`, writing the Rerun recording (one more resource) changed the 16th digit of the
//! DNT's energies from the first crack insertion on: the archetypes of the new cut elements and
//! segments were scattered in the other order. Tolerance: exact (every measure, bit for bit).
//!
//! Case: the DNT baseline at le = 0.4 mm to U = 0.3 mm in 15 increments (splits, transverse
//! cracks and delamination inserted; about 7 s per run, five runs).

use afem::config::CaseConfig;
use afem::resources::History;
use afem::run::{run_case, run_case_with, RunOptions};
use bevy_ecs::prelude::*;

#[derive(Resource)]
struct ExtraA(#[allow(dead_code)] f64);
#[derive(Resource)]
struct ExtraB(#[allow(dead_code)] Vec<u8>);
#[derive(Component)]
struct Probe(#[allow(dead_code)] u32);
#[derive(Component)]
struct Tag;

fn case() -> CaseConfig {
    let p = afem::source_root().join("assets/dnt_baseline.toml");
    let mut c = CaseConfig::load(&p).expect("case loads");
    c.mesh.element_size = 0.4;
    c.load.max_displacement = 0.3;
    c.load.increments = 15;
    c
}

/// Every measure of every row, as bits (wall time excluded).
fn fingerprint(world: &World) -> Vec<Vec<u64>> {
    world
        .resource::<History>()
        .rows
        .iter()
        .map(|r| {
            vec![
                r.applied_displacement_mm.to_bits(),
                r.nominal_stress_mpa.to_bits(),
                r.stored_energy_mj.to_bits(),
                r.dissipated_energy_mj.to_bits(),
                r.external_work_mj.to_bits(),
                r.crack_energy_mj.to_bits(),
                r.delamination_energy_mj.to_bits(),
                r.plastic_energy_mj.to_bits(),
                r.split_length_mm.to_bits(),
                r.delaminated_area_mm2.to_bits(),
                r.delamination_angle_deg.to_bits(),
                r.transverse_cracks as u64,
                r.cracks as u64,
                r.newton_iterations as u64,
            ]
        })
        .collect()
}

#[test]
fn extra_resources_and_archetypes_leave_the_results_unchanged() {
    let c = case();
    let plain = run_case(&c, &RunOptions::in_memory(1), |_| {}).expect("run");
    let a = fingerprint(&plain.world);
    let cracks = plain
        .world
        .resource::<History>()
        .rows
        .last()
        .map(|r| r.cracks)
        .unwrap_or(0);
    println!("{} rows, {cracks} cracks at the end", a.len());
    assert!(cracks > 0, "the case must insert cracks to test their archetypes");
    // One to four extra archetypes (each resource type is one), so that the ids of the
    // archetypes the run creates later (cut elements, segments, cracks) shift by 1 to 4.
    for extra in 1..=4 {
        let busy = run_case_with(
            &c,
            &RunOptions::in_memory(1),
            |world| {
                if extra >= 1 {
                    world.insert_resource(ExtraA(1.0));
                }
                if extra >= 2 {
                    world.insert_resource(ExtraB(vec![1, 2, 3]));
                }
                if extra >= 3 {
                    world.spawn(Probe(7));
                }
                if extra >= 4 {
                    world.spawn((Probe(9), Tag));
                }
            },
            |_| {},
        )
        .expect("run");
        let b = fingerprint(&busy.world);
        assert_eq!(a.len(), b.len(), "{extra} extra archetypes: row counts differ");
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "{extra} extra archetypes: row {} differs", k + 1);
        }
    }
}
