//! Consistency of the A-FEM crack state after a small DNT run (DESIGN.md 3.3 rules, 5.1 split
//! length; `assets/dnt_baseline.toml` with le = 0.4 mm, 10 increments to U = 0.25 mm, all
//! mechanisms on: a split from the notch tip and several transverse cracks exist, checked first
//! with the CrackLog).
//!
//! Reference: the rules of DESIGN.md 3.3 as implemented in systems/crack.rs (placement, ghost-node
//! sets shared along a crack, ties at tip edges, one crack per element and the blocking rule,
//! interfaces over cut elements on the overlay of the partitions) and the split-length definition
//! of 5.1. Every check is exact bookkeeping (indices, entity links) except the geometric ones:
//! points on edges / crack continuity 1e-9 mm, parent points inside [−1, 1]² with 1e-9, quadrature
//! weights 1e-10 relative, split length 1e-12 mm; energy balance ≤ 1 % on every increment.
//!
//! `split_tip_state_is_the_element_the_split_enters_next` (same run): the `split_tip_*` measures
//! are those of the uncut 0° element across the split's far tip, on the split's line; after the
//! damage loop of DESIGN 3.3 it does not qualify (f < 1); its averages satisfy the additive
//! split of Ramberg–Osgood (DESIGN 3.4), |γ12| = |τ12|/G12 + γp, to 1e-9 relative (every point
//! of the element shears one way); the at-tip stress is the growth check's extrapolated one; and
//! the history row holds the same numbers, bit for bit.
//!
//! Also: `ghosts_inherit_dirichlet_only_on_cut_boundary_edges` (same run; regression for a bug this
//! file found, fixed in 7397f53) and `reaction_includes_ghosts_on_the_loaded_end` (a 45° strip
//! whose crack crosses the loaded end: the reaction must include the ghosts' share, a bug found
//! here and fixed in 7695145; tolerance 1e-9 on F, 1e-6 on equilibrium in x).
#![allow(clippy::needless_range_loop)] // loops over the two components of parallel dof arrays

use std::collections::{BTreeMap, BTreeSet};

use afem::components::*;
use afem::config::CaseConfig;
use afem::cut::{jacobian_det, polygon_area};
use afem::element::shape;
use afem::resources::{Dofs, History, MeshGeometry, Topology};
use afem::run::{run_case, RunOptions};
use afem::systems::crack::CrackLog;
use afem::systems::measure::crack_measures;
use bevy_ecs::prelude::*;

fn map(xy: &[[f64; 2]; 4], xi: f64, eta: f64) -> [f64; 2] {
    let n = shape(xi, eta);
    let mut p = [0.0; 2];
    for a in 0..4 {
        p[0] += n[a] * xy[a][0];
        p[1] += n[a] * xy[a][1];
    }
    p
}

fn dist_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let e = [b[0] - a[0], b[1] - a[1]];
    let t = (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / (e[0] * e[0] + e[1] * e[1])).clamp(0.0, 1.0);
    (p[0] - a[0] - t * e[0]).hypot(p[1] - a[1] - t * e[1])
}

/// Strictly inside (margin `tol`) a convex polygon of either orientation.
fn inside(poly: &[[f64; 2]], p: [f64; 2], tol: f64) -> bool {
    let sgn = polygon_area(poly).signum();
    let n = poly.len();
    (0..n).all(|i| {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        sgn * ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])) / len > tol
    })
}

fn run_dnt() -> (CaseConfig, World, f64) {
    let path = afem::source_root().join("assets/dnt_baseline.toml");
    let mut case = CaseConfig::load(&path).expect("case");
    case.mesh.element_size = 0.4;
    case.load.max_displacement = 0.25;
    case.load.increments = 10;
    case.output.rerun = false;
    let t0 = std::time::Instant::now();
    let out = run_case(&case, &RunOptions::in_memory(1), |_| {}).expect("run");
    let secs = t0.elapsed().as_secs_f64();
    assert!(out.termination.is_success(), "{:?}", out.termination);
    (case, out.world, secs)
}

