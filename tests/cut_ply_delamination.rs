//! Cut-ply delamination plateau (DESIGN.md 7.5) on the 1-D [90/0] E-glass/913 strip of
//! `assets/verification/cut_ply_delamination.toml`.
//!
//! Reference (linear-elastic fracture mechanics of the shear-lag membrane model). The 90° ply "a" is cut
//! through at the loaded end x = L (its end there is traction free, `loaded_plies = [1]`), the 0° ply "b"
//! carries the end load N per unit width. Behind a delamination tip ply a is unloaded and ply b strains
//! N/(E_b t_b); far ahead both plies strain N/(E_a t_a + E_b t_b). The energy released per unit of new
//! delaminated area is therefore G = N² E_a t_a / (2 E_b t_b (E_a t_a + E_b t_b)), independent of the crack
//! length, and setting G = GIIc gives the steady load (plateau)
//!
//! ```text
//!     N_c = sqrt(2 GIIc E_b t_b (E_a t_a + E_b t_b) / (E_a t_a)).
//! ```
//!
//! Moduli. The case suppresses u_y everywhere (`fix_uy_everywhere`), so every ply deforms with ε_y = 0
//! and σ_x = Q̄11 ε_x (plane strain in y, plane stress through the thickness): E_b = Q11 = E1/(1 − ν12ν21)
//! = 45 331 MPa for the 0° ply and E_a = Q22 = E2/(1 − ν12ν21) = 15 902 MPa for the 90° ply
//! (ν21 = ν12 E2/E1). With t = 0.127 mm: E_a t_a = 2019.6 N/mm, E_b t_b = 5757.1 N/mm and
//! N_c = 199.758 N/mm. (The uniaxial moduli E2, E1, which apply to a narrow strip with u_y free, would give
//! 196.58 N/mm, 1.6 % lower; the FE must pick the Q̄11 value, so the finest-mesh check is also made at
//! 0.2 %, tight enough to tell the two apart.)
//!
//! Softening zone. With β = E_a t_a E_b t_b/(E_a t_a + E_b t_b) = 1495.1 N/mm the sliding obeys β δ'' = τ(δ).
//! For a rigid-softening interface (K → ∞) the zone is l∞ = (π/2)·sqrt(2βGIIc)/τ̂ = 1.019 mm (DESIGN.md 7.5),
//! which sets the element sizes below. With the physical stiffness K = 5.92e4 N/mm³ (δ1 = τ̂/K) the elastic
//! shear-lag region ahead (δ = δ1 e^{λs}, λ² = K/β) shortens the zone to
//! l = atan(ω(δ3 − δ1)/(λ δ1))/ω, ω² = τ̂/(β(δ3 − δ1)), i.e. l = 0.832 mm; the FE softening zone
//! (points with δ1 < δmax < δ3, not failed) is checked against this value.
//!
//! Energy. Each fully failed point has dissipated exactly GIIc per unit area, the points of the
//! softening zone a part of it, so E_d = GIIc·A + E_zone. In steady propagation the zone translates
//! unchanged, so (i) the *increments* of delamination energy over increments of failed area equal
//! GIIc (checked between the first and the last plateau increment, and as a least-squares slope over
//! the plateau); (ii) the total minus the zone correction, (E_d − E_zone)/A, equals GIIc, with
//! E_zone = ∫ [G(δ) − ½ f(δ) δ] ds = 0.3081 mJ per mm of width integrated over the zone profile above;
//! (iii) independently of the cohesive bookkeeping, (ΔW_ext − ΔU_stored)/ΔA, the energy the structure
//! releases per unit of new crack area, equals GIIc.
//!
//! Tolerances: plateau load within 2 % of N_c on every mesh and 0.2 % on the finest; the largest
//! deviation of F/width from N_c over the plateau must decrease from mesh to mesh at least as fast
//! as the element size (h = 0.4, 0.2, 0.1, 0.05, 0.025, 0.0125 mm, i.e. l∞/h = 2.5 to 81; a
//! first-order bound, measured about second order); energy ratios within 2 % (and E_zone
//! within 2 % of its reference on the finest mesh; steady over the plateau, between its first and
//! last increment, within the larger of 2 % of it and GIIc·h/2 per unit width, the toughness of one
//! station of integration points, by which the zone's content changes as the tip passes a station:
//! measured 0.075, 0.008, 0.010, 0.013, 1e-4 and 1e-4 mJ for h = 0.4 … 0.0125 mm); energy balance
//! |W − U − D|/W ≤ 1 % on every increment; softening-zone length within 5 % of l on the finest mesh,
//! and the reported `process_zone_area_mm2` equal to it (1e-9 mm²) and within 5 % + h of l on every
//! plateau increment.
//! "Plateau" = increments whose delaminated length exceeds 2 mm, well past the zone; the crack tip
//! stays ≥ 8 mm from the clamped end x = 0 (1/λ = 0.16 mm), so the far field is uniform.
//!
//! Path following. Where the cohesive zone completes (U ≈ 0.52 mm) the discrete equilibrium path
//! snaps back (the reduced tangent turns indefinite as the next point passes the peak traction),
//! and plain displacement control stops there on most meshes. The case follows the path (DESIGN.md
//! 5): from the first failed attempt, dissipation control with at most 0.2 mJ per increment
//! (`solver.max_dissipation_step`), so that every mesh here reaches U_max with about 40 plateau
//! increments; every step's τ is checked against that cap, and every run ends at U_max itself
//! (DESIGN.md 5: "stop … at U_max"; to 1e-12), where a last dissipation step would pass it.

