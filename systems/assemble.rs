//! Assembly: element kernels in parallel into per-entity buffers, then serial scatters into the
//! global force and, when a factorization needs it, into the fixed CSC pattern of the tangent
//! (bit-identical for any thread count: each element's numbers do not depend on the schedule,
//! and every sum runs in one fixed order).

use bevy_ecs::prelude::*;

use crate::assembly::{for_each_thread_range, SparsePattern};
use crate::components::*;
use crate::element::{crack_segment, interface_kernel, quad4_ply, InterfaceLaw};
use crate::resources::{
    AssemblyOrder, CrackLaws, Dofs, GlobalSystem, InterfaceModel, InterfaceModels, MeshGeometry, SkipElementMatrices,
    StageTimers, TangentMode, TangentState,
};
use crate::solver::LinearSolver;

/// Rebuilds the pattern, the scatter slots and the symbolic factorization when the dof topology
/// changed (at start-up and after augmentation only).
#[allow(clippy::type_complexity)]
pub fn rebuild_pattern(
    dofs: Res<Dofs>,
    mut sys: ResMut<GlobalSystem>,
    mut timers: ResMut<StageTimers>,
    mut order: ResMut<AssemblyOrder>,
    mut q: Query<(
        Entity,
        &ElementDofs,
        &mut ScatterSlots,
        Option<&PlyElement>,
        Option<&InterfaceElement>,
        Option<&CohesiveSegment>,
    )>,
    cut: Query<&PlyElement>,
    case: Res<crate::resources::Case>,
) {
    if sys.built_for == dofs.topology {
        return;
    }
    let t0 = std::time::Instant::now();
    let pattern = SparsePattern::build(&dofs.map, q.iter().map(|(_, d, ..)| d.0.as_slice()));
    let mut keyed: Vec<((u8, usize, usize), Entity)> = Vec::with_capacity(order.entities.len() + 64);
    // The slots of each element, on all threads (each element's own; no order involved).
    q.par_iter_mut()
        .batching_strategy(kernel_batches())
        .for_each(|(_, d, mut s, ..)| {
            pattern.slots(&dofs.map, &d.0, &mut s.slots);
            s.set_spans(&d.0);
        });
    for (e, _, _, pe, ie, seg) in q.iter() {
        let key = match (pe, ie, seg) {
            (Some(p), ..) => (0, p.ply_index, p.quad),
            (_, Some(i), _) => (1, i.index, i.quad),
            (_, _, Some(sg)) => (
                2,
                sg.ply_index,
                cut.get(sg.element).map(|p| p.quad).unwrap_or(usize::MAX),
            ),
            _ => (3, 0, 0),
        };
        keyed.push((key, e));
    }
    keyed.sort_unstable_by_key(|k| (k.0, k.1.to_bits()));
    order.entities = keyed.into_iter().map(|k| k.1).collect();
    let sys = &mut *sys;
    // Per-thread ranges of the two scatters, balanced on what each thread scans.
    let threads = bevy_tasks::ComputeTaskPool::get_or_init(bevy_tasks::TaskPool::default)
        .thread_num()
        .max(1);
    let (mut slot_spans, mut slot_weights) = (Vec::new(), Vec::new());
    let (mut dof_spans, mut dof_weights) = (Vec::new(), Vec::new());
    for (_, d, s, ..) in q.iter() {
        slot_spans.push(s.span);
        slot_weights.push(s.slots.len() as u32);
        dof_spans.push(s.dof_span);
        dof_weights.push(d.0.len() as u32);
    }
    sys.tangent_ranges = crate::assembly::balanced_ranges(&slot_spans, &slot_weights, pattern.nnz(), threads);
    sys.force_ranges = crate::assembly::balanced_ranges(&dof_spans, &dof_weights, dofs.map.n_dofs, threads);
    sys.values = vec![0.0; pattern.nnz()];
    sys.force = vec![0.0; dofs.map.n_dofs];
    sys.predictor_rhs = vec![0.0; dofs.map.n_free];
    sys.pattern = pattern;
    sys.pattern_builds += 1;
    timers.pattern += t0.elapsed().as_secs_f64();
    let counters = sys.solver.as_ref().map(|s| s.counters).unwrap_or(sys.counters);
    match LinearSolver::with_domains(&sys.pattern, counters, case.0.solver.two_domains) {
        Ok(s) => {
            timers.symbolic += s.times.symbolic;
            sys.solver = Some(s);
        }
        Err(_) => sys.solver = None,
    }
    sys.built_for = dofs.topology;
}

