//! Augmentation (A-FEM, DESIGN.md 3.3): crack insertion into ply elements that meet the quadratic
//! initiation criterion, crack instances that grow element by element along the fibres, their
//! ghost-node sets, cohesive segments, and the interfaces over cut elements.
//!
//! Rules implemented here:
//! * **Placement**: an element across a crack tip's edge (same ply) continues that crack from the
//!   tip's exit point; any other qualifying element starts a new crack through its centroid.
//! * **Blocking**: no crack enters an element that shares a node with an element cut by a
//!   different crack of the same ply; an element hosts at most one crack. The one exception is
//!   joining: when the only other crack nearby is collinear and its tip faces the same element,
//!   the element continues one crack and the two merge into one instance. With
//!   `cracking.block_growth = false` (a study option) the rule applies to new cracks only.
//! * **Order**: candidates in decreasing f (ties by ply, then quad), re-checked after each
//!   insertion. Within one round, continuations of existing tips come first (repeated while they
//!   progress), then at most one new crack per ply (the unblocked element of highest f) with its
//!   continuations; at most `cracking.max_insertions_per_round` insertions; the caller
//!   re-equilibrates and calls again. One new crack per round lets the stress redistribute
//!   (shear lag) before the next crack is placed, so spacing comes from the stress recovery.
//! * **Ghost nodes**: one ghost per (crack, node), shared by consecutive cut elements; ghosts of
//!   nodes on a tip edge (an exit edge with an uncut neighbour) are tied to the physical node;
//!   untied ghosts get their own dofs, initialised to the physical node's displacement; a ghost
//!   inherits its node's Dirichlet condition only where the crack crosses the constrained edge.
//! * **History**: new integration points take the state of the nearest old point.
//! * **Interfaces**: points on the overlay of the partitions of the ply elements above and below.
//!
//! Everything an increment's augmentation changes is recorded ([`AugmentUndo`]); when the
//! increment is rejected and cut back, [`rollback_augmentation`] restores the state of the last
//! converged increment, so a rejected attempt leaves no trace.

use bevy_ecs::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

use crate::assembly::DofMap;
use crate::components::*;
use crate::cut::{clip_convex, cut_quad, inverse_map, polygon_points, segment_points};
use crate::element::{shape, IfPoint};
use crate::resources::{Case, Dofs, LoadState, MeshGeometry, Topology};
use crate::systems::solve::DamageChanged;

/// Record of insertions, for measures and tests.
#[derive(Resource, Clone, Debug, Default)]
pub struct CrackLog {
    /// (increment, ply, quad, crack entity, initiation index) per inserted element, in order.
    pub insertions: Vec<(usize, usize, usize, Entity, f64)>,
    /// Augmentation rounds that inserted something.
    pub rounds: usize,
    /// Total time spent in augmentation (s).
    pub time_s: f64,
    /// Entities freed by rolled-back augmentation (despawned cracks, ghost sets, segments, and
    /// the undo record's own resource entity): bevy hands freed slots out again once 128 have
    /// gathered, which a restart cannot reproduce ([`crate::checkpoint`]).
    pub freed_entities: usize,
}

fn physical_point(xy: &[[f64; 2]; 4], xi: f64, eta: f64) -> [f64; 2] {
    let n = shape(xi, eta);
    let mut p = [0.0; 2];
    for a in 0..4 {
        p[0] += n[a] * xy[a][0];
        p[1] += n[a] * xy[a][1];
    }
    p
}