#[test]
fn split_tip_state_is_the_element_the_split_enters_next() {
    let (case, mut w, _) = run_dnt();
    let cm = crack_measures(&mut w);
    let tip = cm.split_tip.expect("the run has a split with a tip inside the mesh");
    let mesh = w.resource::<MeshGeometry>().clone();
    let ytip = mesh.mesh.nodes[mesh.mesh.sets.notch_tip.expect("DNT notch tip")][1];
    // The element: in the 0° ply, uncut, ahead of the split's end and on its line.
    let mut q = w.query::<(&PlyElement, Option<&CutElement>, &ElementAverage, &InitiationIndex)>();
    let zero = case.plies.iter().position(|p| p.angle_deg == 0.0).expect("0° ply");
    let (el, cut, avg, f) = q
        .iter(&w)
        .find(|(el, ..)| el.ply_index == zero && el.quad == tip.quad)
        .map(|(el, c, a, f)| (el.clone(), c.is_some(), *a, *f))
        .expect("the split-tip element is a 0° ply element");
    assert!(!cut, "the split-tip element is uncut");
    // Across the split's far tip: the tip's exit point (at x = the split length) lies on an
    // edge of the element.
    let notch = mesh.mesh.sets.notch_tip.expect("DNT notch tip");
    let mut cq = w.query::<&CrackInstance>();
    let split = cq
        .iter(&w)
        .find(|c| c.kind == CrackKind::Splitting && c.quads.iter().any(|&k| mesh.mesh.quads[k].contains(&notch)))
        .expect("the split from the notch tip")
        .clone();
    let far = split
        .tips
        .iter()
        .max_by(|a, b| a.point[0].total_cmp(&b.point[0]))
        .expect("two tips");
    assert_eq!(far.neighbour, Some(tip.quad), "the element across the far tip");
    assert!(
        (far.point[0] - cm.split_length).abs() < 1e-12,
        "the far tip ends the split"
    );
    let xy = el.nodes.map(|n| mesh.mesh.nodes[n]);
    let on_edge = (0..4).any(|k| dist_to_segment(far.point, xy[k], xy[(k + 1) % 4]) < 1e-9);
    assert!(
        on_edge,
        "the tip's exit point {:?} is on the element's boundary",
        far.point
    );
    let near = split.tips.iter().find(|t| t.point != far.point).expect("the other tip");
    assert!(
        (far.point[1] - near.point[1]).abs() < 1e-9 && (far.point[1] - ytip).abs() < case.mesh.element_size,
        "along the fibres from the notch tip: tips at y = {} and {} (notch tip y = {ytip})",
        near.point[1],
        far.point[1]
    );
    // DESIGN 3.3: the damage loop ends when nothing qualifies.
    assert!(f.0 < 1.0 && f.0 > 0.5, "f = {} ahead of a growing split", f.0);
    // DESIGN 3.4, averaged over the element: γ = τ/G12 + γp.
    let g12 = case.materials.values().next().expect("one material").g12;
    let (tau, gamma, gp) = (avg.stress_local[2].abs(), avg.strain_local[2].abs(), avg.plastic_shear);
    assert!(gp > 0.0, "the element ahead of the split yields in shear");
    assert!(
        ((tau / g12 + gp) - gamma).abs() <= 1e-9 * gamma,
        "|γ12| {gamma} against |τ12|/G12 + γp = {}",
        tau / g12 + gp
    );
    assert_eq!(
        (
            tip.shear_stress_mpa,
            tip.shear_strain,
            tip.plastic_shear_strain,
            tip.initiation_index
        ),
        (tau, gamma, gp, f.0)
    );
    // The growth check's other stress (`growth_stress = "tip"`, the case's default): the one
    // extrapolated to the tip point, which the element across a crack tip has.
    let at_tip = avg
        .tip_stress_local
        .expect("the element across a tip has the tip stress")[2]
        .abs();
    assert_eq!(tip.shear_stress_at_tip_mpa, at_tip);
    let last = w.resource::<History>().rows.last().expect("a row").clone();
    assert_eq!(
        [
            last.split_tip.shear_stress_mpa,
            last.split_tip.shear_stress_at_tip_mpa,
            last.split_tip.shear_strain,
            last.split_tip.plastic_shear_strain,
            last.split_tip.initiation_index
        ]
        .map(f64::to_bits),
        [tau, at_tip, gamma, gp, f.0].map(f64::to_bits),
        "the history row is the measure of the final state"
    );
}