use std::path::PathBuf;
use std::sync::OnceLock;

use afem::cohesive::CohesivePoint;
use afem::components::{InterfaceElement, InterfacePoints};
use afem::config::CaseConfig;
use afem::pipeline::Termination;
use afem::resources::{History, InterfaceModel, InterfaceModels, Measures};
use afem::run::{run_case, RunOptions};

const WIDTH: f64 = 1.0;
const T: f64 = 0.127;
/// Delaminated length beyond which the propagation is taken as steady (mm).
const PLATEAU_FROM: f64 = 2.0;
/// Meshes along x (h = 20/nx mm), coarsest first.
const MESHES: [usize; 6] = [50, 100, 200, 400, 800, 1600];

fn case_path() -> PathBuf {
    afem::source_root().join("assets/verification/cut_ply_delamination.toml")
}

/// Reference values from the material card (not from the solver).
struct Reference {
    ea_ta: f64,
    eb_tb: f64,
    n_c: f64,
    n_c_uniaxial: f64,
    g_iic: f64,
    tau: f64,
    /// Rigid-softening zone length (π/2)·sqrt(2βGIIc)/τ̂ (mm).
    zone_rigid: f64,
    /// Zone length with the elastic shear-lag region ahead (mm).
    zone: f64,
    delta1: f64,
    delta3: f64,
    /// Energy dissipated inside the steady softening zone per unit width (mJ/mm):
    /// ∫ [G(δ) − ½ f(δ) δ] ds over the zone profile δ(s).
    zone_energy: f64,
}

fn reference(case: &CaseConfig, k: f64) -> Reference {
    let m = case.ply_material(0);
    assert_eq!(case.ply_material(1), m, "both plies are E-glass/913");
    assert_eq!(case.plies[0].angle_deg, 90.0);
    assert_eq!(case.plies[1].angle_deg, 0.0);
    assert!(case.boundary.fix_uy_everywhere);
    let c = m.cohesive.expect("cohesive card");
    let nu21 = m.nu12 * m.e2 / m.e1;
    let d = 1.0 - m.nu12 * nu21;
    let ea_ta = m.e2 / d * case.plies[0].thickness;
    let eb_tb = m.e1 / d * case.plies[1].thickness;
    let n_c = (2.0 * c.g_iic * eb_tb * (ea_ta + eb_tb) / ea_ta).sqrt();
    let (ua, ub) = (m.e2 * T, m.e1 * T);
    let n_c_uniaxial = (2.0 * c.g_iic * ub * (ua + ub) / ua).sqrt();
    let beta = ea_ta * eb_tb / (ea_ta + eb_tb);
    let zone_rigid = std::f64::consts::FRAC_PI_2 * (2.0 * beta * c.g_iic).sqrt() / c.tau_s;
    let delta1 = c.tau_s / k;
    let delta3 = 2.0 * c.g_iic / c.tau_s;
    let lambda = (k / beta).sqrt();
    let omega = (c.tau_s / (beta * (delta3 - delta1))).sqrt();
    let zone = (omega * (delta3 - delta1) / (lambda * delta1)).atan() / omega;
    // Steady zone profile δ(s) = δ3 − (δ3 − δ1) cos ωs + (λδ1/ω) sin ωs, s ∈ [0, l]; on it each point
    // has dissipated G(δ) − ½ f(δ) δ with G(δ) = Γ − ½ f(δ)(δ3 − δ), f(δ) = τ̂ (δ3 − δ)/(δ3 − δ1).
    let n = 20_000;
    let zone_energy: f64 = (0..n)
        .map(|i| {
            let s = (i as f64 + 0.5) / n as f64 * zone;
            let d = delta3 - (delta3 - delta1) * (omega * s).cos() + lambda * delta1 / omega * (omega * s).sin();
            let f = c.tau_s * (delta3 - d) / (delta3 - delta1);
            (c.g_iic - 0.5 * f * (delta3 - d) - 0.5 * f * d) * zone / n as f64
        })
        .sum();
    Reference {
        ea_ta,
        eb_tb,
        n_c,
        n_c_uniaxial,
        g_iic: c.g_iic,
        tau: c.tau_s,
        zone_rigid,
        zone,
        delta1,
        delta3,
        zone_energy,
    }
}

