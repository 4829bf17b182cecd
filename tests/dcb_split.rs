//! In-plane double cantilever (DESIGN.md 7.6): a 0° E-glass/913 strip opened at one end splits
//! along its mid-line by augmentation (no pre-placed crack), case
//! `assets/verification/dcb_split.toml`: 12 × 2 mm, arms h = 1 mm, B = 0.127 mm, a starter notch
//! of a0 = 2 mm (the mid-line element row removed), le = 0.05 mm (240 × 39 elements).
//!
//! ```text
//!   δ/2 ↑  ┌──────────────────────────────────────────┐▒
//!          │          upper arm, h = 1 mm             │▒
//!          ╞════notch a0════╡~~split (augmentation)~~>│▒ clamped
//!          │          lower arm                       │▒ (x = 12 mm)
//!   δ/2 ↓  └──────────────────────────────────────────┘▒
//! ```
//!
//! Reference: beam theory with root-rotation correction, G = 12P²(a + χh)²/(E1 B² h³),
//! δ = 8P(a + χh)³/(E1 B h³), χ = 1.405. On the propagation branch G = GIc gives
//! P(δ) = [8 (GIc E1 B² h³/12)^{3/2} / (E1 B h³ δ)]^{1/2}, independent of a. Compared for
//! δ ≥ 0.2 mm (split past the notch by more than 2h).
//!
//! Tolerances and what is asserted:
//! * `dcb_converges_to_beam_theory` (le = 0.1 and 0.05 mm): the load is mesh-convergent towards
//!   beam theory. The branch-mean error at 0.05 is at most 0.4 × the one at 0.1 (order ≥ 1.3)
//!   and within 5 %; the Richardson extrapolation of the branch mean (second order, measured
//!   below) is within 2 % of beam theory; the work not accounted for on each increment shrinks
//!   with le (mean at 0.05 below 0.7 × the mean at 0.1).
//! * `dcb_within_5_percent_of_beam_theory_for_two_fine_meshes` (#[ignore]d for run time): the
//!   issue's criterion, every point within 5 % of beam theory, at le = 0.035 and 0.025 mm.
//! * `dcb_split_runs_along_the_mid_line`: every cut element on the mid-line, the split starts
//!   at the notch root, and the crack energy lies between GIc·B·(fully open length) and
//!   GIc·B·(cut length) (each point dissipates at most GIc per unit area, exactly GIc when failed).
//!
//! Measured (`cargo test --release --test dcb_split -- --include-ignored --nocapture`), P/P_beam
//! on δ ∈ [0.2, 0.4] mm, 20 increments:
//! le = 0.1: 1.113–1.164 (mean 1.144); le = 0.05: 1.030–1.053 (mean 1.043); le = 0.035:
//! 1.013–1.025; le = 0.025: 1.007–1.015 (mean 1.010). Error ratio 0.30 then 0.23: second order. Work not accounted for
//! per increment (released at insertions, at fixed δ, beyond what the cohesive law dissipates —
//! the crack tip advances by whole elements): 13–21 % (le 0.1), 7–10 % (0.05), 5–9 % (0.035),
//! 4–8 % (0.025).
//! KNOWN MISS: DESIGN.md 5 asks for the energy balance within 1 %; these meshes do not reach it
//! (it converges, more slowly than the load).
//!
//! Growth check: an element ahead of a tip uses the stress extrapolated to the tip point
//! (`[cracking] growth_stress = "tip"`, the default). With the element average of DESIGN.md 3.2
//! instead, the advance lags and le = 0.1 gives P ≈ 1.75 × beam theory (recorded before the
//! change: the element ahead reaches f = 1 on average only when the stress at the tied tip is far
//! above σ̂n).

use afem::components::{CrackInstance, CrackKind, SegmentPoints};
use afem::config::CaseConfig;
use afem::resources::History;
use afem::run::{run_case, RunOptions, RunOutcome};

const E1: f64 = 43900.0;
const B: f64 = 0.127;
const H: f64 = 1.0;
const GIC: f64 = 0.25;
const NOTCH: f64 = 2.0;

fn beam_load(delta: f64) -> f64 {
    (8.0 * (GIC * E1 * B * B * H.powi(3) / 12.0).powf(1.5) / (E1 * B * H.powi(3) * delta)).sqrt()
}

/// The case at element size `le` (rows: an odd count with about `2h/le` rows).
fn case(le: f64) -> CaseConfig {
    let path = afem::source_root().join("assets/verification/dcb_split.toml");
    let mut case = CaseConfig::load(&path).unwrap();
    let GeometryLen { length, width } = geometry(&case);
    case.mesh.element_size = le;
    case.mesh.nx = Some((length / le).round() as usize);
    let ny = (width / le).round() as usize;
    case.mesh.ny = Some(if ny % 2 == 0 { ny - 1 } else { ny });
    case
}

struct GeometryLen {
    length: f64,
    width: f64,
}

fn geometry(case: &CaseConfig) -> GeometryLen {
    match &case.geometry {
        afem::config::GeometryConfig::Strip { length, width } => GeometryLen {
            length: *length,
            width: *width,
        },
        _ => panic!("the DCB case is a strip"),
    }
}