#[test]
fn dnt_crack_state_invariants() {
    let (case, mut w, secs) = run_dnt();
    let rows = w.resource::<History>().rows.clone();
    let mesh = w.resource::<MeshGeometry>().clone();
    let topo = w.resource::<Topology>().clone();
    let dofs = w.resource::<Dofs>().clone();
    let log = w.get_resource::<CrackLog>().expect("crack log").clone();
    let nn = mesh.mesh.nodes.len();
    let phys = |p: usize, n: usize, c: usize| 2 * (p * nn + n) + c;
    let quad_xy = |q: usize| mesh.mesh.quads[q].map(|n| mesh.mesh.nodes[n]);

    // What exists (CrackLog): a split in the 0° ply (1) and transverse cracks in the 90° ply (0).
    let by_ply: BTreeMap<usize, usize> = log.insertions.iter().fold(BTreeMap::new(), |mut m, i| {
        *m.entry(i.1).or_default() += 1;
        m
    });
    let last = rows.last().unwrap();
    eprintln!(
        "DNT le = 0.4 to U = {:.3} mm: σ = {:.2} MPa, {} insertions {by_ply:?} in {} rounds, {} cracks ({} transverse), split {:.3} mm, {:.1} s",
        last.applied_displacement_mm,
        last.nominal_stress_mpa,
        log.insertions.len(),
        log.rounds,
        last.cracks,
        last.transverse_cracks,
        last.split_length_mm,
        secs
    );
    assert!(
        by_ply.get(&1).copied().unwrap_or(0) >= 2,
        "a split of at least two elements"
    );
    assert!(last.transverse_cracks >= 2, "some transverse cracks");

    // Gather the state.
    let cracks: Vec<(Entity, CrackInstance)> = w
        .query::<(Entity, &CrackInstance)>()
        .iter(&w)
        .map(|(e, c)| (e, c.clone()))
        .collect();
    let cuts: BTreeMap<Entity, (PlyElement, CutElement, Vec<usize>)> = w
        .query::<(Entity, &PlyElement, &CutElement, &ElementDofs)>()
        .iter(&w)
        .map(|(e, p, c, d)| (e, (p.clone(), c.clone(), d.0.clone())))
        .collect();
    let plies: BTreeMap<Entity, (PlyElement, Vec<usize>)> = w
        .query::<(Entity, &PlyElement, &ElementDofs)>()
        .iter(&w)
        .map(|(e, p, d)| (e, (p.clone(), d.0.clone())))
        .collect();
    let segs: BTreeMap<Entity, (CohesiveSegment, SegmentPoints, Vec<usize>)> = w
        .query::<(Entity, &CohesiveSegment, &SegmentPoints, &ElementDofs)>()
        .iter(&w)
        .map(|(e, s, p, d)| (e, (s.clone(), p.clone(), d.0.clone())))
        .collect();
    let ghost_sets: BTreeMap<Entity, GhostNodeSet> = w
        .query::<(Entity, &GhostNodeSet)>()
        .iter(&w)
        .map(|(e, g)| (e, g.clone()))
        .collect();
    let angles: Vec<f64> = topo.plies.iter().map(|&p| w.get::<Ply>(p).unwrap().angle_rad).collect();
    let angle = |ply: usize| angles[ply];

    // Log ↔ state.
    assert_eq!(log.insertions.len(), cuts.len());
    assert_eq!(cuts.len(), segs.len());
    assert_eq!(cracks.iter().map(|(_, c)| c.quads.len()).sum::<usize>(), cuts.len());
    for &(_, ply, quad, crack, f) in &log.insertions {
        let e = topo.ply_elements[ply][quad];
        assert_eq!(cuts[&e].1.crack, crack);
        assert!(f >= 1.0);
    }

    let mut ghost_dofs_seen: BTreeSet<usize> = BTreeSet::new();
    let mut n_tied = 0usize;
    let mut cut_quad_of: BTreeMap<(usize, usize), Entity> = BTreeMap::new();
    for (ce, ci) in &cracks {
        let d = [angle(ci.ply_index).cos(), angle(ci.ply_index).sin()];
        assert_eq!(ci.elements.len(), ci.quads.len());
        assert!(!ci.quads.is_empty());
        // Elements: cut by this crack, quads and plies consistent.
        let mut seg_of = Vec::new();
        for (&e, &q) in ci.elements.iter().zip(&ci.quads) {
            let (pe, cut, _) = cuts.get(&e).expect("crack element is a CutElement");
            assert_eq!(cut.crack, *ce);
            assert_eq!((pe.quad, pe.ply_index), (q, ci.ply_index));
            assert_eq!(topo.ply_elements[ci.ply_index][q], e);
            assert!(
                cut_quad_of.insert((ci.ply_index, q), *ce).is_none(),
                "one crack per element"
            );
            let (s, _, _) = &segs[&cut.segment];
            assert_eq!((s.element, s.crack, s.ply_index), (e, *ce, ci.ply_index));
            // Segment along the fibres, from a to b in +d.
            let l = (s.b[0] - s.a[0]).hypot(s.b[1] - s.a[1]);
            let along = ((s.b[0] - s.a[0]) * d[0] + (s.b[1] - s.a[1]) * d[1]) / l;
            assert!(along > 0.99, "segment not along the fibres: cos = {along}");
            seg_of.push(s.clone());
        }
        // Order along the fibre direction; consecutive elements share the crack's edge.
        for i in 1..ci.quads.len() {
            let (q0, q1) = (ci.quads[i - 1], ci.quads[i]);
            let c0 = mesh.mesh.centroid(q0);
            let c1 = mesh.mesh.centroid(q1);
            assert!(
                (c1[0] - c0[0]) * d[0] + (c1[1] - c0[1]) * d[1] > 0.0,
                "quads out of order along d"
            );
            let edge = (0..4)
                .find(|&k| topo.edge_neighbours[q0][k] == Some(q1))
                .expect("consecutive quads share an edge");
            let xy0 = quad_xy(q0);
            let (b, a) = (seg_of[i - 1].b, seg_of[i].a);
            assert!(
                (b[0] - a[0]).hypot(b[1] - a[1]) <= 1e-9,
                "crack continuous across the shared edge: {b:?} vs {a:?}"
            );
            assert!(
                dist_to_segment(b, xy0[edge], xy0[(edge + 1) % 4]) <= 1e-9,
                "the crack crosses the shared edge"
            );
        }
        // Tips.
        let ends = [(0usize, seg_of[0].a), (ci.quads.len() - 1, seg_of[seg_of.len() - 1].b)];
        for (t, (idx, p)) in ci.tips.iter().zip(ends) {
            assert_eq!(t.quad, ci.quads[idx]);
            assert!((t.point[0] - p[0]).hypot(t.point[1] - p[1]) <= 1e-12);
            let xy = quad_xy(t.quad);
            assert!(
                dist_to_segment(t.point, xy[t.edge], xy[(t.edge + 1) % 4]) <= 1e-9,
                "tip on its edge"
            );
            assert_eq!(
                t.neighbour, topo.edge_neighbours[t.quad][t.edge],
                "tip neighbour across the exit edge"
            );
            if let Some(nq) = t.neighbour {
                assert!(!ci.quads.contains(&nq));
            }
        }
        // Ghost-node set.
        let gs = &ghost_sets[&ci.ghosts];
        assert_eq!(gs.crack, Some(*ce));
        let nodes: BTreeSet<usize> = ci.quads.iter().flat_map(|&q| mesh.mesh.quads[q]).collect();
        assert_eq!(
            gs.nodes.keys().copied().collect::<BTreeSet<_>>(),
            nodes,
            "one ghost per node of the cut elements"
        );
        let mut tied: BTreeSet<usize> = BTreeSet::new();
        for t in &ci.tips {
            if let Some(nq) = t.neighbour {
                assert!(
                    !cuts
                        .values()
                        .any(|(p, _, _)| p.ply_index == ci.ply_index && p.quad == nq),
                    "the element across a tip edge is uncut"
                );
                let q = mesh.mesh.quads[t.quad];
                tied.insert(q[t.edge]);
                tied.insert(q[(t.edge + 1) % 4]);
            }
        }
        for (&n, g) in &gs.nodes {
            assert!(g.side == 1 || g.side == -1);
            if tied.contains(&n) {
                assert!(g.dofs.is_none(), "node {n} on a tip edge must be tied");
                n_tied += 1;
            } else {
                let gd = g
                    .dofs
                    .unwrap_or_else(|| panic!("node {n} off the tip edges has no ghost dofs"));
                for c in 0..2 {
                    assert!(ghost_dofs_seen.insert(gd[c]), "ghost dof {} used twice", gd[c]);
                    assert_eq!(dofs.ghost_parent.get(&gd[c]), Some(&phys(ci.ply_index, n, c)));
                    assert!(gd[c] >= 2 * mesh.n_plies * nn);
                }
            }
        }
        // Element dofs: own side physical, other side the ghost (or physical where tied); sides match.
        for (&e, &q) in ci.elements.iter().zip(&ci.quads) {
            let (_, cut, ed) = &cuts[&e];
            assert_eq!(ed.len(), 16);
            for (a, &n) in mesh.mesh.quads[q].iter().enumerate() {
                let g = gs.nodes[&n];
                assert_eq!(g.side, cut.side[a], "node {n}: ghost side vs CutElement.side");
                let own = usize::from(cut.side[a] > 0);
                for c in 0..2 {
                    assert_eq!(ed[8 * own + 2 * a + c], phys(ci.ply_index, n, c));
                    let other = ed[8 * (1 - own) + 2 * a + c];
                    match g.dofs {
                        Some(gd) => assert_eq!(other, gd[c]),
                        None => assert_eq!(other, phys(ci.ply_index, n, c)),
                    }
                }
            }
            // Segment dofs = element dofs.
            assert_eq!(&segs[&cut.segment].2, ed);
            // Sub-domain points: `split` in Ω1, the rest in Ω2; areas.
            let xy = quad_xy(q);
            let ip = w.get::<PlyIntegration>(e).unwrap();
            let area: f64 = ip.points.iter().map(|p| p[2] * jacobian_det(&xy, p[0], p[1])).sum();
            assert!((area - polygon_area(&xy)).abs() <= 1e-10 * polygon_area(&xy));
            for (k, p) in ip.points.iter().enumerate() {
                let x = map(&xy, p[0], p[1]);
                let dom = usize::from(k >= cut.split);
                assert!(inside(&cut.poly[dom], x, 1e-12), "ply point {k} outside its sub-domain");
            }
        }
        // Ghost dofs appear in exactly the crack's elements holding the node (opposite ME).
        for (&n, g) in &gs.nodes {
            let Some(gd) = g.dofs else { continue };
            let users: BTreeSet<Entity> = plies
                .iter()
                .filter(|(_, (_, d))| d.contains(&gd[0]) || d.contains(&gd[1]))
                .map(|(e, _)| *e)
                .collect();
            let expect: BTreeSet<Entity> = ci
                .elements
                .iter()
                .zip(&ci.quads)
                .filter(|(_, &q)| mesh.mesh.quads[q].contains(&n))
                .map(|(e, _)| *e)
                .collect();
            assert_eq!(users, expect, "ghost of node {n}");
            if expect.len() > 1 {
                assert!(expect.len() <= 4);
            }
        }
    }
    assert!(
        n_tied > 0 && !ghost_dofs_seen.is_empty(),
        "both tied and free ghosts exercised"
    );
    assert_eq!(dofs.ghost_parent.len(), ghost_dofs_seen.len(), "no stale ghost dofs");
    eprintln!(
        "ghosts: {} free (2 dofs each), {n_tied} tied",
        ghost_dofs_seen.len() / 2
    );
    // Every cut element belongs to one of the cracks.
    assert_eq!(cut_quad_of.len(), cuts.len());

    // Shared ghosts: consecutive elements of a crack share the ghosts of their common nodes.
    let shared = cracks
        .iter()
        .filter(|(_, c)| c.quads.len() > 1)
        .map(|(_, c)| {
            let gs = &ghost_sets[&c.ghosts];
            (1..c.quads.len())
                .map(|i| {
                    let a: BTreeSet<usize> = mesh.mesh.quads[c.quads[i - 1]].into_iter().collect();
                    mesh.mesh.quads[c.quads[i]]
                        .iter()
                        .filter(|n| a.contains(n) && gs.nodes[n].dofs.is_some())
                        .count()
                })
                .sum::<usize>()
        })
        .sum::<usize>();
    assert!(shared > 0, "some ghost is shared by consecutive elements");

    // Blocking rule: no two different cracks of one ply in node-sharing elements.
    let list: Vec<(&(usize, usize), &Entity)> = cut_quad_of.iter().collect();
    for (i, (ka, ca)) in list.iter().enumerate() {
        for (kb, cb) in &list[i + 1..] {
            if ka.0 == kb.0 && ca != cb {
                let na: BTreeSet<usize> = mesh.mesh.quads[ka.1].into_iter().collect();
                assert!(
                    !mesh.mesh.quads[kb.1].iter().any(|n| na.contains(n)),
                    "ply {}: quads {} and {} of different cracks share a node",
                    ka.0,
                    ka.1,
                    kb.1
                );
            }
        }
    }

    // Interfaces: dofs = lower block + upper block; points from the right ME; weights.
    let mut over_cut = 0;
    let mut iq = w.query::<(&InterfaceElement, &InterfacePoints, &ElementDofs)>();
    for (ie, ip, ed) in iq.iter(&w) {
        let (upper, lower) = (
            topo.ply_elements[ie.index][ie.quad],
            topo.ply_elements[ie.index + 1][ie.quad],
        );
        let mut expect = plies[&lower].1.clone();
        assert_eq!(ip.lower_len, expect.len());
        expect.extend(plies[&upper].1.iter().copied());
        assert_eq!(ed.0, expect, "interface {} quad {}", ie.index, ie.quad);
        let xy = quad_xy(ie.quad);
        let area: f64 = ip.points.iter().map(|p| p.w * jacobian_det(&xy, p.xi, p.eta)).sum();
        assert!((area - polygon_area(&xy)).abs() <= 1e-10 * polygon_area(&xy));
        let (cu, cl) = (cuts.get(&upper), cuts.get(&lower));
        if cu.is_some() || cl.is_some() {
            over_cut += 1;
        }
        for p in &ip.points {
            let x = map(&xy, p.xi, p.eta);
            for (me, cut) in [(p.upper_me, cu), (p.lower_me, cl)] {
                match cut {
                    None => assert_eq!(me, 0),
                    Some((_, c, _)) => assert!(
                        inside(&c.poly[me as usize], x, 1e-12),
                        "interface point in the wrong sub-domain"
                    ),
                }
            }
        }
        assert_eq!(ip.committed.len(), ip.points.len());
    }
    let cut_quads: BTreeSet<usize> = cuts.values().map(|(p, _, _)| p.quad).collect();
    assert_eq!(
        over_cut,
        cut_quads.len() * (mesh.n_plies - 1),
        "interfaces over cut elements"
    );
    let both = cut_quads
        .iter()
        .filter(|&&q| (0..mesh.n_plies).all(|p| cut_quad_of.contains_key(&(p, q))))
        .count();

    // Segment points: inside the element, weights sum to the length, committed states finite.
    for (s, sp, _) in segs.values() {
        let l = (s.b[0] - s.a[0]).hypot(s.b[1] - s.a[1]);
        let wsum: f64 = sp.points.iter().map(|p| p[2]).sum();
        assert!((wsum - l).abs() <= 1e-12 * l.max(1.0));
        for p in &sp.points {
            assert!(p[0].abs() <= 1.0 + 1e-9 && p[1].abs() <= 1.0 + 1e-9);
        }
        for c in &sp.committed {
            assert!(c.max_separation.iter().all(|v| v.is_finite() && *v >= 0.0), "{c:?}");
        }
    }

    // Energy balance on every increment.
    let worst = rows.iter().map(|r| r.energy_balance_error).fold(0.0, f64::max);
    assert!(worst <= 0.01, "energy balance {worst:e}");

    // The split: a Splitting crack in the 0° ply through an element touching the notch-tip node.
    let tip = mesh.mesh.sets.notch_tip.expect("notch tip");
    let zero_ply = (0..mesh.n_plies).find(|&p| angle(p).abs() < 1e-9).expect("0° ply");
    let split: Vec<&(Entity, CrackInstance)> = cracks
        .iter()
        .filter(|(_, c)| {
            c.kind == CrackKind::Splitting
                && c.ply_index == zero_ply
                && c.quads.iter().any(|&q| mesh.mesh.quads[q].contains(&tip))
        })
        .collect();
    assert_eq!(split.len(), 1, "one split from the notch tip");
    let se = split[0].0;
    let xmax = segs
        .values()
        .filter(|(s, _, _)| s.crack == se)
        .map(|(s, _, _)| s.a[0].max(s.b[0]))
        .fold(0.0, f64::max);
    let xmin = segs
        .values()
        .filter(|(s, _, _)| s.crack == se)
        .map(|(s, _, _)| s.a[0].min(s.b[0]))
        .fold(f64::INFINITY, f64::min);
    let cm = crack_measures(&mut w);
    eprintln!(
        "split: {} elements, x ∈ [{xmin:.4}, {xmax:.4}] mm; split_length_mm = {:.4} (history) / {:.4} (crack_measures); worst energy balance {worst:.3e}; {} interfaces over cut elements ({both} over two cut plies); {shared} shared ghosts",
        split[0].1.quads.len(),
        last.split_length_mm,
        cm.split_length,
        over_cut
    );
    // It starts on the notch surface (tip 0 on a free edge: the flank or x = 0), within one
    // element of the notch plane; it runs through the element centroids, so it sits h/2 off the
    // notch-tip node's row.
    let sc = &split[0].1;
    let ytip = mesh.mesh.nodes[tip][1];
    eprintln!(
        "split tip 0 at ({:.4}, {:.4}) (notch tip at y = {ytip:.4}), tip 1 at ({:.4}, {:.4}) → quad {:?}",
        sc.tips[0].point[0], sc.tips[0].point[1], sc.tips[1].point[0], sc.tips[1].point[1], sc.tips[1].neighbour
    );
    assert!(sc.tips[0].neighbour.is_none(), "split starts on the notch surface");
    assert!(xmin <= case.mesh.element_size && (xmin - sc.tips[0].point[0]).abs() <= 1e-12);
    assert!((last.split_length_mm - xmax).abs() <= 1e-12);
    assert!((cm.split_length - xmax).abs() <= 1e-12);
    assert!(xmax > 0.5);
}

