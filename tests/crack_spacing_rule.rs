//! DESIGN.md 3.3's minimum-spacing rule ("no crack may enter an element that shares a node with
//! an element cut by a different crack instance of the same ply") and its study switch
//! `cracking.block_growth` (README "Mesh: the fine case"): true, the default, applies the
//! rule to a crack tip's continuation too; false applies it to new cracks only.
//!
//! ```text
//!   ║ ║          two crack instances of one ply; the element · ahead of the right one's tip
//!   ║ ║          shares a node with an element of the left one: with the rule on growth the
//!   ║ ·          right crack stops there, without it it grows on (new cracks keep the rule)
//!   ║
//! ```
//!
//! Case: the main job (`assets/dnt_baseline.toml`) to U = 0.32 mm (16 increments, U_max = 0.32
//! mm, so its viscous pseudo-time step and path are not the main job's). Measured at commit time:
//! the crack logs part in increment 8, and without the rule on growth 18 pairs of cut elements of
//! different cracks share a node at U = 0.32 mm, all in the 90° ply (transverse cracks), none in
//! the 0° ply. Exact assertions (definitions, no tolerance):
//! * with the rule on growth no two cut elements of different cracks of one ply share a node;
//! * without it some do, and in every such pair the element inserted later continued a crack
//!   that already existed (new cracks still keep the rule);
//! * the two runs are the same bit for bit (U, stress, split, dissipation of every increment)
//!   before the increment of the first insertion that differs.

use std::collections::BTreeMap;

use afem::components::CrackInstance;
use afem::config::CaseConfig;
use afem::resources::{History, Topology};
use afem::run::{run_case, RunOptions, RunOutcome};
use afem::systems::crack::CrackLog;

fn run(block_growth: bool) -> RunOutcome {
    let path = afem::source_root().join("assets/dnt_baseline.toml");
    let mut case = CaseConfig::load(&path).unwrap();
    case.load.max_displacement = 0.32;
    case.load.increments = 16;
    case.cracking.block_growth = block_growth;
    let o = run_case(&case, &RunOptions::in_memory(2), |_| {}).unwrap();
    assert!(o.termination.is_success(), "{:?}", o.termination);
    o
}

/// Pairs (earlier quad, later quad, ply) of cut elements of different cracks sharing a node,
/// the order that of their insertion.
fn adjacent_pairs(o: &mut RunOutcome) -> Vec<(usize, usize, usize)> {
    let owner: BTreeMap<(usize, usize), bevy_ecs::entity::Entity> = {
        let mut q = o.world.query::<(bevy_ecs::entity::Entity, &CrackInstance)>();
        q.iter(&o.world)
            .flat_map(|(e, c)| c.quads.iter().map(move |&quad| ((c.ply_index, quad), e)))
            .collect()
    };
    let log = o.world.resource::<CrackLog>();
    let order: BTreeMap<(usize, usize), usize> = log
        .insertions
        .iter()
        .enumerate()
        .map(|(i, &(_, ply, quad, _, _))| ((ply, quad), i))
        .collect();
    let topo = o.world.resource::<Topology>();
    let mut pairs = Vec::new();
    for (&(ply, quad), &crack) in &owner {
        for &nb in &topo.node_neighbours[quad] {
            if let Some(&other) = owner.get(&(ply, nb)) {
                if other != crack && order[&(ply, quad)] < order[&(ply, nb)] {
                    pairs.push((quad, nb, ply));
                }
            }
        }
    }
    pairs
}

#[test]
fn the_spacing_rule_on_growth_holds_a_tip_back_and_new_cracks_keep_it() {
    let mut on = run(true);
    let mut off = run(false);

    assert!(
        adjacent_pairs(&mut on).is_empty(),
        "with the rule on growth, different cracks never share a node"
    );
    let pairs = adjacent_pairs(&mut off);
    println!(
        "without the rule on growth: {} adjacent pairs of different cracks, {} of them in the 0° ply (quads {:?})",
        pairs.len(),
        pairs.iter().filter(|p| p.2 == 1).count(),
        pairs.iter().map(|p| (p.2, p.0, p.1)).collect::<Vec<_>>()
    );
    assert!(!pairs.is_empty(), "a continuation the rule would have blocked");
    // The later element of each pair continued a crack that was already there: its crack entity
    // (as logged at its insertion) had an earlier insertion.
    let log = off.world.resource::<CrackLog>().clone();
    for &(_, later, ply) in &pairs {
        let i = log
            .insertions
            .iter()
            .position(|&(_, p, q, _, _)| p == ply && q == later)
            .unwrap();
        let crack = log.insertions[i].3;
        assert!(
            log.insertions[..i].iter().any(|&(_, _, _, c, _)| c == crack),
            "quad {later} of ply {ply} started a new crack next to another one"
        );
    }

    // Identical up to the increment of the first insertion that differs.
    let log_on = on.world.resource::<CrackLog>().clone();
    let key = |l: &CrackLog, i: usize| l.insertions.get(i).map(|&(inc, p, q, _, _)| (inc, p, q));
    let first = (0..).find(|&i| key(&log_on, i) != key(&log, i)).unwrap();
    let k = key(&log_on, first)
        .into_iter()
        .chain(key(&log, first))
        .map(|(inc, _, _)| inc)
        .min()
        .expect("the crack logs part by U = 0.32 mm");
    let (h_on, h_off) = (on.world.resource::<History>(), off.world.resource::<History>());
    assert!(
        k >= 2 && k <= h_on.rows.len(),
        "first differing insertion in increment {k}"
    );
    for i in 0..k - 1 {
        let (a, b) = (&h_on.rows[i], &h_off.rows[i]);
        for (x, y) in [
            (a.applied_displacement_mm, b.applied_displacement_mm),
            (a.nominal_stress_mpa, b.nominal_stress_mpa),
            (a.split_length_mm, b.split_length_mm),
            (a.dissipated_energy_mj, b.dissipated_energy_mj),
        ] {
            assert_eq!(x.to_bits(), y.to_bits(), "increment {}", i + 1);
        }
    }
    println!("first differing insertion in increment {k}");
}