/// One mesh's run, reduced to what the checks need.
struct MeshRun {
    nx: usize,
    h: f64,
    termination: Termination,
    rows: Vec<Measures>,
    /// Final softening-zone length: points with δ1 < δmax < δ3, not failed (mm).
    zone_length: f64,
    interface_stiffness: f64,
    seconds: f64,
    /// Dissipation control: the switch (U, mm) and the largest τ of a converged step (mJ).
    switched_at: Option<f64>,
    largest_tau: f64,
}

impl MeshRun {
    fn plateau(&self) -> Vec<&Measures> {
        self.rows
            .iter()
            .filter(|r| r.delaminated_area_mm2 / WIDTH >= PLATEAU_FROM)
            .collect()
    }
}

fn run_mesh(nx: usize) -> MeshRun {
    let mut case = CaseConfig::load(&case_path()).expect("case loads");
    case.mesh.nx = Some(nx);
    case.validate().expect("valid case");
    let length = match case.geometry {
        afem::config::GeometryConfig::Strip { length, .. } => length,
        _ => panic!("strip expected"),
    };
    let t0 = std::time::Instant::now();
    let out = run_case(&case, &RunOptions::in_memory(1), |_| {}).expect("run");
    let seconds = t0.elapsed().as_secs_f64();
    let mut world = out.world;
    let law = match world.resource::<InterfaceModels>().0[0] {
        InterfaceModel::Cohesive(l) => l,
        InterfaceModel::Elastic { .. } => panic!("delamination must be on"),
    };
    let (d1, d3) = (law.modes[1].delta1(), law.modes[1].delta3());
    let rows = world.resource::<History>().rows.clone();
    let pf = *world.resource::<afem::pipeline::PathFollowingStats>();
    let mesh_area = {
        let g = world.resource::<afem::resources::MeshGeometry>();
        (0..g.mesh.quads.len()).map(|q| g.mesh.quad_area(q)).collect::<Vec<_>>()
    };
    let mut zone_area = 0.0;
    let mut q = world.query::<(&InterfaceElement, &InterfacePoints)>();
    for (ie, ip) in q.iter(&world) {
        for p in &ip.committed {
            let p: &CohesivePoint = p;
            let m = p.max_separation[1];
            if !p.failed && m > d1 && m < d3 {
                zone_area += mesh_area[ie.quad] / 4.0;
            }
        }
    }
    MeshRun {
        nx,
        h: length / nx as f64,
        termination: out.termination,
        rows,
        zone_length: zone_area / WIDTH,
        interface_stiffness: law.modes[1].stiffness,
        seconds,
        switched_at: pf.switched_at_mm,
        largest_tau: pf.step_range_mj[1],
    }
}