/// Regression (bug found by this test, fixed in 7397f53, systems/crack.rs `finalize`): a ghost
/// is held only where the sub-domain it serves meets the held boundary — its node n (side s) has
/// an element neighbour m on the other side (−s) held in the same component (the boundary edge
/// n–m is cut); otherwise it stays free. Before the fix every ghost inherited its node's condition;
/// this run then had 0 legitimate and 11 wrong prescribed ghost dofs: a transverse crack in the
/// 90° ply in the first column next to the symmetry plane x = 0 (quads 410 … 820: the ghosts' u_x
/// of the x = 0 nodes, serving the sub-domain on the far side of the crack, clamped to 0, so that
/// crack could not open) and the split's first element in the 0° ply (quad 820: the ghost u_x of
/// the notch-tip node, serving the part between the split and the notch flank, clamped, which
/// restrained the split's mode II sliding at its root).
#[test]
fn ghosts_inherit_dirichlet_only_on_cut_boundary_edges() {
    let (_, w, _) = run_dnt();
    let mesh = w.resource::<MeshGeometry>().clone();
    let dofs = w.resource::<Dofs>().clone();
    let nn = mesh.mesh.nodes.len();
    let phys = |p: usize, n: usize, c: usize| 2 * (p * nn + n) + c;
    let mut w = w;
    let cracks: Vec<(Entity, CrackInstance)> = w
        .query::<(Entity, &CrackInstance)>()
        .iter(&w)
        .map(|(e, c)| (e, c.clone()))
        .collect();
    let ghost_sets: BTreeMap<Entity, GhostNodeSet> = w
        .query::<(Entity, &GhostNodeSet)>()
        .iter(&w)
        .map(|(e, g)| (e, g.clone()))
        .collect();
    // Ghosts inherit a Dirichlet condition only where the sub-domain they serve meets that boundary:
    // the node n (side s) and a neighbour m of the element on the other side (−s) are both held
    // in that component, i.e. the boundary edge n–m is cut.
    let base: BTreeMap<usize, f64> = dofs.base_prescribed.iter().copied().collect();
    let mut wrong = Vec::new();
    let mut legit = 0usize;
    for (_, ci) in &cracks {
        let gs = &ghost_sets[&ci.ghosts];
        for &q in &ci.quads {
            let qn = mesh.mesh.quads[q];
            for (a, &n) in qn.iter().enumerate() {
                let Some(gd) = gs.nodes[&n].dofs else { continue };
                for c in 0..2 {
                    if dofs.map.free_index[gd[c]] != afem::assembly::NONE {
                        continue;
                    }
                    let side = gs.nodes[&n].side;
                    let ok = [qn[(a + 1) % 4], qn[(a + 3) % 4]]
                        .iter()
                        .any(|&m| gs.nodes[&m].side != side && base.contains_key(&phys(ci.ply_index, m, c)));
                    if ok {
                        legit += 1;
                    } else {
                        wrong.push((ci.ply_index, q, n, c));
                    }
                }
            }
        }
    }
    eprintln!(
        "prescribed ghost dofs: {legit} on cut Dirichlet edges, {} elsewhere {wrong:?}",
        wrong.len()
    );
    assert!(
        wrong.is_empty(),
        "ghosts clamped where their sub-domain does not touch the boundary: {wrong:?}"
    );
    // Conversely, every ghost on a cut held edge is held (legitimate inheritance is not lost).
    for (_, ci) in &cracks {
        let gs = &ghost_sets[&ci.ghosts];
        for &q in &ci.quads {
            let qn = mesh.mesh.quads[q];
            for (a, &n) in qn.iter().enumerate() {
                let Some(gd) = gs.nodes[&n].dofs else { continue };
                for c in 0..2 {
                    let cut_held = [qn[(a + 1) % 4], qn[(a + 3) % 4]].iter().any(|&m| {
                        gs.nodes[&m].side != gs.nodes[&n].side
                            && base.contains_key(&phys(ci.ply_index, m, c))
                            && base.contains_key(&phys(ci.ply_index, n, c))
                    });
                    if cut_held {
                        assert_eq!(
                            dofs.map.free_index[gd[c]],
                            afem::assembly::NONE,
                            "ghost on a cut held edge is held"
                        );
                    }
                }
            }
        }
    }
}

