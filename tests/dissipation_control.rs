//! Dissipation control (`[solver] path_following = "dissipation"`) through a snap-back: the strip
//! of `relaxation.rs`, 2 mm long (L = 3.75 L_c, L_c = E2(δ3 − δ1)/σ̂n = 0.533 mm), one pre-placed
//! transverse crack at x = 1.1 mm, no viscosity.
//!
//! ```text
//!   u = 0 |  90° ply, 2 × 0.5 mm, E2 = 15 400 MPa   ¦ crack (single)   | u = U →
//!
//!   σ                      analytic equilibrium path (uniaxial stress, bilinear law):
//!   σ̂n ┤     /\              rising:     U = σL/E2 + σ/K
//!      │    /  \             softening:  U = σL/E2 + δ3 − σ(δ3 − δ1)/σ̂n
//!      │   /    \            dU/dσ = L/E2 − (δ3 − δ1)/σ̂n > 0: U falls with σ (snap-back)
//!      │  /   __/
//!      └─┴───────── U
//! ```
//!
//! Reference: the analytic path above (DESIGN.md 7, the crack-energy strip) and the energy
//! balance (DESIGN.md 5). Displacement control cannot pass the peak (`crack_energy.rs`); under
//! dissipation control every converged state must lie on the path. Asserted:
//! * the run switches to dissipation control and ends by the load drop (below 5 % of the peak);
//! * U decreases on the softening branch (the snap-back is followed, not jumped);
//! * every converged state (U, σ) on the softening branch is on the analytic path: |U − U(σ)| ≤
//!   1e-3 of the peak displacement (the residual tolerance times the path's compliance);
//! * the crack dissipates (GIc − ½σδ3)·W·t at the last state (1 % of GIc·W·t), and the energy
//!   balance |W − U − D|/W holds to 1 % at every increment up to full separation — no energy is
//!   lost in a jump, unlike relaxation at fixed U. (A step that crosses full separation lands on
//!   the traction-free branch at a larger U; its trapezoid work overestimates the true one, which
//!   ran down the snap-back first. Only that last step is excluded from the balance check.)

use afem::config::{CaseConfig, GeometryConfig, PathFollowing};
use afem::pipeline::Termination;
use afem::resources::History;
use afem::run::{run_case, RunOptions};

const SN: f64 = 120.0;
const GIC: f64 = 0.25;

fn strip(tau: Option<f64>) -> CaseConfig {
    let p = afem::source_root().join("assets/verification/crack_energy_strip.toml");
    let mut c = CaseConfig::load(&p).unwrap();
    c.geometry = GeometryConfig::Strip {
        length: 2.0,
        width: 0.5,
    };
    c.mesh.nx = Some(8);
    c.cracking.single_crack_at = Some([1.1, 0.1]);
    c.load.max_displacement = 0.03;
    c.load.increments = 100;
    c.load.stop_load_fraction = 0.05;
    c.solver.path_following = PathFollowing::Dissipation;
    c.solver.dissipation_step = tau;
    c
}

fn check(c: &CaseConfig) {
    let o = run_case(c, &RunOptions::in_memory(1), |_| {}).unwrap();
    let rows = &o.world.resource::<History>().rows;
    let (len, width) = (2.0, 0.5);
    let t = c.plies[0].thickness;
    let e2 = c.ply_material(0).e2;
    let k = c.cracking.stiffness;
    let d1 = SN / k;
    let d3 = 2.0 * GIC / SN;
    let pf = o.summary.path_following;
    println!("{:?}: {} rows, path following {:?}", o.termination, rows.len(), pf);
    assert!(matches!(o.termination, Termination::LoadDrop), "{:?}", o.termination);
    assert!(pf.switched_at_mm.is_some() && pf.dissipation_steps > 0);
    let ipk = (0..rows.len()).fold(0, |b, i| {
        if rows[i].nominal_stress_mpa > rows[b].nominal_stress_mpa {
            i
        } else {
            b
        }
    });
    let u_peak = rows[ipk].applied_displacement_mm;
    assert!(
        (rows[ipk].nominal_stress_mpa / SN - 1.0).abs() <= 0.02,
        "peak {}",
        rows[ipk].nominal_stress_mpa
    );
    let mut falls = 0;
    let mut worst = 0.0f64;
    let mut worst_balance = rows[..=ipk].iter().map(|r| r.energy_balance_error).fold(0.0, f64::max);
    for w in rows[ipk..].windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.applied_displacement_mm < a.applied_displacement_mm {
            falls += 1;
        }
        let s = b.nominal_stress_mpa;
        let u_path = s * len / e2 + d3 - s * (d3 - d1) / SN;
        // Once the crack has failed (σ = 0) every U ≥ δ3 is on the path.
        let separated = s.abs() <= 1e-6 * SN;
        let err = if separated {
            (u_path - b.applied_displacement_mm).max(0.0) / u_peak
        } else {
            (b.applied_displacement_mm - u_path).abs() / u_peak
        };
        if !separated {
            worst_balance = worst_balance.max(b.energy_balance_error);
        }
        println!(
            "U {:.6e} σ {:8.3} U_path {:.6e} err {:.2e} balance {:.2e}",
            b.applied_displacement_mm, s, u_path, err, b.energy_balance_error
        );
        worst = worst.max(err);
    }
    assert!(
        falls >= 3,
        "U fell on only {falls} increments: the snap-back was not followed"
    );
    assert!(
        worst <= 1e-3,
        "largest distance from the analytic path {worst:.3e} of U_peak"
    );
    let last = rows.last().unwrap();
    let target = GIC * width * t;
    // The crack's dissipation at the last state (traction σ on the softening branch, unloading
    // to the origin): (GIc − ½σδ3)·W·t.
    let s = last.nominal_stress_mpa;
    let expected = (GIC - 0.5 * s * d3) * width * t;
    assert!(
        (last.crack_energy_mj - expected).abs() <= 0.01 * target,
        "crack energy {} vs {expected}",
        last.crack_energy_mj
    );
    assert!(worst_balance <= 0.01, "energy balance error {worst_balance}");
}

#[test]
fn follows_the_snap_back_of_a_cracking_strip() {
    check(&strip(Some(GIC * 0.5 * 0.127 / 40.0)));
}

#[test]
fn default_first_step_follows_the_snap_back() {
    check(&strip(None));
}