/// Per row with δ ≥ 0.2 mm: (δ, P/P_beam, share of the increment's work not accounted for).
fn branch(o: &RunOutcome) -> Vec<(f64, f64, f64)> {
    let h = o.world.resource::<History>();
    let mut out = Vec::new();
    for (a, b) in h.rows.iter().zip(h.rows.iter().skip(1)) {
        let d = b.applied_displacement_mm;
        let dw = b.external_work_mj - a.external_work_mj;
        let loss =
            (dw - (b.stored_energy_mj - a.stored_energy_mj) - (b.dissipated_energy_mj - a.dissipated_energy_mj)) / dw;
        let ratio = b.reaction_force_n / beam_load(d);
        println!(
            "δ {d:.3} mm: P {:.4} N, P/P_beam {ratio:.4}, work not accounted for {:.1} %",
            b.reaction_force_n,
            100.0 * loss
        );
        if d >= 0.2 - 1e-9 {
            out.push((d, ratio, loss));
        }
    }
    assert!(
        out.len() >= 5,
        "the run reached δ = {:?}",
        h.rows.last().map(|r| r.applied_displacement_mm)
    );
    out
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n as f64
}

#[test]
fn dcb_converges_to_beam_theory() {
    let mut runs = Vec::new();
    for le in [0.1, 0.05] {
        println!("le = {le} mm");
        let o = run_case(&case(le), &RunOptions::in_memory(1), |_| {}).unwrap();
        assert!(o.termination.is_success(), "{:?}", o.termination);
        runs.push(branch(&o));
    }
    let e: Vec<f64> = runs.iter().map(|b| mean(b.iter().map(|r| r.1)) - 1.0).collect();
    let loss: Vec<f64> = runs.iter().map(|b| mean(b.iter().map(|r| r.2))).collect();
    let extrapolated = e[1] + (e[1] - e[0]) / 3.0;
    println!(
        "branch-mean P/P_beam − 1: le 0.1 {:.4}, le 0.05 {:.4}, Richardson (2nd order) {extrapolated:.4}; \
         mean work not accounted for {:.3} / {:.3}",
        e[0], e[1], loss[0], loss[1]
    );
    assert!(e[1].abs() <= 0.4 * e[0].abs(), "not converging: {e:?}");
    assert!(e[1].abs() <= 0.05, "le = 0.05: branch-mean error {}", e[1]);
    assert!(extrapolated.abs() <= 0.02, "extrapolated error {extrapolated}");
    assert!(loss[1] <= 0.7 * loss[0], "energy loss not shrinking: {loss:?}");
}

#[test]
#[ignore = "run time (≈ 6 min): the issue's pointwise 5 % for two element sizes, le = 0.035 and 0.025 mm"]
fn dcb_within_5_percent_of_beam_theory_for_two_fine_meshes() {
    for le in [0.035, 0.025] {
        println!("le = {le} mm");
        let o = run_case(&case(le), &RunOptions::in_memory(1), |_| {}).unwrap();
        for (d, ratio, _) in branch(&o) {
            assert!((ratio - 1.0).abs() <= 0.05, "le {le}, δ {d}: P/P_beam = {ratio}");
        }
    }
}

#[test]
fn dcb_split_runs_along_the_mid_line() {
    let mut c = case(0.1);
    c.load.max_displacement = 0.3;
    c.load.increments = 15;
    let mut o = run_case(&c, &RunOptions::in_memory(1), |_| {}).unwrap();
    let mesh = o.world.resource::<afem::resources::MeshGeometry>().clone();
    let mut q = o.world.query::<&CrackInstance>();
    let split = q
        .iter(&o.world)
        .filter(|c| c.kind == CrackKind::Splitting)
        .max_by_key(|c| c.quads.len())
        .expect("a split formed")
        .clone();
    for &quad in &split.quads {
        let c = mesh.mesh.centroid(quad);
        assert!((c[1] - H).abs() < 1e-9, "cut element off the mid-line at {c:?}");
    }
    assert!(
        split.tips.iter().any(|t| (t.point[0] - NOTCH).abs() < 1e-9),
        "the split starts at the notch root: tips {:?}",
        split.tips
    );
    let cut = split.tips.iter().map(|t| t.point[0]).fold(0.0, f64::max) - NOTCH;
    // Fully open length: the cut elements all of whose cohesive points have failed.
    let mut open = 0.0;
    let mut n_seg = 0;
    let mut qs = o.world.query::<(&SegmentPoints, &afem::components::CohesiveSegment)>();
    for (pts, seg) in qs.iter(&o.world) {
        n_seg += 1;
        if pts.committed.iter().all(|p| p.failed) {
            open += ((seg.b[0] - seg.a[0]).powi(2) + (seg.b[1] - seg.a[1]).powi(2)).sqrt();
        }
    }
    assert_eq!(n_seg, split.quads.len(), "one cohesive segment per cut element");
    let h = o.world.resource::<History>();
    let dc = h.rows.last().unwrap().crack_energy_mj;
    println!(
        "split cut {cut:.3} mm, fully open {open:.3} mm, crack energy {dc:.5} mJ in [{:.5}, {:.5}]",
        GIC * B * open,
        GIC * B * cut
    );
    assert!(cut > 3.0 * H, "split {cut} mm");
    assert!(dc >= GIC * B * open * (1.0 - 1e-6), "less than GIc per failed area");
    assert!(dc <= GIC * B * cut * (1.0 + 1e-6), "more than GIc per cut area");
}
