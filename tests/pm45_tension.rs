//! [±45] tension: the in-plane shear response of a ply from a laminate test (ASTM D3518 /
//! ISO 14129), DESIGN.md 3.4, case `assets/verification/pm45_tension.toml`.
//!
//! Reference: in a balanced [+45/−45] laminate under uniaxial σx (σy = 0), both plies carry the same
//! σx and, in the ply frame of a ±45° ply, τ12 = ∓σx/2 exactly and γ12 = ∓(εx − εy) exactly
//! (c² = s² = 1/2). With σx the nominal stress the interior therefore follows the ply's
//! Ramberg–Osgood curve
//!
//! ```text
//! εx − εy = γ(τ = σ/2) = τ/G12 + α (τ0/G12) (τ/τ0)^n,   G12 = 4340 MPa, τ0 = 30 MPa, α = 0.01, n = 6.8.
//! ```
//!
//! Tolerances, on every increment up to σ ≈ 151 MPa (past 140 MPa, τ12 ≈ 75 MPa):
//! * centre element of each ply: |τ12| = σ_nominal/2 within 1 % (the interior stress state equals
//!   the nominal one; the free-edge and end layers of width 1/λ ≈ 0.12 mm carry a fraction of a
//!   percent of the load differently);
//! * γ12 of the centre element (its own element-averaged strain in the ply frame) against the RO
//!   curve at σ_nominal/2, and against the curve at its own |τ12|: within 2 %. This is the primary
//!   check: the centre element (4.8 mm from every edge) is in the uniform interior state that the
//!   reference describes, so it tests the structural solution (equilibrium, ply coupling through
//!   the interface, the 45° rotations) together with the return mapping;
//! * εx − εy from the history's `nominal_strain_x/y` against the RO curve at σ_nominal/2: within
//!   2 % as well. These are what a test measures (extensometer / gauge averages) but they average
//!   over the whole strip, including the free-edge and end layers (width 1/λ ≈ 0.12 mm, a few % of
//!   the area) where each ply's τxy → 0 and the plies decouple; they agree with the interior only
//!   because those layers are thin (measured: 0.001 % here against 0.04 % for the centre element:
//!   the decoupled, more compliant edge layers carry a little less than the nominal stress, so the
//!   interior carries slightly more, |τ12| ≈ 1.0004 σ/2).
//!   `nominal_strain_x` = U/L is checked exactly (1e-12: it is the average of ∂u/∂x);
//! * `afem run` writes `nominal_strain_x` and `nominal_strain_y` columns to history.csv, equal
//!   (1e-12 relative) to the in-process history.
//! * The per-ply switch `plies[1].shear_nonlinearity = false` (the −45° ply linear in shear, the
//!   +45° ply Ramberg–Osgood): the centre element of the linear ply has γ12 = τ12/G12 to 1e-9
//!   at every increment, the other ply's centre follows the RO curve at its own
//!   |τ12| within 2 %, and once the RO ply yields (σ > 60 MPa) the linear ply carries the larger
//!   |τ12| (the plies share the strain; at equal γ12 the linear law gives the larger stress).

use std::path::{Path, PathBuf};

use afem::components::{ElementAverage, PlyElement};
use afem::config::CaseConfig;
use afem::pipeline::Termination;
use afem::resources::{History, MeshGeometry};
use afem::run::{run_case, RunOptions};

const G12: f64 = 4340.0;

fn gamma_ro(tau: f64) -> f64 {
    let (tau0, alpha, n) = (30.0, 0.01, 6.8);
    tau / G12 + alpha * (tau0 / G12) * (tau.abs() / tau0).powf(n) * tau.signum()
}

fn case_path() -> PathBuf {
    afem::source_root().join("assets/verification/pm45_tension.toml")
}

/// Centre-element state of one ply at one increment.
#[derive(Clone, Copy, Debug)]
struct Centre {
    ply: usize,
    stress_local: [f64; 3],
    strain_local: [f64; 3],
    stress_global: [f64; 3],
}

/// Per increment: (nominal stress, εx, εy, U, centre states of both plies).
type Row = (f64, f64, f64, f64, Vec<Centre>);

fn run() -> (Vec<Row>, Termination, f64) {
    run_with(&CaseConfig::load(&case_path()).expect("case loads"))
}