fn runs() -> &'static (Reference, Vec<MeshRun>) {
    static RUNS: OnceLock<(Reference, Vec<MeshRun>)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let runs: Vec<MeshRun> = MESHES.iter().map(|&nx| run_mesh(nx)).collect();
        let case = CaseConfig::load(&case_path()).expect("case loads");
        let r = reference(&case, runs[0].interface_stiffness);
        for m in &runs {
            let pl = m.plateau();
            let soft: Vec<&Measures> = m
                .rows
                .windows(2)
                .filter(|w| w[1].delamination_energy_mj > w[0].delamination_energy_mj)
                .map(|w| &w[1])
                .collect();
            let avg =
                |v: &[&Measures]| v.iter().map(|r| r.newton_iterations).sum::<usize>() as f64 / v.len().max(1) as f64;
            eprintln!(
                "nx {} (h {:.4} mm, l∞/h {:.1}): {:?}, {} increments, {:.2} s; Newton iterations per \
                 increment: softening {:.2} ({} incs), plateau {:.2} ({} incs); final delaminated \
                 length {:.3} mm, softening zone {:.4} mm; dissipation control from U = {:?} mm, \
                 largest τ {:.4} mJ",
                m.nx,
                m.h,
                r.zone_rigid / m.h,
                m.termination,
                m.rows.len(),
                m.seconds,
                avg(&soft),
                soft.len(),
                avg(&pl),
                pl.len(),
                m.rows.last().map(|r| r.delaminated_area_mm2).unwrap_or(0.0) / WIDTH,
                m.zone_length,
                m.switched_at,
                m.largest_tau
            );
        }
        (r, runs)
    })
}

#[test]
fn reference_values_are_the_q11_ones() {
    let case = CaseConfig::load(&case_path()).expect("case loads");
    let r = reference(&case, 5.9e4);
    // Hand values (header): guards the derivation against a silently changed material card.
    assert!((r.ea_ta - 2019.56).abs() < 0.01, "E_a t_a = {}", r.ea_ta);
    assert!((r.eb_tb - 5757.06).abs() < 0.01, "E_b t_b = {}", r.eb_tb);
    assert!((r.n_c - 199.758).abs() < 1e-3, "N_c = {}", r.n_c);
    assert!((r.n_c_uniaxial - 196.579).abs() < 1e-3);
    assert!((r.zone_rigid - 1.0186).abs() < 1e-4, "l∞ = {}", r.zone_rigid);
    assert!(r.tau == 80.0 && r.g_iic == 0.9);
    assert!(r.delta1 < r.delta3);
}

#[test]
fn every_mesh_reaches_the_plateau_and_grows_several_mm() {
    let (_, runs) = runs();
    let case = CaseConfig::load(&case_path()).expect("case loads");
    let cap = case
        .solver
        .max_dissipation_step
        .expect("the case caps its dissipation steps");
    let u_max = case.load.max_displacement;
    for m in runs {
        assert_eq!(
            m.termination,
            Termination::ReachedMaxDisplacement,
            "nx {}: the run must reach U_max",
            m.nx
        );
        // It ends at U_max itself: a dissipation step past it is refused, and a displacement
        // step to U_max ends the run (the stepper's rule; before it the last step went on to
        // 0.6216 mm on the case's own mesh).
        let u_end = m.rows.last().unwrap().applied_displacement_mm;
        assert!(
            (u_end - u_max).abs() <= 1e-12 * u_max,
            "nx {}: the run ended at U = {u_end} mm, not at U_max = {u_max} mm",
            m.nx
        );
        let a = m.rows.last().unwrap().delaminated_area_mm2 / WIDTH;
        assert!(a > 8.0, "nx {}: delamination grew only {a} mm", m.nx);
        assert!(a < 15.0, "nx {}: delamination {a} mm too close to x = 0", m.nx);
        assert!(
            m.switched_at.is_none() || m.largest_tau <= cap,
            "nx {}: a dissipation step of {} mJ above the cap {cap} mJ",
            m.nx,
            m.largest_tau
        );
        assert!(
            m.plateau().len() >= 30,
            "nx {}: {} plateau increments",
            m.nx,
            m.plateau().len()
        );
    }
}