/// How the element kernels' parallel loops split their entities: bevy's default makes one batch
/// per thread of the largest table and one of every smaller table (the cut elements, the
/// interfaces over them), so one thread can be left with the costly ones. Sixteen batches per
/// thread, of at least 32 entities, balance the two threads; every entity's result is the same
/// whatever the batches.
fn kernel_batches() -> bevy_ecs::batching::BatchingStrategy {
    bevy_ecs::batching::BatchingStrategy::new()
        .min_batch_size(32)
        .batches_per_thread(16)
}

/// Evaluates every ply element at the current trial displacements (parallel over elements).
///
/// An uncut element is one quadrilateral (8 dofs). A cut element (A-FEM) is two mathematical
/// elements over the same nodes: ME1 integrated over Ω1 with the dofs d1, ME2 over Ω2 with d2;
/// its local system is the 16×16 block diagonal `[K11 0; 0 K22]` (the coupling through the crack
/// is the cohesive segment's, assembled by [`assemble_segments`]).
pub fn assemble_plies(
    mesh: Res<MeshGeometry>,
    dofs: Res<Dofs>,
    plies: Query<(&Ply, &PlyParams)>,
    mut q: Query<(
        &PlyElement,
        &ElementDofs,
        &mut PlyIntegration,
        &mut LocalSystem,
        &mut EnergyState,
        Option<&CutElement>,
    )>,
    skip: Option<Res<SkipElementMatrices>>,
    mut timers: ResMut<StageTimers>,
) {
    let t0 = std::time::Instant::now();
    let nodes = &mesh.mesh.nodes;
    let matrices = !skip.is_some_and(|s| s.0);
    q.par_iter_mut()
        .batching_strategy(kernel_batches())
        .for_each(|(el, ed, mut ip, mut ls, mut en, cut)| {
            let Ok((ply, params)) = plies.get(el.ply) else {
                return;
            };
            let xy = el.nodes.map(|n| nodes[n]);
            let ip = &mut *ip;
            let ls = &mut *ls;
            let mut k = crate::element::Matrix8::zeros();
            let mut f = [0.0; 8];
            let split = cut.map(|c| c.split).unwrap_or(ip.points.len());
            let ranges = [(0, split), (split, ip.points.len())];
            let n_me = if cut.is_some() { 2 } else { 1 };
            let n = 8 * n_me;
            debug_assert_eq!(ls.k.shape(), (n, n));
            if matrices {
                ls.k.fill(0.0);
            }
            en.stored = 0.0;
            en.dissipated = 0.0;
            for (m, &(lo, hi)) in ranges.iter().take(n_me).enumerate() {
                let mut u = [0.0; 8];
                for (o, &d) in u.iter_mut().zip(&ed.0[8 * m..8 * m + 8]) {
                    *o = dofs.u[d];
                }
                let e = quad4_ply(
                    &xy,
                    &u,
                    ply.thickness_mm,
                    &params.law,
                    &ip.points[lo..hi],
                    &ip.committed[lo..hi],
                    &mut ip.trial[lo..hi],
                    matrices.then_some(&mut k),
                    &mut f,
                );
                for a in 0..8 {
                    ls.f[8 * m + a] = f[a];
                    if matrices {
                        for b in 0..8 {
                            ls.k[(8 * m + a, 8 * m + b)] = k[(a, b)];
                        }
                    }
                }
                en.stored += e.stored;
                en.dissipated += e.dissipated;
            }
        });
    timers.elements += t0.elapsed().as_secs_f64();
}