fn run_with(case: &CaseConfig) -> (Vec<Row>, Termination, f64) {
    let t0 = std::time::Instant::now();
    let mut rows: Vec<Row> = Vec::new();
    let out = run_case(case, &RunOptions::in_memory(1), |world| {
        let mesh = world.resource::<MeshGeometry>();
        let nodes = &mesh.mesh.nodes;
        let (cx, cy) = (5.0, 5.0);
        let mut q = world
            .try_query::<(&PlyElement, &ElementAverage)>()
            .expect("ply components registered");
        // The element whose centroid is nearest the centre of the strip, in each ply.
        let mut best: Vec<(f64, Centre)> = Vec::new();
        for (el, avg) in q.iter(world) {
            let c = el.nodes.iter().fold([0.0, 0.0], |acc, &n| {
                [acc[0] + 0.25 * nodes[n][0], acc[1] + 0.25 * nodes[n][1]]
            });
            let d = (c[0] - cx).hypot(c[1] - cy);
            let st = Centre {
                ply: el.ply_index,
                stress_local: avg.stress_local,
                strain_local: avg.strain_local,
                stress_global: avg.stress_global,
            };
            match best.iter_mut().find(|b| b.1.ply == el.ply_index) {
                Some(b) if d < b.0 => *b = (d, st),
                Some(_) => {}
                None => best.push((d, st)),
            }
        }
        for b in &best {
            assert!(b.0 < 1e-9, "no element centred on the strip centre");
        }
        best.sort_by_key(|b| b.1.ply);
        let h = world.resource::<History>();
        let r = h.rows.last().expect("a committed row");
        rows.push((
            r.nominal_stress_mpa,
            r.nominal_strain_x,
            r.nominal_strain_y,
            r.applied_displacement_mm,
            best.into_iter().map(|b| b.1).collect(),
        ));
    })
    .expect("run");
    let secs = t0.elapsed().as_secs_f64();
    (rows, out.termination, secs)
}

#[test]
fn pm45_follows_ramberg_osgood_in_the_centre() {
    let (rows, termination, secs) = run();
    println!("{} increments in {secs:.2} s, {termination:?}", rows.len());
    assert_eq!(termination, Termination::ReachedMaxDisplacement);
    let peak = rows.iter().map(|r| r.0).fold(0.0, f64::max);
    assert!(peak > 140.0, "peak nominal stress {peak} MPa must pass 140 MPa");

    let (mut e_tau, mut e_gc, mut e_gn, mut e_nom) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    println!("   U [mm]  σ [MPa]  |τ12|+45 |τ12|-45  γ12 centre  γ_RO(|τ12|)  γ_RO(σ/2)  εx−εy nominal");
    for (sigma, ex, ey, u, centre) in &rows {
        assert_eq!(centre.len(), 2);
        // εx averaged over the model is U/L exactly.
        assert!(
            (ex - u / 10.0).abs() <= 1e-12,
            "nominal εx {ex} vs U/L {} (the measure must average over the ply elements)",
            u / 10.0
        );
        let tau_nom = 0.5 * sigma;
        let g_nom = gamma_ro(tau_nom);
        for c in centre {
            let tau = c.stress_local[2].abs();
            let gam = c.strain_local[2].abs();
            // Sign: τ12 = −σx/2 in the +45° ply, +σx/2 in the −45° ply (same for γ12).
            let sign = if c.ply == 0 { -1.0 } else { 1.0 };
            assert!(c.stress_local[2] * sign > 0.0 && c.strain_local[2] * sign > 0.0);
            // Local identities of a 45° ply (exact): τ12 = ∓σx/2 + ... with σy, and
            // σx of the ply equal to the nominal stress in the interior.
            let sx = c.stress_global[0];
            let sy = c.stress_global[1];
            assert!(
                (c.stress_local[2] - sign * 0.5 * (sx - sy)).abs() <= 1e-9 * sx.abs(),
                "τ12 = ∓(σx − σy)/2 in a ±45° ply"
            );
            let et = (tau - tau_nom).abs() / tau_nom;
            let egc = (gam - gamma_ro(tau)).abs() / gamma_ro(tau);
            let egn = (gam - g_nom).abs() / g_nom;
            e_tau = e_tau.max(et);
            e_gc = e_gc.max(egc);
            e_gn = e_gn.max(egn);
            assert!(et < 0.01, "σ {sigma}: ply {} |τ12| {tau} vs σ/2 {tau_nom}", c.ply);
            assert!(
                egc < 0.02,
                "σ {sigma}: ply {} γ12 {gam} vs γ_RO(τ12) {}",
                c.ply,
                gamma_ro(tau)
            );
            assert!(egn < 0.02, "σ {sigma}: ply {} γ12 {gam} vs γ_RO(σ/2) {g_nom}", c.ply);
        }
        let gn = ex - ey;
        let en = (gn - g_nom).abs() / g_nom;
        e_nom = e_nom.max(en);
        assert!(en < 0.02, "σ {sigma}: nominal εx − εy {gn} vs γ_RO(σ/2) {g_nom}");
        println!(
            "  {u:.4}  {sigma:7.3}  {:7.3}  {:7.3}    {:.6}    {:.6}     {:.6}   {gn:.6}",
            centre[0].stress_local[2].abs(),
            centre[1].stress_local[2].abs(),
            centre[0].strain_local[2].abs(),
            gamma_ro(centre[0].stress_local[2].abs()),
            g_nom,
        );
    }
    println!(
        "max errors: |τ12| vs σ/2 {:.3} %, γ12 vs γ_RO(τ12) {:.3} %, γ12 vs γ_RO(σ/2) {:.3} %, \
         nominal εx−εy vs γ_RO(σ/2) {:.3} %",
        100.0 * e_tau,
        100.0 * e_gc,
        100.0 * e_gn,
        100.0 * e_nom
    );
}

