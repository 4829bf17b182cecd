//! Transverse crack tension, DESIGN.md 7.8: an unnotched [90/0] half-stack strip of E-glass/913
//! (`assets/verification/transverse_crack_tension.toml`, 10 × 1 mm, le = 0.1 mm, delamination on,
//! physical interface stiffness K ≈ 5.9e4 N/mm³) pulled along x.
//!
//! Reference and tolerances:
//! * First crack: CLT puts σ90 = 0.507 σ in the 90° ply away from the free edges, so the first
//!   90° crack is expected at σ = σ̂n / 0.507 = 236.5 MPa (2 %). Near the free edges y = 0, W the
//!   plies' Poisson mismatch relaxes (DESIGN.md 7.2), σ90 rises towards E2 ε (≈ 1.7 % above the
//!   CLT value), so the first crack starts in an edge row, slightly below 236.5 MPa. Measured from
//!   the run, independent of the step size: before cracking the response is linear, so the
//!   laminate stress at which the largest initiation index reaches 1 is σ_{k−1}/√f_max,{k−1}
//!   (k = first cracked increment); it must lie in the bracket [σ_{k−1}, σ at the insertion]
//!   (the latter from the CrackLog's f of the first insertion). Also: σ90/σ = 0.507 at the strip
//!   centre before cracking (1 %). Asserted for le = 0.1 mm (10 × 1 mm strip, ΔU ≈ 0.002 mm,
//!   stopped at U = 0.0785 mm, the first increment past the first crack) and le = 0.05 mm (2 × 1 mm
//!   strip, same strain steps — the full 10 mm strip takes ≈ 230 s at 0.05 mm). The extrapolated
//!   value does not depend on the step: 233.185 MPa both with the 2 % step of the default test and
//!   within the 0.5 % cut-back steps of the full case.
//! * After the first crack (reported, printed per increment): crack count against stress, cracks
//!   spanning the width, the spacing between the crack crossings of each element row (positions from
//!   the CohesiveSegment x coordinates), fibre lines holding two crack instances, and the crack
//!   tractions. Asserted invariants: cracks are straight along the fibres (segment x constant,
//!   1e-9 mm), the count never decreases, and no two crossings of a row are closer than 2·le (the
//!   blocking rule's one-element gap — the mesh limit).
//!
//! Measured first-crack stress: 233.19 MPa for le = 0.1 (−1.40 % of 236.5; first crack in the
//! edge row y < le), 232.75 MPa for le = 0.05 (−1.59 %); σ90/σ at the centre 0.5093. Run times
//! in release ≈ 18 s (le = 0.1) and 19–33 s (le = 0.05) on a shared two-core machine; the
//! #[ignore]d studies run the unmodified case (le = 0.1, 10 mm, to U_max = 0.16 mm: 3–5 min).
//!
//! Measured after the first crack (both meshes; numbers in the docs of the #[ignore]d tests):
//! the spacing COLLAPSES TO THE MESH LIMIT 2·le within one increment (≈ 0.5 % of load) of the
//! first crack, instead of the shear-lag length. Reason, from the model's own shear lag (λ² = K(1/(E_a t_a) + 1/(E_b t_b)), 1/λ = 0.159 mm):
//! a traction-free crack at σ90 = σ̂n would release G = σ90²(E_a t_a + E_b t_b)/(λ E_a E_b t_b)
//! = 0.19 N/mm < GIc = 0.25 N/mm, so a crack inserted at σ̂n cannot open: it stays bridged with
//! tractions close to σ̂n, the 90° stress next to it does not drop, and the next unblocked element
//! two columns away qualifies at once. Open (traction-free) cracks, whose spacing the shear-lag
//! recovery would set, need σ90 = σ̂n √(GIc/G(σ̂n)) ≈ 136 MPa, i.e. σ ≈ 268 MPa. With the case's
//! solver settings (best-iterate stall rule, viscosity = 1) the run now gets there: cracks open
//! (a failed point) from ≈ 300 MPa (le 0.1) / 295 MPa (le 0.05), and the *open* cracks are spaced
//! by the shear-lag recovery and independently of the mesh (median 0.5 / 0.6 mm at 330 MPa, 14
//! and 14 open cracks on a 5 mm strip at 355 MPa; `open_crack_spacing_follows_shear_lag_and_not_the_mesh`).
//! The inserted cracks stay at the blocking limit. Separately, a fibre line often holds two
//! crack instances (one from each free edge) that the blocking rule keeps from joining.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use afem::components::{
    CohesiveSegment, CrackInstance, CrackKind, CutElement, ElementAverage, InitiationIndex, PlyElement, SegmentPoints,
};
use afem::config::{CaseConfig, GeometryConfig};
use afem::pipeline::Termination;
use afem::run::{run_case, RunOptions};
use afem::systems::crack::CrackLog;
use bevy_ecs::prelude::*;