#[test]
fn plateau_load_matches_n_c_and_converges_with_the_mesh() {
    let (r, runs) = runs();
    let mut errors = Vec::new();
    for m in runs {
        let pl = m.plateau();
        assert!(!pl.is_empty(), "nx {}: no plateau", m.nx);
        let f: Vec<f64> = pl.iter().map(|r| r.reaction_force_n / WIDTH).collect();
        let mean = f.iter().sum::<f64>() / f.len() as f64;
        let dev = f.iter().map(|x| (x - r.n_c).abs() / r.n_c).fold(0.0, f64::max);
        let peak = m.rows.iter().map(|x| x.reaction_force_n / WIDTH).fold(0.0, f64::max);
        eprintln!(
            "nx {}: N_c {:.4} N/mm, FE plateau mean {:.4} ({:+.4} %), range [{:.4}, {:.4}], largest \
             deviation {:.4} %, peak {:.4} N/mm",
            m.nx,
            r.n_c,
            mean,
            100.0 * (mean / r.n_c - 1.0),
            f.iter().cloned().fold(f64::INFINITY, f64::min),
            f.iter().cloned().fold(0.0, f64::max),
            100.0 * dev,
            peak
        );
        assert!(
            dev < 0.02,
            "nx {}: plateau deviates {:.3} % from N_c",
            m.nx,
            100.0 * dev
        );
        errors.push((m.h, dev, mean));
    }
    for w in errors.windows(2) {
        let order = (w[0].1 / w[1].1).ln() / (w[0].0 / w[1].0).ln();
        eprintln!(
            "h {} → {}: largest plateau deviation {:.3e} → {:.3e}, observed order {order:.2}",
            w[0].0, w[1].0, w[0].1, w[1].1
        );
        assert!(
            w[1].1 * (w[0].0 / w[1].0) <= w[0].1,
            "the plateau error must drop at least as fast as the element size: h {} → {:.3e}, h {} → {:.3e}",
            w[0].0,
            w[0].1,
            w[1].0,
            w[1].1
        );
    }
    let (_, dev, mean) = *errors.last().unwrap();
    assert!(dev < 0.002, "finest mesh: deviation {:.4} % ≥ 0.2 %", 100.0 * dev);
    // The Q̄11 value, not the uniaxial one.
    assert!(
        (mean - r.n_c).abs() < 0.1 * (r.n_c - r.n_c_uniaxial),
        "finest mesh plateau {mean} is not the Q̄11 value {} (uniaxial {})",
        r.n_c,
        r.n_c_uniaxial
    );
}

#[test]
fn delamination_energy_is_g_iic_per_unit_of_new_area() {
    let (r, runs) = runs();
    for m in runs {
        let pl = m.plateau();
        let (first, last) = (pl[0], pl[pl.len() - 1]);
        let da = last.delaminated_area_mm2 - first.delaminated_area_mm2;
        assert!(da > 5.0 * WIDTH, "nx {}: only {da} mm² of plateau growth", m.nx);
        let ratio = (last.delamination_energy_mj - first.delamination_energy_mj) / da / r.g_iic;
        // Least-squares slope of E_d against A over the plateau.
        let n = pl.len() as f64;
        let ma = pl.iter().map(|x| x.delaminated_area_mm2).sum::<f64>() / n;
        let me = pl.iter().map(|x| x.delamination_energy_mj).sum::<f64>() / n;
        let sxy: f64 = pl
            .iter()
            .map(|x| (x.delaminated_area_mm2 - ma) * (x.delamination_energy_mj - me))
            .sum();
        let sxx: f64 = pl.iter().map(|x| (x.delaminated_area_mm2 - ma).powi(2)).sum();
        let slope = sxy / sxx / r.g_iic;
        // Energy released by the structure per unit of new area.
        let released = ((last.external_work_mj - first.external_work_mj)
            - (last.stored_energy_mj - first.stored_energy_mj))
            / da
            / r.g_iic;
        // Total minus the process-zone correction: E_d = GIIc·A + E_zone, with E_zone the energy
        // held by the partly damaged points of the steady zone (reference: the zone profile).
        let total = (last.delamination_energy_mj - r.zone_energy * WIDTH) / (r.g_iic * last.delaminated_area_mm2);
        let held_first = first.delamination_energy_mj - r.g_iic * first.delaminated_area_mm2;
        let held_last = last.delamination_energy_mj - r.g_iic * last.delaminated_area_mm2;
        eprintln!(
            "nx {}: ΔE_d/(GIIc ΔA) = {:.5}, LSQ slope/GIIc = {:.5}, (ΔW − ΔU)/(GIIc ΔA) = {:.5}, \
             (E_d − E_zone)/(GIIc A) = {:.5}; zone energy {:.4} → {:.4} mJ (steady-zone reference {:.4})",
            m.nx,
            ratio,
            slope,
            released,
            total,
            held_first,
            held_last,
            r.zone_energy * WIDTH
        );
        for (what, v) in [
            ("ΔE_d/ΔA", ratio),
            ("LSQ slope", slope),
            ("(ΔW − ΔU)/ΔA", released),
            ("(E_d − E_zone)/A", total),
        ] {
            assert!(
                (v - 1.0).abs() < 0.02,
                "nx {}: {what} = {v} GIIc, not GIIc within 2 %",
                m.nx
            );
        }
        // The energy held in the zone is steady. Stations of integration points (two per element
        // along x) sample it, and its content changes by up to the toughness of one station's
        // crack length, GIIc·h/2 per unit width, as the tip passes a station; on the finest
        // meshes 2 % of the reference bounds it.
        let steady = (0.02 * r.zone_energy * WIDTH).max(r.g_iic * 0.5 * m.h * WIDTH);
        assert!(
            (held_last - held_first).abs() < steady,
            "nx {}: the zone energy is not steady ({held_first} → {held_last} mJ, allowed {steady} mJ)",
            m.nx
        );
    }
    let fine = runs.last().unwrap().plateau();
    let last = fine[fine.len() - 1];
    let held = last.delamination_energy_mj - r.g_iic * last.delaminated_area_mm2;
    assert!(
        (held - r.zone_energy * WIDTH).abs() < 0.02 * r.zone_energy * WIDTH,
        "finest mesh: zone energy {held} mJ vs steady-zone reference {} mJ",
        r.zone_energy * WIDTH
    );
}