#[test]
fn linear_shear_in_one_ply_only() {
    let mut case = CaseConfig::load(&case_path()).expect("case loads");
    case.plies[1].shear_nonlinearity = false;
    case.validate().expect("valid");
    let (rows, termination, _) = run_with(&case);
    assert_eq!(termination, Termination::ReachedMaxDisplacement);
    let mut yielded = 0;
    for (sigma, _, _, _, centre) in &rows {
        let (ro, lin) = (&centre[0], &centre[1]);
        let (tau_l, gam_l) = (lin.stress_local[2], lin.strain_local[2]);
        assert!(
            (gam_l - tau_l / G12).abs() <= 1e-9 * gam_l.abs().max(1e-12),
            "σ {sigma}: the linear ply's γ12 {gam_l} vs τ12/G12 {}",
            tau_l / G12
        );
        let tau = ro.stress_local[2].abs();
        let gam = ro.strain_local[2].abs();
        assert!(
            (gam - gamma_ro(tau)).abs() <= 0.02 * gamma_ro(tau),
            "σ {sigma}: the RO ply's γ12 {gam} vs γ_RO(τ12) {}",
            gamma_ro(tau)
        );
        if *sigma > 60.0 {
            yielded += 1;
            assert!(
                tau_l.abs() > tau,
                "σ {sigma}: linear ply |τ12| {} vs RO ply {tau}",
                tau_l.abs()
            );
        }
    }
    assert!(yielded >= 3, "the run must pass 60 MPa for several increments");
}

/// The switch reaches the ply laws: the −45° ply without its RO law, the +45° ply with it, and
/// the global mechanism switch over both.
#[test]
fn per_ply_switch_sets_the_ply_law() {
    let mut case = CaseConfig::load(&case_path()).expect("case loads");
    case.plies[1].shear_nonlinearity = false;
    assert!(afem::model::ply_law(&case, 0).shear.is_some());
    assert!(afem::model::ply_law(&case, 1).shear.is_none());
    case.mechanisms.shear_nonlinearity = false;
    assert!(afem::model::ply_law(&case, 0).shear.is_none());
}

#[test]
fn binary_writes_nominal_strain_columns() {
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("pm45_tension_binary_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_afem"))
        .arg("run")
        .arg(case_path())
        .arg("--out")
        .arg(&out_dir)
        .args(["--quiet", "--no-rerun", "--threads", "1", "--increments", "10"])
        .output()
        .expect("afem runs");
    assert!(
        status.status.success(),
        "afem run failed: {}",
        String::from_utf8_lossy(&status.stderr)
    );
    let text = std::fs::read_to_string(out_dir.join("history.csv")).expect("history.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("history.csv has no `{name}` column: {header:?}"))
    };
    let (ix, iy, iu) = (
        col("nominal_strain_x"),
        col("nominal_strain_y"),
        col("applied_displacement_mm"),
    );
    let csv: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().expect("number")).collect())
        .collect();
    assert_eq!(csv.len(), 10, "one row per increment");

    // The same run in process.
    let mut case = CaseConfig::load(&case_path()).unwrap();
    case.load.increments = 10;
    case.validate().unwrap();
    let out = run_case(&case, &RunOptions::in_memory(1), |_| {}).unwrap();
    let h = out.world.resource::<History>();
    assert_eq!(h.rows.len(), csv.len());
    for (row, m) in csv.iter().zip(&h.rows) {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-300);
        assert!(close(row[iu], m.applied_displacement_mm));
        assert!(
            close(row[ix], m.nominal_strain_x),
            "{} vs {}",
            row[ix],
            m.nominal_strain_x
        );
        assert!(
            close(row[iy], m.nominal_strain_y),
            "{} vs {}",
            row[iy],
            m.nominal_strain_y
        );
        assert!(row[ix] > 0.0 && row[iy] < 0.0, "tension: εx > 0, εy < 0");
    }
    let last = csv.last().unwrap();
    println!(
        "history.csv last row: nominal_strain_x = {:e}, nominal_strain_y = {:e}",
        last[ix], last[iy]
    );
    let _ = std::fs::remove_dir_all(&out_dir);
}