const SN: f64 = 120.0;
const CLT_RATIO: f64 = 0.507;

fn toml_case() -> CaseConfig {
    let p = afem::source_root().join("assets/verification/transverse_crack_tension.toml");
    CaseConfig::load(&p).expect("case")
}

/// State after one committed increment.
#[derive(Clone, Debug, Default)]
struct Snap {
    inc: usize,
    u: f64,
    sigma: f64,
    cracks: usize,
    full_width: usize,
    /// Fibre lines (columns) holding more than one crack instance.
    shared_lines: usize,
    /// Spacings between consecutive crossings of each element row (mm).
    spacings: Vec<f64>,
    /// Largest initiation index over the uncut 90° elements.
    f_max: f64,
    /// σx of the 90° ply at the strip centre (element average).
    s90_centre: f64,
    /// Mean and minimum normal traction over the crack points, failed points, largest opening.
    t_mean: f64,
    t_min: f64,
    failed_points: usize,
    open_max: f64,
    /// Largest |a.x − b.x| over the segments (straightness).
    skew: f64,
    /// Fibre lines (x, mm) holding an open transverse crack: a failed cohesive point (traction
    /// free), what a micrograph or X-ray shows. Sorted.
    open_lines: Vec<f64>,
}

struct Study {
    h: f64,
    width: f64,
    snaps: Vec<Snap>,
    termination: Termination,
    secs: f64,
    first_insertion: (usize, usize, f64, [f64; 2]),
    lambda: f64,
    g_at_peak: f64,
}