#[test]
fn energy_balance_holds_on_every_increment() {
    let (_, runs) = runs();
    for m in runs {
        let worst = m.rows.iter().map(|r| r.energy_balance_error).fold(0.0, f64::max);
        eprintln!("nx {}: largest energy balance error {:.3e}", m.nx, worst);
        for r in &m.rows {
            // Recompute from the ledger as well as reading the reported error.
            let e = (r.external_work_mj - r.stored_energy_mj - r.dissipated_energy_mj).abs()
                / r.external_work_mj.abs().max(1e-300);
            assert!(
                r.energy_balance_error <= 0.01 && e <= 0.01,
                "nx {} increment {}: balance error {} (recomputed {e})",
                m.nx,
                r.increment,
                r.energy_balance_error
            );
            assert!(
                (r.dissipated_energy_mj - r.delamination_energy_mj).abs()
                    <= 1e-12 * r.dissipated_energy_mj.abs().max(1.0),
                "only delamination dissipates here"
            );
        }
        assert!(m.rows.last().unwrap().external_work_mj > 50.0);
    }
}

#[test]
fn softening_zone_length_matches_the_shear_lag_solution() {
    let (r, runs) = runs();
    for m in runs {
        eprintln!(
            "nx {}: softening zone {:.4} mm (shear-lag solution {:.4} mm, rigid-softening limit {:.4} mm)",
            m.nx, m.zone_length, r.zone, r.zone_rigid
        );
    }
    let fine = runs.last().unwrap();
    assert!(
        (fine.zone_length - r.zone).abs() < 0.05 * r.zone,
        "softening zone {} mm vs {} mm",
        fine.zone_length,
        r.zone
    );
    // The reported process-zone area (DESIGN.md 5.1: interface area in the process zone, reported
    // apart from the delaminated area) is this softening zone, on every mesh and every plateau
    // increment — not the elastic shear-lag region ahead of it, where D = GII/GIIc > 0 already.
    for m in runs {
        let last = m.rows.last().unwrap().process_zone_area_mm2 / WIDTH;
        assert!(
            (last - m.zone_length).abs() <= 1e-9,
            "nx {}: reported process zone {last} mm vs softening points {} mm",
            m.nx,
            m.zone_length
        );
        for row in m.plateau() {
            let z = row.process_zone_area_mm2 / WIDTH;
            assert!(
                (z - r.zone).abs() < 0.05 * r.zone + m.h,
                "nx {} increment {}: process zone {z} mm vs {} mm",
                m.nx,
                row.increment,
                r.zone
            );
        }
    }
}