/// Evaluates every cohesive segment of the intra-ply cracks (parallel over segments).
pub fn assemble_segments(
    dofs: Res<Dofs>,
    laws: Res<CrackLaws>,
    mode: Res<TangentMode>,
    mut q: Query<(
        &CohesiveSegment,
        &ElementDofs,
        &mut SegmentPoints,
        &mut LocalSystem,
        &mut EnergyState,
    )>,
    skip: Option<Res<SkipElementMatrices>>,
    mut timers: ResMut<StageTimers>,
) {
    let t0 = std::time::Instant::now();
    let matrices = !skip.is_some_and(|s| s.0);
    q.par_iter_mut()
        .batching_strategy(kernel_batches())
        .for_each(|(seg, ed, mut sp, mut ls, mut en)| {
            let Some(law) = laws.0.get(seg.ply_index).and_then(|l| l.as_ref()) else {
                return;
            };
            let mut u = [0.0; 16];
            for (o, &d) in u.iter_mut().zip(&ed.0) {
                *o = dofs.u[d];
            }
            let sp = &mut *sp;
            let ls = &mut *ls;
            let LocalSystem { k, f } = ls;
            let e = crack_segment(
                &u,
                seg.normal,
                seg.tangent,
                seg.thickness,
                &sp.points,
                law,
                mode.cohesive(),
                &sp.committed,
                &mut sp.trial,
                &mut sp.out,
                matrices.then_some(k),
                f.as_mut_slice(),
            );
            en.stored = e.stored;
            en.dissipated = e.dissipated;
            en.viscous = e.viscous;
        });
    timers.elements += t0.elapsed().as_secs_f64();
}

/// Evaluates every interface element at the current trial displacements (parallel over elements).
pub fn assemble_interfaces(
    mesh: Res<MeshGeometry>,
    dofs: Res<Dofs>,
    models: Res<InterfaceModels>,
    mode: Res<TangentMode>,
    mut q: Query<(
        &InterfaceElement,
        &ElementDofs,
        &mut InterfacePoints,
        &mut LocalSystem,
        &mut EnergyState,
    )>,
    skip: Option<Res<SkipElementMatrices>>,
    mut timers: ResMut<StageTimers>,
) {
    let t0 = std::time::Instant::now();
    let nodes = &mesh.mesh.nodes;
    let matrices = !skip.is_some_and(|s| s.0);
    q.par_iter_mut()
        .batching_strategy(kernel_batches())
        .for_each(|(ie, ed, mut ip, mut ls, mut en)| {
            let xy = ie.nodes.map(|n| nodes[n]);
            let law = match &models.0[ie.index] {
                InterfaceModel::Elastic { kx, ky } => InterfaceLaw::Elastic { kx: *kx, ky: *ky },
                InterfaceModel::Cohesive(l) => InterfaceLaw::Cohesive(l),
            };
            let ip = &mut *ip;
            let ls = &mut *ls;
            let n = ed.0.len();
            let mut u = [0.0; 32];
            for (o, &d) in u.iter_mut().zip(&ed.0) {
                *o = dofs.u[d];
            }
            let LocalSystem { k, f } = ls;
            let e = interface_kernel(
                &xy,
                &u[..n],
                ip.lower_len,
                &ip.points,
                law,
                mode.cohesive(),
                &ip.committed,
                &mut ip.trial,
                &mut ip.out,
                matrices.then_some(k),
                f.as_mut_slice(),
            );
            en.stored = e.stored;
            en.dissipated = e.dissipated;
            en.viscous = e.viscous;
        });
    timers.elements += t0.elapsed().as_secs_f64();
}