fn snapshot(w: &World, h: f64, ny: usize) -> Snap {
    let m = w.resource::<afem::resources::Measures>();
    let mesh = w.resource::<afem::resources::MeshGeometry>();
    let mut s = Snap {
        inc: m.increment,
        u: m.applied_displacement_mm,
        sigma: m.nominal_stress_mpa,
        cracks: m.transverse_cracks,
        ..Default::default()
    };
    let centre = mesh
        .mesh
        .nearest_node([mesh.modelled_length / 2.0, mesh.modelled_width / 2.0]);
    let cpos = mesh.mesh.nodes[centre];
    let mut best = f64::INFINITY;
    if let Some(mut q) = w.try_query::<(&PlyElement, &InitiationIndex, &ElementAverage, Option<&CutElement>)>() {
        for (el, f, avg, cut) in q.iter(w) {
            if el.ply_index != 0 {
                continue;
            }
            if cut.is_none() {
                s.f_max = s.f_max.max(f.0);
            }
            let c = mesh.mesh.centroid(el.quad);
            let d = (c[0] - cpos[0]).hypot(c[1] - cpos[1]);
            if d < best {
                best = d;
                s.s90_centre = avg.stress_global[0];
            }
        }
    }
    // Cracks: per-row crossings, width coverage, fibre lines.
    let mut rows: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    let mut lines: BTreeMap<i64, usize> = BTreeMap::new();
    let segs: Vec<(CohesiveSegment, SegmentPoints)> = match w.try_query::<(&CohesiveSegment, &SegmentPoints)>() {
        Some(mut q) => q.iter(w).map(|(a, b)| (a.clone(), b.clone())).collect(),
        None => Vec::new(),
    };
    let (mut tsum, mut tn) = (0.0, 0usize);
    s.t_min = f64::INFINITY;
    if let Some(mut q) = w.try_query::<(Entity, &CrackInstance)>() {
        for (e, ci) in q.iter(w) {
            if ci.kind != CrackKind::Transverse {
                continue;
            }
            let mine: Vec<&(CohesiveSegment, SegmentPoints)> = segs.iter().filter(|(sg, _)| sg.crack == e).collect();
            let mut xs = 0.0;
            for (sg, sp) in &mine {
                let x = 0.5 * (sg.a[0] + sg.b[0]);
                xs += x;
                s.skew = s.skew.max((sg.a[0] - sg.b[0]).abs());
                let y = 0.5 * (sg.a[1] + sg.b[1]);
                rows.entry((y / h).floor() as i64).or_default().push(x);
                for o in &sp.out {
                    tsum += o.traction[0];
                    tn += 1;
                    s.t_min = s.t_min.min(o.traction[0]);
                    s.open_max = s.open_max.max(o.separation[0]);
                }
                s.failed_points += sp.trial.iter().filter(|p| p.failed).count();
            }
            let xm = xs / mine.len().max(1) as f64;
            *lines.entry((xm / h).floor() as i64).or_default() += 1;
            if mine.iter().any(|(_, sp)| sp.trial.iter().any(|p| p.failed))
                && !s.open_lines.iter().any(|&x| (x - xm).abs() < 0.5 * h)
            {
                s.open_lines.push(xm);
            }
            if ci.quads.len() == ny && ci.tips.iter().all(|t| t.neighbour.is_none()) {
                s.full_width += 1;
            }
        }
    }
    s.t_mean = if tn > 0 { tsum / tn as f64 } else { 0.0 };
    if tn == 0 {
        s.t_min = 0.0;
    }
    s.open_lines.sort_by(|a, b| a.partial_cmp(b).unwrap());
    s.shared_lines = lines.values().filter(|&&n| n > 1).count();
    for xs in rows.values_mut() {
        xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        s.spacings.extend(xs.windows(2).map(|p| p[1] - p[0]));
    }
    s
}

fn run_study(h: f64, length: f64, u_max: f64, increments: usize) -> Study {
    let mut c = toml_case();
    let width = match c.geometry {
        GeometryConfig::Strip { width, .. } => width,
        _ => panic!("strip"),
    };
    c.geometry = GeometryConfig::Strip { length, width };
    c.mesh.element_size = h;
    c.load.max_displacement = u_max;
    c.load.increments = increments;
    c.output.rerun = false;
    let ny = (width / h).round() as usize;
    let mut snaps = Vec::new();
    let t0 = std::time::Instant::now();
    let out = run_case(&c, &RunOptions::in_memory(1), |w| snaps.push(snapshot(w, h, ny))).expect("run");
    let secs = t0.elapsed().as_secs_f64();
    let log = out.world.get_resource::<CrackLog>().cloned().unwrap_or_default();
    let mesh = out.world.resource::<afem::resources::MeshGeometry>();
    let first = log
        .insertions
        .iter()
        .find(|i| i.1 == 0)
        .map(|&(inc, _, q, _, f)| (inc, q, f, mesh.mesh.centroid(q)))
        .expect("a 90° crack forms");
    // Shear lag of the model (1-D moduli Q̄11 of the two plies, interface stiffness along x).
    let q11 = |i: usize| {
        let m = c.ply_material(i);
        let d = 1.0 - m.nu12 * m.nu12 * m.e2 / m.e1;
        if c.plies[i].angle_deg.abs() < 1e-9 {
            m.e1 / d
        } else {
            m.e2 / d
        }
    };
    let (ta, tb) = (c.plies[0].thickness, c.plies[1].thickness);
    let (ea, eb) = (q11(0), q11(1));
    let k = out.summary.model.interface_stiffness[0][0];
    let lambda = (k * (1.0 / (ea * ta) + 1.0 / (eb * tb))).sqrt();
    let g_at_peak = SN * SN * (ea * ta + eb * tb) / (lambda * ea * eb * tb);
    Study {
        h,
        width,
        snaps,
        termination: out.termination,
        secs,
        first_insertion: first,
        lambda,
        g_at_peak,
    }
}