/// Regression (bug found by this test, fixed in 7695145): ghost dofs that inherit the end
/// displacement — a crack crossing the loaded edge — must enter the reaction F. F equals the sum
/// of the internal forces over every dof held at the end displacement, physical and ghost (1e-9),
/// and balances the reactions of the held x = 0 face (global equilibrium in x, 1e-6 of F). Case:
/// one 45° ply strip 2 × 1 mm, le = 0.1 mm, u_y = 0 on y = 0, no other mechanism, crack confined
/// to the element at (1.75, 0.5) so that the off-axis crack reaches the loaded end x = 2. Before
/// the fix F was summed over the start-up `Dofs::load_dofs` only: 13 dofs held at U but 11 load
/// dofs, F = 15.784 N against 16.892 N in the first cracked increment (U = 0.02 mm, −6.6 %;
/// −15.5 % at U = 0.0287 mm), while the x = 0 face balanced the 16.892 N exactly.
#[test]
fn reaction_includes_ghosts_on_the_loaded_end() {
    let text = r#"
name = "off_axis_crack_at_loaded_end"
material_files = ["../materials/e_glass_913.toml"]
[geometry]
kind = "strip"
length = 2.0
width = 1.0
[mesh]
element_size = 0.1
[[plies]]
angle_deg = 45.0
thickness = 0.127
material = "e_glass_913"
[cracking]
single_crack_at = [1.75, 0.5]
[boundary]
y_symmetry = true
[mechanisms]
delamination = false
intra_ply_cracking = true
shear_nonlinearity = false
fibre_rupture = false
[load]
max_displacement = 0.03
increments = 150
[output]
rerun = false
"#;
    let p = afem::source_root().join("assets/verification/off_axis_crack_at_loaded_end.toml");
    let case = CaseConfig::from_toml_str(text, &p).expect("case");
    let mut seen = Vec::new();
    let out = run_case(&case, &RunOptions::in_memory(1), |w| {
        let m = w.resource::<afem::resources::Measures>();
        if m.cracks == 0 {
            return;
        }
        let dofs = w.resource::<Dofs>();
        let sys = w.resource::<afem::resources::GlobalSystem>();
        let held_at_u: Vec<usize> = dofs.map.prescribed.iter().filter(|p| p.1 == 1.0).map(|p| p.0).collect();
        let f_all: f64 = held_at_u.iter().map(|&d| sys.force[d]).sum();
        // x components (even dofs) held at 0: the x = 0 face, physical and ghost.
        let f_x0: f64 = dofs
            .map
            .prescribed
            .iter()
            .filter(|p| p.1 == 0.0 && p.0 % 2 == 0)
            .map(|p| sys.force[p.0])
            .sum();
        seen.push((
            m.increment,
            m.reaction_force_n,
            f_all,
            f_x0,
            held_at_u.len(),
            dofs.load_dofs.len(),
        ));
    })
    .expect("run");
    let mut w = out.world;
    let reaches_end = w
        .query::<&CohesiveSegment>()
        .iter(&w)
        .any(|s| (s.a[0].max(s.b[0]) - 2.0).abs() <= 1e-9);
    assert!(reaches_end, "the crack crosses the loaded end");
    assert!(!seen.is_empty(), "a crack forms");
    for (i, &(inc, f, f_all, f_x0, n_held, n_load)) in seen.iter().enumerate() {
        if i == 0 || i + 1 == seen.len() {
            eprintln!("increment {inc}: F = {f:.5} N, Σ over the {n_held} dofs held at U = {f_all:.5} N ({n_load} load dofs), x = 0 face {f_x0:.5} N");
        }
        assert!((f - f_all).abs() <= 1e-9 * f_all.abs(), "F misses ghost reactions");
        assert!((f + f_x0).abs() <= 1e-6 * f.abs(), "equilibrium in x");
    }
}