/// Scatters all local forces into the global internal force in the stable [`AssemblyOrder`],
/// in parallel over ranges of the force vector like [`scatter_tangent`] (and, for the tangent predictor, the prescribed-increment term, which needs
/// the element matrices of this evaluation). The element matrices stay in the entities'
/// [`LocalSystem`]s: the global tangent is scattered only when a factorization needs it
/// ([`scatter_tangent`]), so a line-search trial or a final residual check costs no matrix scatter.
pub fn scatter_residual(
    dofs: Res<Dofs>,
    mut sys: ResMut<GlobalSystem>,
    mut timers: ResMut<StageTimers>,
    order: Res<AssemblyOrder>,
    q: Query<(&ElementDofs, &ScatterSlots, &LocalSystem)>,
    skip: Option<Res<SkipElementMatrices>>,
) {
    let t0 = std::time::Instant::now();
    let sys = &mut *sys;
    let matrices = !skip.is_some_and(|s| s.0);
    sys.assemblies += 1;
    sys.force.fill(0.0);
    let predictor = sys.predictor;
    if predictor {
        sys.predictor_rhs.fill(0.0);
    }
    let items: Vec<(&[usize], [u32; 2], &LocalSystem)> = order
        .entities
        .iter()
        .filter_map(|&e| q.get(e).ok())
        .map(|(d, s, l)| (d.0.as_slice(), s.dof_span, l))
        .collect();
    // The dof spans hold for the topology the slots were built for; after a change (before the
    // next pattern rebuild) no element is skipped.
    let spans_valid = sys.built_for == dofs.topology;
    // One contiguous range of the force vector per thread; each thread adds, in the stable
    // order, the element forces on its dofs: every entry summed in the same order for any
    // thread count.
    let shared = &items;
    let ranges: &[usize] = if spans_valid { &sys.force_ranges } else { &[] };
    for_each_thread_range(&mut sys.force, ranges, |lo, force| {
        let (lo32, hi32) = (lo as u32, (lo + force.len()) as u32);
        for &(d, span, l) in shared {
            if spans_valid && (span[1] < lo32 || span[0] >= hi32) {
                continue;
            }
            crate::assembly::scatter_vector_range(d, l.f.as_slice(), lo, force);
        }
    });
    if predictor {
        for &(d, _, l) in &items {
            crate::assembly::scatter_predictor(&dofs.map, d, &l.k, &dofs.du_prescribed, &mut sys.predictor_rhs);
        }
    }
    // The tangent of this evaluation, with the border terms if they are asked for now.
    sys.tangent = if matrices {
        TangentState::Pending { border: sys.border }
    } else {
        TangentState::Missing
    };
    timers.scatter += t0.elapsed().as_secs_f64();
}

/// Scatters the element matrices of the last evaluation into the global tangent values (and,
/// under dissipation control, the border terms) in the stable [`AssemblyOrder`]; runs in the
/// [`crate::pipeline::TangentAssembly`] schedule before a factorization. The value array is split
/// into one contiguous range per thread of the compute pool, and each thread adds, in the stable
/// order, the element entries whose slots fall in its range: every value is summed in the same
/// order for any thread count, so the result is bit-identical. Does nothing
/// when the tangent is already assembled, or when the dof topology changed since the evaluation
/// (the slots are stale: the tangent stays [`TangentState::Pending`] and the factorization
/// reports it).
pub fn scatter_tangent(
    dofs: Res<Dofs>,
    mut sys: ResMut<GlobalSystem>,
    mut timers: ResMut<StageTimers>,
    order: Res<AssemblyOrder>,
    q: Query<(&ElementDofs, &ScatterSlots, &LocalSystem)>,
) {
    let TangentState::Pending { border } = sys.tangent else {
        return;
    };
    if sys.built_for != dofs.topology {
        return;
    }
    let t0 = std::time::Instant::now();
    let sys = &mut *sys;
    sys.tangent_scatters += 1;
    if border {
        sys.border_rhs.clear();
        sys.border_rhs.resize(dofs.map.n_free, 0.0);
        sys.border_kuu = 0.0;
        sys.u_hat.clear();
        sys.u_hat.resize(dofs.map.n_dofs, 0.0);
        for &(d, f) in &dofs.map.prescribed {
            sys.u_hat[d] = f;
        }
    }
    let items: Vec<(&[usize], &ScatterSlots, &nalgebra::DMatrix<f64>)> = order
        .entities
        .iter()
        .filter_map(|&e| q.get(e).ok())
        .map(|(d, s, l)| (d.0.as_slice(), s, &l.k))
        .collect();
    if border {
        for &(d, _, k) in &items {
            crate::assembly::scatter_border(&dofs.map, d, k, &sys.u_hat, &mut sys.border_rhs, &mut sys.border_kuu);
        }
    }
    let items = &items;
    for_each_thread_range(&mut sys.values, &sys.tangent_ranges, |lo, values| {
        // Each thread clears its own range first.
        values.fill(0.0);
        let (lo, hi) = (lo as u32, (lo + values.len()) as u32);
        for &(_, s, k) in items {
            // An element whose slots all lie outside this range adds nothing here: skipped
            // without reading its matrix (most elements lie in one thread's range).
            if s.span[1] < lo || s.span[0] >= hi {
                continue;
            }
            crate::assembly::scatter_matrix_range(&s.slots, k, lo, values);
        }
    });
    sys.tangent = TangentState::Assembled { border };
    timers.scatter += t0.elapsed().as_secs_f64();
}