fn coarse() -> &'static Study {
    static S: OnceLock<Study> = OnceLock::new();
    // Nearly the case's own steps (ΔU = 0.00201 mm against 0.002), ending at U = 0.0785 mm, the
    // first increment past the first-crack displacement (≈ 0.0782 mm): keeps the run short.
    S.get_or_init(|| run_study(0.1, 10.0, 0.0785, 39))
}

fn full() -> &'static Study {
    static S: OnceLock<Study> = OnceLock::new();
    // The unmodified case (ΔU = 0.002 mm to U_max = 0.16 mm), for the #[ignore]d studies.
    S.get_or_init(|| run_study(0.1, 10.0, 0.16, 80))
}

fn fine() -> &'static Study {
    static S: OnceLock<Study> = OnceLock::new();
    // 2 mm strip, the same strain per step (ΔU = 0.0004 mm), to the same strain 0.8 %.
    S.get_or_init(|| run_study(0.05, 2.0, 0.016, 40))
}

fn open5(h: f64) -> &'static Study {
    static C: OnceLock<Study> = OnceLock::new();
    static F: OnceLock<Study> = OnceLock::new();
    // 5 mm strip, the case's strain steps (ΔU = 0.001 mm) to its strain of 1.6 %.
    let cell = if h > 0.075 { &C } else { &F };
    cell.get_or_init(|| run_study(h, 5.0, 0.08, 80))
}

/// (number of open cracks, median spacing between consecutive open cracks) at the first increment
/// at or above `sigma` (MPa).
fn open_at(s: &Study, sigma: f64) -> (usize, f64) {
    let p = s
        .snaps
        .iter()
        .find(|p| p.sigma >= sigma)
        .expect("the run reached the stress");
    let mut sp: Vec<f64> = p.open_lines.windows(2).map(|w| w[1] - w[0]).collect();
    sp.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (p.open_lines.len(), if sp.is_empty() { 0.0 } else { sp[sp.len() / 2] })
}

fn report(s: &Study) {
    eprintln!(
        "le = {} mm: {} increments in {:.1} s, {:?}; 1/λ = {:.4} mm, G(σ̂n) = {:.4} N/mm",
        s.h,
        s.snaps.len(),
        s.secs,
        s.termination,
        1.0 / s.lambda,
        s.g_at_peak
    );
    eprintln!("  inc      U (mm)   σ (MPa)  cracks  full-width  shared-lines  min/median row spacing (mm)  mean/min σn (MPa)  failed pts  max δn (mm)");
    for p in s.snaps.iter().filter(|p| p.cracks > 0) {
        let mut sp = p.spacings.clone();
        sp.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let (mn, md) = if sp.is_empty() {
            (0.0, 0.0)
        } else {
            (sp[0], sp[sp.len() / 2])
        };
        eprintln!(
            "  {:3}  {:.6}  {:8.3}  {:6}  {:10}  {:12}  {:8.3} / {:6.3}            {:7.2} / {:7.2}    {:8}  {:.3e}",
            p.inc,
            p.u,
            p.sigma,
            p.cracks,
            p.full_width,
            p.shared_lines,
            mn,
            md,
            p.t_mean,
            p.t_min,
            p.failed_points,
            p.open_max
        );
    }
    if let Some(p) = s.snaps.iter().rev().find(|p| p.cracks > 0) {
        let mut hist: BTreeMap<i64, usize> = BTreeMap::new();
        for &d in &p.spacings {
            *hist.entry((d / s.h).round() as i64).or_default() += 1;
        }
        eprintln!("  last increment: row spacings in units of le: {hist:?}");
    }
}

