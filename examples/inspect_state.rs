//! Inspecting per-entity state after a run: cracks, their elements, ghost-node sets, segments.
//!
//! What it shows: `run_case` returns the bevy `World`; every physical object is an entity whose
//! components can be queried — crack instances (kind, ply, ordered elements, tips), their
//! ghost-node sets (which ghosts are tied at tips, which have their own dofs), the cohesive
//! segments (opening, damage) and the interface damage under the split.
//!
//! Run: `cargo run --release --example inspect_state` (set `AFEM_EXAMPLE_SHORT=1` for a quick run),
//! or `cargo run --release --example inspect_state -- OUT_DIR` to inspect the state saved in the
//! `checkpoint.bin` of a stopped run (or of one that reached U_max) instead of running.
//!
//! 1. run the DNT baseline on a coarse mesh until a split and transverse cracks exist (or rebuild
//!    the world of a checkpoint: `afem::checkpoint::world_from`);
//! 2. list the crack instances with their elements and tips;
//! 3. summarise each crack's ghost-node set;
//! 4. print the most damaged cohesive segments and the delamination measures.

use afem::components::{CohesiveSegment, CrackInstance, GhostNodeSet, SegmentPoints};
use afem::config::CaseConfig;
use afem::resources::History;
use afem::run::{run_case, RunOptions};

fn main() {
    // Step 1: a short DNT run, or the world saved in a run's checkpoint.
    let mut world = if let Some(dir) = std::env::args_os().nth(1) {
        let dir = std::path::PathBuf::from(dir);
        let ck = match afem::checkpoint::read(&dir) {
            Ok(ck) => ck,
            Err(e) => {
                eprintln!("inspect_state: {e}");
                std::process::exit(2);
            }
        };
        println!("the state of {} after increment {}", dir.display(), ck.increments);
        afem::checkpoint::world_from(&ck, 2).unwrap_or_else(|e| {
            eprintln!("inspect_state: {e}");
            std::process::exit(2);
        })
    } else {
        let short = std::env::var_os("AFEM_EXAMPLE_SHORT").is_some();
        let path = afem::source_root().join("assets/dnt_baseline.toml");
        let mut case = CaseConfig::load(&path).expect("case");
        case.mesh.element_size = if short { 0.4 } else { 0.2 };
        case.load.max_displacement = 0.25;
        case.load.increments = if short { 8 } else { 12 };
        run_case(&case, &RunOptions::in_memory(2), |_| {}).expect("run").world
    };
    let w = &mut world;

    // Step 2: crack instances.
    let mut q = w.query::<(bevy_ecs::entity::Entity, &CrackInstance)>();
    let cracks: Vec<_> = q.iter(w).map(|(e, c)| (e, c.clone())).collect();
    println!("{} crack instances", cracks.len());
    for (e, c) in &cracks {
        println!(
            "  crack {e:?}: {:?} in ply {}, {} elements (quads {:?}), born at increment {}, tips at ({:.3}, {:.3}) and ({:.3}, {:.3}); open ends: {}",
            c.kind,
            c.ply_index,
            c.elements.len(),
            c.quads,
            c.born_increment,
            c.tips[0].point[0],
            c.tips[0].point[1],
            c.tips[1].point[0],
            c.tips[1].point[1],
            c.tips.iter().filter(|t| t.neighbour.is_none()).count()
        );
        // Step 3: its ghost-node set.
        if let Some(g) = w.get::<GhostNodeSet>(c.ghosts) {
            let tied = g.nodes.values().filter(|n| n.dofs.is_none()).count();
            println!(
                "    ghost-node set: {} nodes, {} tied at tip edges, {} with their own dofs",
                g.nodes.len(),
                tied,
                g.nodes.len() - tied
            );
        }
    }

    // Step 4: segments and delamination.
    let mut qs = w.query::<(&CohesiveSegment, &SegmentPoints)>();
    let mut segs: Vec<_> = qs
        .iter(w)
        .map(|(s, p)| {
            let d = p.out.iter().map(|o| o.damage).fold(0.0, f64::max);
            let open = p.out.iter().map(|o| o.separation[0]).fold(0.0, f64::max);
            (d, open, s.ply_index, s.a, s.b)
        })
        .collect();
    segs.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
    println!("most damaged cohesive segments (D, opening mm, ply, end points):");
    for s in segs.iter().take(5) {
        println!(
            "  D {:.3}, δn {:.2e}, ply {}, ({:.2}, {:.2})–({:.2}, {:.2})",
            s.0, s.1, s.2, s.3[0], s.3[1], s.4[0], s.4[1]
        );
    }
    let h = w.resource::<History>();
    if let Some(r) = h.rows.last() {
        println!(
            "at σ = {:.1} MPa: split {:.2} mm, {} transverse cracks, delaminated {:.3} mm² (process zone {:.3} mm²), energy balance error {:.1e}",
            r.nominal_stress_mpa, r.split_length_mm, r.transverse_cracks, r.delaminated_area_mm2, r.process_zone_area_mm2, r.energy_balance_error
        );
    }
}