fn nearest(points: &[[f64; 2]], p: [f64; 2]) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (i, q) in points.iter().enumerate() {
        let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

fn kind_of(angle: f64) -> CrackKind {
    let deg = angle.to_degrees().rem_euclid(180.0);
    if (deg - 90.0).abs() < 1.0 {
        CrackKind::Transverse
    } else if deg < 1.0 || deg > 179.0 {
        CrackKind::Splitting
    } else {
        CrackKind::OffAxis
    }
}

/// Inserts cracks into every qualifying ply element (f ≥ 1), then rebuilds the dof map; sets
/// [`DamageChanged`] when anything was inserted.
pub fn augment_elements(world: &mut World) {
    let t0 = std::time::Instant::now();
    let case = world.resource::<Case>().0.clone();
    if !case.mechanisms.intra_ply_cracking {
        return;
    }
    if world.get_resource::<CrackLog>().is_none() {
        world.insert_resource(CrackLog::default());
    }
    // 1. Candidates in decreasing f.
    let mut cands: Vec<(f64, usize, usize, Entity)> = Vec::new();
    {
        let mut q = world.query_filtered::<(Entity, &PlyElement, &InitiationIndex), Without<CutElement>>();
        for (e, el, f) in q.iter(world) {
            if f.0 >= 1.0 {
                cands.push((f.0, el.ply_index, el.quad, e));
            }
        }
    }
    if cands.is_empty() {
        return;
    }
    cands.sort_by(|a, b| {
        b.0.partial_cmp(&a.0)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.1.cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    let topo = world.resource::<Topology>().clone();
    let mesh = world.resource::<MeshGeometry>().clone();
    let increment = world.resource::<LoadState>().increment + 1;

    // Lookup: (ply, quad) → crack, and (ply, neighbour quad) → (crack, tip index).
    let mut cut_map: BTreeMap<(usize, usize), Entity> = BTreeMap::new();
    let mut cracks_by_ply: BTreeMap<usize, Vec<Entity>> = BTreeMap::new();
    {
        let mut q = world.query::<(Entity, &CrackInstance)>();
        for (e, c) in q.iter(world) {
            for &quad in &c.quads {
                cut_map.insert((c.ply_index, quad), e);
            }
            cracks_by_ply.entry(c.ply_index).or_default().push(e);
        }
    }
    let mut touched: BTreeSet<Entity> = BTreeSet::new();
    let mut inserted = 0usize;
    let max_ins = case.cracking.max_insertions_per_round;
    let mut new_in_ply: BTreeSet<usize> = BTreeSet::new();
    // Passes: continuations of existing tips (repeated while they progress), then at most one new
    // crack per ply (the highest f that is not blocked), then continuations again.
    for pass in 0..3 {
        let allow_new = pass == 1;
        loop {
            let mut progress = false;
            for &(f, ply, quad, elem) in &cands {
                if inserted >= max_ins {
                    break;
                }
                if cut_map.contains_key(&(ply, quad)) {
                    continue;
                }
                let cont = find_tip(world, cracks_by_ply.get(&ply), quad);
                if cont.is_none() && (!allow_new || new_in_ply.contains(&ply)) {
                    continue;
                }
                if cont.is_none() {
                    if let Some(p) = case.cracking.single_crack_at {
                        let existing = cracks_by_ply.get(&ply).map(|v| v.len()).unwrap_or(0);
                        let xy = mesh.mesh.quads[quad].map(|n| mesh.mesh.nodes[n]);
                        let inside =
                            inverse_map(&xy, p).is_some_and(|x| x[0].abs() <= 1.0 + 1e-9 && x[1].abs() <= 1.0 + 1e-9);
                        if ply != case.cracking.single_crack_ply || existing > 0 || !inside {
                            continue;
                        }
                    }
                }
                // Blocking rule.
                let own = cont.map(|c| c.0);
                let others: BTreeSet<Entity> = std::iter::once(&quad)
                    .chain(topo.node_neighbours[quad].iter())
                    .filter_map(|q| cut_map.get(&(ply, *q)).copied())
                    .filter(|c| Some(*c) != own)
                    .collect();
                // Joining: the only other crack around is a collinear one whose tip also faces
                // this element; the element continues `own` and the two cracks merge.
                let join = match (own, others.len()) {
                    (Some(_), 1) => {
                        let b = *others.iter().next().expect("one");
                        world
                            .get::<CrackInstance>(b)
                            .and_then(|ci| ci.tips.iter().position(|t| t.neighbour == Some(quad)).map(|tj| (b, tj)))
                    }
                    _ => None,
                };
                // `cracking.block_growth = false`: a tip's continuation is not blocked.
                if !others.is_empty() && join.is_none() && (case.cracking.block_growth || own.is_none()) {
                    continue;
                }
                if let Some(c) = insert_element(
                    world,
                    &case,
                    &mesh,
                    &topo,
                    ply,
                    quad,
                    elem,
                    cont,
                    join.map(|j| j.0),
                    increment,
                ) {
                    if let (Some((b, tj)), Some((_, ti))) = (join, cont) {
                        merge_cracks(world, c, ti, b, tj);
                        let quads_b: Vec<usize> = world
                            .get::<CrackInstance>(c)
                            .map(|ci| ci.quads.clone())
                            .unwrap_or_default();
                        for q in quads_b {
                            cut_map.insert((ply, q), c);
                        }
                        if let Some(list) = cracks_by_ply.get_mut(&ply) {
                            list.retain(|x| *x != b);
                        }
                        touched.remove(&b);
                    }
                    cut_map.insert((ply, quad), c);
                    if cont.is_none() {
                        cracks_by_ply.entry(ply).or_default().push(c);
                        new_in_ply.insert(ply);
                    }
                    touched.insert(c);
                    inserted += 1;
                    progress = true;
                    world
                        .resource_mut::<CrackLog>()
                        .insertions
                        .push((increment, ply, quad, c, f));
                    if cont.is_none() {
                        break; // one new crack per ply: restart the scan for continuations
                    }
                }
            }
            if !progress || inserted >= max_ins {
                break;
            }
        }
    }
    if inserted > 0 {
        finalize(world, &mesh, &topo, &touched);
        world.resource_mut::<DamageChanged>().0 = true;
        world.resource_mut::<CrackLog>().rounds += 1;
    }
    world.resource_mut::<CrackLog>().time_s += t0.elapsed().as_secs_f64();
}

/// Merges crack `b` into crack `a` after `a` has grown at its tip `ta` into the element that
/// `b`'s tip `tb` faced: `b`'s elements join `a` (in order along the fibre line), `b`'s far tip
/// becomes `a`'s tip `ta`, `b`'s ghosts join `a`'s ghost-node set (the junction nodes are untied
/// by [`finalize`]), and `b`'s crack and ghost-set components are removed (saved for undo).
fn merge_cracks(world: &mut World, a: Entity, ta: usize, b: Entity, tb: usize) {
    save_entity(world, b);
    let Some(cb) = world.get::<CrackInstance>(b).cloned() else {
        return;
    };
    save_entity(world, cb.ghosts);
    let gb = world.get::<GhostNodeSet>(cb.ghosts).cloned().unwrap_or_default();
    for &e in &cb.elements {
        save_entity(world, e);
        if let Some(seg) = world.get::<CutElement>(e).map(|c| c.segment) {
            save_entity(world, seg);
            if let Some(mut s) = world.get_mut::<CohesiveSegment>(seg) {
                s.crack = a;
            }
        }
        if let Some(mut c) = world.get_mut::<CutElement>(e) {
            c.crack = a;
        }
    }
    // b's elements ordered from the junction outwards.
    let (mut els, mut quads) = (cb.elements.clone(), cb.quads.clone());
    if tb == 1 {
        els.reverse();
        quads.reverse();
    }
    let far = cb.tips[1 - tb];
    let ghosts_a = {
        let Some(mut ca) = world.get_mut::<CrackInstance>(a) else {
            return;
        };
        if ta == 1 {
            ca.elements.extend(els);
            ca.quads.extend(quads);
        } else {
            els.reverse();
            quads.reverse();
            let mut e2 = els;
            e2.extend(ca.elements.iter().copied());
            let mut q2 = quads;
            q2.extend(ca.quads.iter().copied());
            ca.elements = e2;
            ca.quads = q2;
        }
        ca.tips[ta] = far;
        ca.ghosts
    };
    if let Some(mut ga) = world.get_mut::<GhostNodeSet>(ghosts_a) {
        for (n, g) in gb.nodes {
            ga.nodes.entry(n).or_insert(g);
        }
    }
    world.entity_mut(b).remove::<CrackInstance>();
    world.entity_mut(cb.ghosts).remove::<GhostNodeSet>();
}

/// The crack and tip index whose tip edge leads into `quad`, if any.
fn find_tip(world: &World, cracks: Option<&Vec<Entity>>, quad: usize) -> Option<(Entity, usize)> {
    for &c in cracks? {
        let ci = world.get::<CrackInstance>(c)?;
        for (ti, t) in ci.tips.iter().enumerate() {
            if t.neighbour == Some(quad) {
                return Some((c, ti));
            }
        }
    }
    None
}

/// Cuts one element; returns the crack it now belongs to.
#[allow(clippy::too_many_arguments)]
fn insert_element(
    world: &mut World,
    case: &crate::config::CaseConfig,
    mesh: &MeshGeometry,
    topo: &Topology,
    ply: usize,
    quad: usize,
    elem: Entity,
    cont: Option<(Entity, usize)>,
    join: Option<Entity>,
    increment: usize,
) -> Option<Entity> {
    let nodes = mesh.mesh.quads[quad];
    let xy = nodes.map(|n| mesh.mesh.nodes[n]);
    let (angle, thickness, ply_entity) = {
        let el = world.get::<PlyElement>(elem)?;
        let pe = el.ply;
        let p = world.get::<Ply>(pe)?;
        (p.angle_rad, p.thickness_mm, pe)
    };
    let d = [angle.cos(), angle.sin()];
    save_globals(world);
    save_entity(world, elem);
    for iface in [ply.checked_sub(1), Some(ply)].into_iter().flatten() {
        if iface + 1 < mesh.n_plies {
            save_entity(world, topo.interfaces[iface][quad]);
        }
    }
    if let Some((c, _)) = cont {
        save_entity(world, c);
        if let Some(g) = world.get::<CrackInstance>(c).map(|ci| ci.ghosts) {
            save_entity(world, g);
        }
    }
    let (start, forced) = match cont {
        Some((c, ti)) => {
            let ci = world.get::<CrackInstance>(c)?;
            let gs = world.get::<GhostNodeSet>(ci.ghosts)?;
            // When joining, the other crack's node sides are forced too (shared junction nodes).
            let other = join
                .and_then(|b| world.get::<CrackInstance>(b))
                .and_then(|cb| world.get::<GhostNodeSet>(cb.ghosts));
            let forced = nodes.map(|n| {
                gs.nodes
                    .get(&n)
                    .or_else(|| other.and_then(|o| o.nodes.get(&n)))
                    .map(|g| g.side)
            });
            (ci.tips[ti].point, forced)
        }
        None => (mesh.mesh.centroid(quad), [None; 4]),
    };
    let cut = cut_quad(&xy, start, d, forced, case.cracking.snap).ok()?;
    let n1 = [-d[1], d[0]];
    // New ends: tip 0 in −d direction (point a), tip 1 in +d (point b).
    let nb = |edge: usize| topo.edge_neighbours[quad][edge];
    let end_a = CrackTip {
        quad,
        edge: cut.edge_a,
        point: cut.a,
        neighbour: nb(cut.edge_a),
    };
    let end_b = CrackTip {
        quad,
        edge: cut.edge_b,
        point: cut.b,
        neighbour: nb(cut.edge_b),
    };
    let crack = match cont {
        Some((c, ti)) => {
            let mut ci = world.get_mut::<CrackInstance>(c)?;
            if ti == 0 {
                ci.tips[0] = end_a;
                ci.elements.insert(0, elem);
                ci.quads.insert(0, quad);
            } else {
                ci.tips[1] = end_b;
                ci.elements.push(elem);
                ci.quads.push(quad);
            }
            c
        }
        None => {
            let ghosts = world.spawn(GhostNodeSet::default()).id();
            record_spawn(world, ghosts);
            let c = world
                .spawn(CrackInstance {
                    ply: ply_entity,
                    ply_index: ply,
                    kind: kind_of(angle),
                    elements: vec![elem],
                    quads: vec![quad],
                    tips: [end_a, end_b],
                    ghosts,
                    born_increment: increment,
                })
                .id();
            record_spawn(world, c);
            world.get_mut::<GhostNodeSet>(ghosts)?.crack = Some(c);
            c
        }
    };
    // Ghost nodes of this element.
    let ghosts = world.get::<CrackInstance>(crack)?.ghosts;
    {
        let mut gs = world.get_mut::<GhostNodeSet>(ghosts)?;
        for (a, &n) in nodes.iter().enumerate() {
            gs.nodes.entry(n).or_insert(GhostNode {
                side: cut.side[a],
                dofs: None,
            });
        }
    }
    // Sub-domain integration points with history from the nearest old point.
    let mut pts1 = Vec::new();
    let mut pts2 = Vec::new();
    polygon_points(&xy, &cut.poly[0], &mut pts1);
    polygon_points(&xy, &cut.poly[1], &mut pts2);
    let split = pts1.len();
    {
        let mut ip = world.get_mut::<PlyIntegration>(elem)?;
        let old_pos: Vec<[f64; 2]> = ip.points.iter().map(|p| physical_point(&xy, p[0], p[1])).collect();
        let old = ip.committed.clone();
        let mut points = pts1;
        points.extend(pts2);
        let committed: Vec<_> = points
            .iter()
            .map(|p| old[nearest(&old_pos, physical_point(&xy, p[0], p[1]))])
            .collect();
        ip.trial = committed.clone();
        ip.committed = committed;
        ip.points = points;
    }
    // Cohesive segment.
    let mut sp = Vec::new();
    segment_points(cut.a, cut.b, case.cracking.segment_points, &mut sp);
    let points: Vec<[f64; 3]> = sp
        .iter()
        .map(|(p, w)| {
            let x = inverse_map(&xy, *p).unwrap_or([0.0, 0.0]);
            [x[0], x[1], *w]
        })
        .collect();
    let np = points.len();
    let segment = world
        .spawn((
            CohesiveSegment {
                element: elem,
                crack,
                ply_index: ply,
                a: cut.a,
                b: cut.b,
                normal: n1,
                tangent: d,
                thickness,
            },
            SegmentPoints {
                points,
                committed: vec![Default::default(); np],
                trial: vec![Default::default(); np],
                out: vec![Default::default(); np],
            },
            ElementDofs(vec![0; 16]),
            ScatterSlots::default(),
            LocalSystem::zeros(16),
            EnergyState::default(),
        ))
        .id();
    record_spawn(world, segment);
    world.entity_mut(elem).insert((
        CutElement {
            crack,
            segment,
            side: cut.side,
            split,
            poly: cut.poly.clone(),
            edges: [cut.edge_a, cut.edge_b],
        },
        LocalSystem::zeros(16),
    ));
    // Interfaces above (this ply is the lower one) and below (upper one).
    for iface in [ply.checked_sub(1), Some(ply)].into_iter().flatten() {
        if iface + 1 >= mesh.n_plies {
            continue;
        }
        rebuild_interface_points(world, mesh, topo, iface, quad);
    }
    Some(crack)
}

/// Partition polygons of ply element (ply, quad): [Ω1, Ω2] if cut, else [the quad].
fn partition(world: &World, mesh: &MeshGeometry, topo: &Topology, ply: usize, quad: usize) -> Vec<Vec<[f64; 2]>> {
    let e = topo.ply_elements[ply][quad];
    match world.get::<CutElement>(e) {
        Some(c) => c.poly.to_vec(),
        None => vec![mesh.mesh.quads[quad].iter().map(|&n| mesh.mesh.nodes[n]).collect()],
    }
}

/// Interface points on the overlay of the partitions above and below, with history transfer.
fn rebuild_interface_points(world: &mut World, mesh: &MeshGeometry, topo: &Topology, iface: usize, quad: usize) {
    let upper = partition(world, mesh, topo, iface, quad);
    let lower = partition(world, mesh, topo, iface + 1, quad);
    let xy = mesh.mesh.quads[quad].map(|n| mesh.mesh.nodes[n]);
    let mut points = Vec::new();
    let mut poly = Vec::new();
    let mut pts = Vec::new();
    for (i, up) in upper.iter().enumerate() {
        for (j, lo) in lower.iter().enumerate() {
            clip_convex(up, lo, &mut poly);
            if poly.len() < 3 {
                continue;
            }
            pts.clear();
            polygon_points(&xy, &poly, &mut pts);
            for p in &pts {
                points.push(IfPoint {
                    xi: p[0],
                    eta: p[1],
                    w: p[2],
                    lower_me: j as u8,
                    upper_me: i as u8,
                });
            }
        }
    }
    let e = topo.interfaces[iface][quad];
    let Some(mut ip) = world.get_mut::<InterfacePoints>(e) else {
        return;
    };
    let old_pos: Vec<[f64; 2]> = ip.points.iter().map(|p| physical_point(&xy, p.xi, p.eta)).collect();
    let old = ip.committed.clone();
    let committed: Vec<_> = points
        .iter()
        .map(|p| old[nearest(&old_pos, physical_point(&xy, p.xi, p.eta))])
        .collect();
    let n = points.len();
    ip.lower_len = 8 * lower.len();
    ip.points = points;
    ip.trial = committed.clone();
    ip.committed = committed;
    ip.out = vec![Default::default(); n];
    let ndof = 8 * (lower.len() + upper.len());
    drop(ip);
    if let Some(mut ls) = world.get_mut::<LocalSystem>(e) {
        *ls = LocalSystem::zeros(ndof);
    }
}

/// Ties, ghost dofs, element dof lists and the dof map after insertions.
fn finalize(world: &mut World, mesh: &MeshGeometry, topo: &Topology, touched: &BTreeSet<Entity>) {
    let n_nodes = mesh.mesh.nodes.len();
    let phys = |p: usize, n: usize, c: usize| 2 * (p * n_nodes + n) + c;
    // (ghost dof, physical dof it copies, physical dof whose Dirichlet condition it takes)
    let mut new_ghosts: Vec<(usize, usize, Option<usize>)> = Vec::new();
    let base_fixed: BTreeSet<usize> = world.resource::<Dofs>().base_prescribed.iter().map(|p| p.0).collect();
    let mut n_dofs = world.resource::<Dofs>().map.n_dofs;
    for &c in touched {
        let ci = world.get::<CrackInstance>(c).expect("crack").clone();
        // Tip edges with a neighbour: their nodes are tied.
        let mut tied: BTreeSet<usize> = BTreeSet::new();
        for t in &ci.tips {
            if t.neighbour.is_some() {
                let q = mesh.mesh.quads[t.quad];
                tied.insert(q[t.edge]);
                tied.insert(q[(t.edge + 1) % 4]);
            }
        }
        // Boundary edges crossed by the crack: a ghost copies its node's Dirichlet condition only
        // when the crack crosses a constrained edge through that node (the ghost's mathematical
        // element then covers part of that edge); a crack that runs beside a constrained edge
        // leaves the ghost free (its ME does not touch the boundary there).
        let crossed: Vec<[usize; 2]> = ci
            .elements
            .iter()
            .zip(&ci.quads)
            .flat_map(|(&e, &q)| {
                let nodes = mesh.mesh.quads[q];
                let edges = world.get::<CutElement>(e).map(|c| c.edges).unwrap_or([0, 0]);
                edges.map(|k| [nodes[k], nodes[(k + 1) % 4]])
            })
            .collect();
        {
            let mut gs = world.get_mut::<GhostNodeSet>(ci.ghosts).expect("ghosts");
            for (&n, g) in gs.nodes.iter_mut() {
                if !tied.contains(&n) && g.dofs.is_none() {
                    let dx = n_dofs;
                    n_dofs += 2;
                    g.dofs = Some([dx, dx + 1]);
                    for c in 0..2 {
                        // The ghost of n serves the ME on the other side of the crack, whose part
                        // of the crossed constrained edge ends at the edge's other node m: the
                        // ghost takes m's condition (equal to n's on a symmetry plane; the other
                        // arm's opening in a DCB).
                        let from = crossed.iter().find_map(|edge| {
                            let m = if edge[0] == n {
                                edge[1]
                            } else if edge[1] == n {
                                edge[0]
                            } else {
                                return None;
                            };
                            let (dn, dm) = (phys(ci.ply_index, n, c), phys(ci.ply_index, m, c));
                            (base_fixed.contains(&dn) && base_fixed.contains(&dm)).then_some(dm)
                        });
                        new_ghosts.push((dx + c, phys(ci.ply_index, n, c), from));
                    }
                }
            }
        }
        let gs = world.get::<GhostNodeSet>(ci.ghosts).expect("ghosts").clone();
        for (&e, &quad) in ci.elements.iter().zip(&ci.quads) {
            save_entity(world, e);
            if let Some(seg) = world.get::<CutElement>(e).map(|c| c.segment) {
                save_entity(world, seg);
            }
            for iface in [ci.ply_index.checked_sub(1), Some(ci.ply_index)].into_iter().flatten() {
                if iface + 1 < mesh.n_plies {
                    save_entity(world, topo.interfaces[iface][quad]);
                }
            }
            let nodes = mesh.mesh.quads[quad];
            let side = world.get::<CutElement>(e).expect("cut").side;
            let mut dofs = Vec::with_capacity(16);
            for me_side in [-1i8, 1] {
                for (a, &n) in nodes.iter().enumerate() {
                    let own = side[a] == me_side;
                    let g = gs.nodes.get(&n).copied();
                    let ghost = if own || tied.contains(&n) {
                        None
                    } else {
                        g.and_then(|g| g.dofs)
                    };
                    match ghost {
                        Some(gd) => dofs.extend(gd),
                        None => dofs.extend([phys(ci.ply_index, n, 0), phys(ci.ply_index, n, 1)]),
                    }
                }
            }
            let seg = world.get::<CutElement>(e).expect("cut").segment;
            world.get_mut::<ElementDofs>(seg).expect("segment dofs").0 = dofs.clone();
            world.get_mut::<ElementDofs>(e).expect("element dofs").0 = dofs;
        }
        // Interfaces over the crack's quads.
        for &quad in &ci.quads {
            for iface in [ci.ply_index.checked_sub(1), Some(ci.ply_index)].into_iter().flatten() {
                if iface + 1 >= mesh.n_plies {
                    continue;
                }
                let lower = world
                    .get::<ElementDofs>(topo.ply_elements[iface + 1][quad])
                    .expect("dofs")
                    .0
                    .clone();
                let upper = world
                    .get::<ElementDofs>(topo.ply_elements[iface][quad])
                    .expect("dofs")
                    .0
                    .clone();
                let mut d = lower;
                d.extend(upper);
                world
                    .get_mut::<ElementDofs>(topo.interfaces[iface][quad])
                    .expect("dofs")
                    .0 = d;
            }
        }
    }
    // Dof vectors and map.
    let referenced: BTreeSet<usize> = {
        let mut q = world.query::<&ElementDofs>();
        q.iter(world).flat_map(|d| d.0.iter().copied()).collect()
    };
    let mut dofs = world.resource_mut::<Dofs>();
    let dofs = &mut *dofs;
    let base: BTreeMap<usize, f64> = dofs.base_prescribed.iter().copied().collect();
    dofs.u.resize(n_dofs, 0.0);
    dofs.u_committed.resize(n_dofs, 0.0);
    dofs.du_prescribed.resize(n_dofs, 0.0);
    let mut ghost_of: BTreeMap<usize, usize> = BTreeMap::new();
    for (g, p, from) in new_ghosts {
        let src = from.unwrap_or(p);
        dofs.u[g] = dofs.u[src];
        dofs.u_committed[g] = dofs.u_committed[src];
        dofs.du_prescribed[g] = if from.is_some() { dofs.du_prescribed[src] } else { 0.0 };
        ghost_of.insert(g, src);
        if from.is_some() {
            dofs.ghost_inherits.insert(g);
            // A ghost copy of a loaded-end dof carries part of the reaction.
            if dofs.load_dofs.contains(&src) {
                dofs.load_dofs.push(g);
            }
        }
    }
    // Keep inherited conditions of older ghosts too.
    for (&g, &p) in dofs.ghost_parent.iter() {
        ghost_of.entry(g).or_insert(p);
    }
    let mut pres: Vec<(usize, f64)> = dofs.base_prescribed.clone();
    for (&g, &p) in &ghost_of {
        if let Some(&f) = base.get(&p) {
            if dofs.ghost_inherits.contains(&g) {
                pres.push((g, f));
            }
        }
    }
    for d in 0..n_dofs {
        if !referenced.contains(&d) {
            pres.push((d, 0.0));
        }
    }
    dofs.ghost_parent = ghost_of;
    dofs.map = DofMap::new(n_dofs, &pres);
    dofs.topology += 1;
}

/// What augmentation changed during the current load increment, so that a rejected attempt can
/// be undone (cracks inserted in an attempt that is later cut back leave no trace).
#[derive(Resource, Default)]
pub struct AugmentUndo {
    saved: BTreeMap<Entity, Saved>,
    spawned: Vec<Entity>,
    dofs: Option<Dofs>,
    log_len: Option<usize>,
}

#[derive(Clone)]
struct Saved {
    integration: Option<PlyIntegration>,
    dofs: Option<ElementDofs>,
    local: Option<LocalSystem>,
    interface: Option<InterfacePoints>,
    crack: Option<CrackInstance>,
    ghosts: Option<GhostNodeSet>,
    cut: Option<CutElement>,
    segment: Option<CohesiveSegment>,
}

fn undo_mut(world: &mut World) -> Mut<'_, AugmentUndo> {
    if world.get_resource::<AugmentUndo>().is_none() {
        world.insert_resource(AugmentUndo::default());
    }
    world.resource_mut::<AugmentUndo>()
}

/// Saves an entity's augmentable components (first call per increment only).
pub(crate) fn save_entity(world: &mut World, e: Entity) {
    if undo_mut(world).saved.contains_key(&e) {
        return;
    }
    let s = Saved {
        integration: world.get::<PlyIntegration>(e).cloned(),
        dofs: world.get::<ElementDofs>(e).cloned(),
        local: world.get::<LocalSystem>(e).cloned(),
        interface: world.get::<InterfacePoints>(e).cloned(),
        crack: world.get::<CrackInstance>(e).cloned(),
        ghosts: world.get::<GhostNodeSet>(e).cloned(),
        cut: world.get::<CutElement>(e).cloned(),
        segment: world.get::<CohesiveSegment>(e).cloned(),
    };
    undo_mut(world).saved.insert(e, s);
}

/// Records an entity spawned by augmentation.
fn record_spawn(world: &mut World, e: Entity) {
    undo_mut(world).spawned.push(e);
}

/// Saves the dof map and vectors and the insertion log length (first call per increment only).
fn save_globals(world: &mut World) {
    if undo_mut(world).dofs.is_some() {
        return;
    }
    let d = world.resource::<Dofs>().clone();
    let n = world
        .get_resource::<CrackLog>()
        .map(|l| l.insertions.len())
        .unwrap_or(0);
    let mut u = undo_mut(world);
    u.dofs = Some(d);
    u.log_len = Some(n);
}

/// Forgets the undo record (called when an increment is committed).
pub fn clear_augmentation_undo(world: &mut World) {
    if let Some(mut u) = world.get_resource_mut::<AugmentUndo>() {
        *u = AugmentUndo::default();
    }
}

/// Undoes every augmentation of the current (rejected) increment: despawns the new cracks,
/// ghost sets and segments, restores the cut elements, interfaces and continued cracks, and the
/// dof map (with a new topology number, so the pattern and symbolic analysis are rebuilt).
pub fn rollback_augmentation(world: &mut World) {
    let Some(undo) = world.remove_resource::<AugmentUndo>() else {
        return;
    };
    if let Some(mut log) = world.get_resource_mut::<CrackLog>() {
        log.freed_entities += undo.spawned.len() + 1;
    }
    for e in undo.spawned.iter().rev() {
        world.despawn(*e);
    }
    for (e, s) in undo.saved {
        let Ok(mut em) = world.get_entity_mut(e) else {
            continue;
        };
        if let Some(x) = s.integration {
            em.insert(x);
        }
        if let Some(x) = s.dofs {
            em.insert(x);
        }
        if let Some(x) = s.local {
            em.insert(x);
        }
        if let Some(x) = s.interface {
            em.insert(x);
        }
        if let Some(x) = s.crack {
            em.insert(x);
        }
        if let Some(x) = s.ghosts {
            em.insert(x);
        }
        if let Some(x) = s.segment {
            em.insert(x);
        }
        match s.cut {
            Some(x) => {
                em.insert(x);
            }
            None => {
                em.remove::<CutElement>();
            }
        }
    }
    if let Some(d) = undo.dofs {
        let topology = world.resource::<Dofs>().topology;
        world.insert_resource(Dofs {
            topology: topology + 1,
            ..d
        });
    }
    if let (Some(n), Some(mut log)) = (undo.log_len, world.get_resource_mut::<CrackLog>()) {
        log.insertions.truncate(n);
    }
    world.insert_resource(AugmentUndo::default());
}