/// (first-crack stress by extrapolation, bracket low, bracket high).
fn first_crack(s: &Study) -> (f64, f64, f64) {
    let k = s.snaps.iter().position(|p| p.cracks > 0).expect("cracks");
    assert!(k > 0);
    let prev = &s.snaps[k - 1];
    assert!(prev.f_max < 1.0 && prev.f_max > 0.5);
    let sigma_fc = prev.sigma / prev.f_max.sqrt();
    let (_, _, f_ins, _) = s.first_insertion;
    let sigma_ins = prev.sigma * (f_ins / prev.f_max).sqrt();
    (sigma_fc, prev.sigma, sigma_ins)
}

fn check_first_crack(s: &Study) {
    report(s);
    let (fc, lo, hi) = first_crack(s);
    let target = 236.5; // σ̂n / 0.507 (case file, DESIGN.md 7.8)
    let (inc, quad, f, c) = s.first_insertion;
    eprintln!(
        "  first crack: σ = {fc:.3} MPa ({:+.2} % of {target:.1}), bracket [{lo:.3}, {hi:.3}]; inserted in increment {inc} in quad {quad} at ({:.3}, {:.3}) with f = {f:.5}",
        100.0 * (fc / target - 1.0),
        c[0],
        c[1]
    );
    assert!((fc / target - 1.0).abs() <= 0.02, "first crack at {fc} MPa");
    assert!(lo <= fc && fc <= hi * (1.0 + 1e-9), "bracket [{lo}, {hi}] ∌ {fc}");
    // Linearity before cracking (what the extrapolation relies on): σ/U and √f/U constant.
    let k = s.snaps.iter().position(|p| p.cracks > 0).unwrap();
    let pre = &s.snaps[k / 2..k];
    let r0 = pre[0].sigma / pre[0].u;
    let g0 = pre[0].f_max.sqrt() / pre[0].u;
    for p in pre {
        assert!((p.sigma / p.u / r0 - 1.0).abs() <= 1e-6);
        assert!((p.f_max.sqrt() / p.u / g0 - 1.0).abs() <= 1e-6);
    }
    // CLT at the strip centre before cracking.
    let prev = &s.snaps[k - 1];
    let ratio = prev.s90_centre / prev.sigma;
    eprintln!("  σ90/σ at the centre before cracking = {ratio:.4} (CLT {CLT_RATIO})");
    assert!((ratio / CLT_RATIO - 1.0).abs() <= 0.01);
    // The first crack starts in a free-edge row (Poisson-mismatch relaxation raises σ90 there).
    assert!(c[1] < s.h || c[1] > s.width - s.h, "first crack at y = {}", c[1]);
    // Invariants of the crack pattern.
    let mut last = 0;
    for p in &s.snaps {
        assert!(p.cracks >= last, "crack count decreased");
        last = p.cracks;
        assert!(p.skew <= 1e-9, "crack not along the fibres: {}", p.skew);
        for &d in &p.spacings {
            assert!(d >= 2.0 * s.h - 1e-9, "two crossings of a row {d} mm apart (< 2 le)");
        }
    }
}

#[test]
fn first_crack_stress_le_0p1() {
    check_first_crack(coarse());
}

#[test]
fn first_crack_stress_le_0p05() {
    check_first_crack(fine());
}

/// KNOWN MISS for the *inserted* cracks (physics/design, see the header; the open cracks do
/// follow the shear lag, see `open_crack_spacing_follows_shear_lag_and_not_the_mesh`; the
/// numbers below were measured before the case got its viscosity and longer run).
/// Expected by DESIGN.md 7.8 and the case file:
/// spacing set by the shear-lag stress recovery — at the first-crack load (σ90 within a few % of
/// σ̂n) a new crack needs σ∞(1 − e^(−λx)) ≥ σ̂n, i.e. x ≳ 3/λ = 0.48 mm, and the spacing
/// should not depend on le. Measured (working tree after 7397f53, with augmentation rolled back
/// on cut-backs): the smallest row spacing reaches the mesh limit 2·le within one increment of
/// the first crack and stays there.
/// * le = 0.1 mm (10 mm strip): first cracked increment (σ = 233.8 MPa) 34 cracks, none through
///   the width, min/median row spacing 0.40/0.60 mm (already below 3/λ); next increment
///   (234.9 MPa) 68 cracks, 0.20/0.30 mm; from 236.1 MPa 78 cracks, 0.20/0.20 mm; at U = 0.080 mm
///   (237.2 MPa) the row spacings are {2 le: 198, 3 le: 140, 4 le: 11, 5 le: 7, 6 le: 9, 7 le: 3,
///   8 le: 1, 9 le: 1}. (At 05ae3ae, without the rollback: 39 cracks at 232.8 MPa, 0.20 mm at
///   once, 57 cracks at 233.4 MPa.)
/// * le = 0.05 mm (2 mm strip): first cracked increment (234.8 MPa) 29 cracks, min/median
///   0.10/0.15 mm; 30 cracks at 236.3 MPa, where the run stops (NoConvergence at U = 0.01593 mm);
///   {2 le: 148, 3 le: 126, 4 le: 13, 5 le: 8, 6 le: 1, 8 le: 1}.
///
/// The cracks stay bridged: mean normal traction 110–117 MPa (0.91–0.98 σ̂n), no failed point,
/// largest opening 3e-5–1.2e-4 mm against δ3 = 4.2e-3 mm — as G(σ̂n) = 0.19 N/mm < GIc predicts.
#[test]
#[ignore = "known miss: spacing collapses to the blocking-rule limit 2·le (bridged cracks)"]
fn spacing_follows_shear_lag_recovery() {
    let (c, f) = (full(), fine());
    report(c);
    report(f);
    let min_first = |s: &Study| {
        let p = s.snaps.iter().find(|p| p.cracks > 1).expect("several cracks");
        p.spacings.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let (mc, mf) = (min_first(c), min_first(f));
    eprintln!(
        "min row spacing at the first cracked increment: le 0.1 → {mc:.3} mm, le 0.05 → {mf:.3} mm; 3/λ = {:.3} mm",
        3.0 / c.lambda
    );
    assert!(mc >= 3.0 / c.lambda, "le = 0.1: {mc} mm");
    assert!(mf >= 3.0 / f.lambda, "le = 0.05: {mf} mm");
    assert!((mc / mf - 1.0).abs() <= 0.25, "mesh dependent: {mc} vs {mf}");
}

/// Open cracks (a traction-free point; what a micrograph counts) follow the shear-lag recovery
/// and do not depend on the mesh, although the inserted (bridged) cracks sit at the mesh limit.
/// 5 mm strip, le = 0.1 and 0.05 mm, to a strain of 1.6 % (run time ≈ 1 + 4 min).
///
/// Reference: DESIGN.md 7.8 and the model's shear lag: a new open crack needs the 90° stress to
/// recover between its neighbours, σ∞(1 − e^(−λx)), so open cracks are at least a few 1/λ apart;
/// an isolated traction-free crack at σ90 = σ̂n releases G(σ̂n) = 0.19 N/mm < GIc, so cracks
/// open only above σ ≈ σ̂n √(GIc/G(σ̂n))/0.507 ≈ 268 MPa (bridged neighbours lower G further).
/// Tolerances: median open spacing ≥ 2/λ (0.32 mm) at 330 MPa, for both meshes; open-crack
/// counts of the two meshes within 25 % (±1 crack) at 330 and 355 MPa.
///
/// Measured (with `[solver] viscosity = 1`, `stall_tolerance = 1e-4` of the case): first open
/// crack at 300.4 MPa (le 0.1) and 294.7 MPa (le 0.05); at 330 MPa 8–11 and 9–10 open cracks,
/// median spacing 0.4–0.5 and 0.45–0.6 mm; at 355 MPa 14 and 12–14, 0.3 and 0.35–0.4 mm
/// (3/λ = 0.48 mm). Inserted cracks: 40 and 57 fibre lines, every second column.
#[test]
#[ignore = "run time ≈ 5 min (two 5 mm strips to 1.6 % strain)"]
fn open_crack_spacing_follows_shear_lag_and_not_the_mesh() {
    let (c, f) = (open5(0.1), open5(0.05));
    for s in [c, f] {
        assert!(s.termination.is_success(), "le {}: {:?}", s.h, s.termination);
        let first = s.snaps.iter().find(|p| !p.open_lines.is_empty()).map(|p| p.sigma);
        eprintln!("le {}: first open crack at {first:?} MPa", s.h);
    }
    for sigma in [330.0, 355.0] {
        let (nc, mc) = open_at(c, sigma);
        let (nf, mf) = open_at(f, sigma);
        eprintln!(
            "σ {sigma}: open cracks {nc} / {nf}, median spacing {mc:.3} / {mf:.3} mm, 2/λ = {:.3}",
            2.0 / c.lambda
        );
        let (a, b) = (nc as f64, nf as f64);
        assert!(
            (a - b).abs() <= (0.25 * a.max(b)).max(1.0),
            "σ {sigma}: {nc} vs {nf} open cracks"
        );
        if sigma == 330.0 {
            assert!(
                mc >= 2.0 / c.lambda && mf >= 2.0 / f.lambda,
                "median spacing {mc} / {mf}"
            );
        }
    }
}

/// BUG (systems/crack.rs `augment_elements`, blocking rule ~line 150, and placement): a fibre
/// line (element column) can hold two crack instances — one started from each free edge, where
/// σ90 is highest — which grow towards each other until the blocking rule ("no crack may enter
/// an element sharing a node with an element cut by a different crack of the same ply") stops
/// them one element apart; the ligament between them can never crack, and the two cracks never
/// join into one through-width crack. Expected: collinear cracks on the same fibre line merge when
/// their tips meet (or a new crack on a line already holding a crack tip becomes a continuation).
/// Measured: le = 0.1 mm: 2 such lines in the first cracked increment (34 cracks, none through the
/// width), 15–16 later (68–78 cracks, 6 through the width); le = 0.05 mm (2 mm strip): 4–5 (29–30
/// cracks, 4 through the width). (At 05ae3ae: 4 and then 14 of 39–57 cracks for le = 0.1.)
#[test]
#[ignore = "partial: collinear cracks now join when the element between them meets the criterion (le 0.1: 0 shared lines from 236.2 MPa), but at the first cracked increment 2 lines still hold two cracks with an uncracked ligament"]
fn one_crack_per_fibre_line() {
    let c = full();
    report(c);
    for p in &c.snaps {
        assert_eq!(
            p.shared_lines, 0,
            "increment {}: {} fibre lines hold two cracks",
            p.inc, p.shared_lines
        );
    }
}

/// The unmodified case (ΔU = 0.002 mm to U_max = 0.16 mm, stall rule and viscosity = 1 of the
/// case) runs to U_max. Measured with them: U_max reached at 395.3 MPa, 132 increments, 74
/// transverse cracks, 4.7 min on a shared machine. Before them (U_max = 0.12 mm, no viscosity,
/// last-iterate stall rule): Termination::NoConvergence at U = 0.0802 mm, σ = 237.6 MPa (78
/// transverse cracks), still on a rising load ("Newton did not converge in 25 iterations (relative
/// residual 3.5e-3); secant fallback: … 1.4e-4"); at 05ae3ae the same at U = 0.0800 mm,
/// σ = 236.4 MPa (57 cracks, ≈ 30 s), and le = 0.05 mm (10 mm strip) at U = 0.08003 mm,
/// σ = 235.5 MPa after 230 s.
#[test]
#[ignore = "run time ≈ 3–5 min (the full case to 1.6 % strain)"]
fn runs_to_max_displacement() {
    let s = full();
    report(s);
    assert!(s.termination.is_success(), "{:?}", s.termination);
}
