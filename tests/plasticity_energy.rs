//! Energy ledger of the shear plasticity (DESIGN.md 3.4 and 5), case
//! `assets/verification/pm45_tension.toml` ([+45/−45] E-glass/913 strip in tension, only the
//! Ramberg–Osgood shear nonlinearity on; interfaces linear elastic).
//!
//! Reference: energy conservation, W_ext = U_stored + D_plastic, with W_ext the work of the end
//! reactions on the prescribed displacements (trapezoid rule per increment), U_stored the
//! recoverable energy of plies and interfaces and D_plastic = Σ n/(n+1) τy(κ) κ dV the exact
//! Ramberg–Osgood dissipation. Tolerances:
//! * |W − U − D|/W (`energy_balance_error`) < 1 % on every increment; the remaining error is the
//!   trapezoid rule on a concave load path, O(ΔU²), so halving ΔU cuts the worst error by ≈ 4
//!   (asserted: ratio > 3);
//! * D_plastic > 0 from the first increment (RO has no elastic threshold) and strictly increasing
//!   under monotonic loading; it must be a large share of W by the end (> 50 % at εx = 3 %);
//! * with `shear_nonlinearity = false` the response is linear: σ/U constant to 1e-9, εy/εx
//!   constant to 1e-9, plastic energy exactly 0, and the balance holds to 1e-9 (the trapezoid rule
//!   is exact on a linear path).

use afem::config::CaseConfig;
use afem::pipeline::Termination;
use afem::resources::{History, Measures};
use afem::run::{run_case, RunOptions};

fn case() -> CaseConfig {
    CaseConfig::load(&afem::source_root().join("assets/verification/pm45_tension.toml")).expect("case loads")
}

fn run(case: &CaseConfig) -> (Vec<Measures>, Termination, f64) {
    let t0 = std::time::Instant::now();
    let out = run_case(case, &RunOptions::in_memory(1), |_| {}).expect("run");
    let rows = out.world.resource::<History>().rows.clone();
    (rows, out.termination, t0.elapsed().as_secs_f64())
}

#[test]
fn plastic_ledger_balances_on_every_increment() {
    let base = case();
    assert!(base.mechanisms.shear_nonlinearity);
    let mut worst = Vec::new();
    for increments in [base.load.increments, 2 * base.load.increments] {
        let mut c = base.clone();
        c.load.increments = increments;
        c.validate().unwrap();
        let (rows, termination, secs) = run(&c);
        assert_eq!(termination, Termination::ReachedMaxDisplacement);
        assert_eq!(rows.len(), increments);
        let mut prev_plastic = 0.0;
        let mut max_err = 0.0f64;
        for r in &rows {
            let residual = r.external_work_mj - r.stored_energy_mj - r.dissipated_energy_mj;
            assert!(
                (residual.abs() / r.external_work_mj - r.energy_balance_error).abs() < 1e-12,
                "energy_balance_error is not |W − U − D|/W"
            );
            assert!(
                r.energy_balance_error < 0.01,
                "increment {}: |W − U − D|/W = {:.3e} (W {}, U {}, D {})",
                r.increment,
                r.energy_balance_error,
                r.external_work_mj,
                r.stored_energy_mj,
                r.dissipated_energy_mj
            );
            // Only plasticity dissipates here.
            assert_eq!(r.delamination_energy_mj, 0.0);
            assert_eq!(r.rupture_energy_mj, 0.0);
            assert!((r.dissipated_energy_mj - r.plastic_energy_mj).abs() <= 1e-15);
            assert!(
                r.plastic_energy_mj > prev_plastic,
                "increment {}: plastic energy {} not above {}",
                r.increment,
                r.plastic_energy_mj,
                prev_plastic
            );
            prev_plastic = r.plastic_energy_mj;
            max_err = max_err.max(r.energy_balance_error);
        }
        let last = rows.last().unwrap();
        let share = last.plastic_energy_mj / last.external_work_mj;
        println!(
            "{increments} increments ({secs:.2} s): max |W−U−D|/W = {max_err:.3e}; at U_max: \
             W {:.4} mJ, U {:.4} mJ, D_plastic {:.4} mJ ({:.1} % of W), first D_plastic {:.3e} mJ",
            last.external_work_mj,
            last.stored_energy_mj,
            last.plastic_energy_mj,
            100.0 * share,
            rows[0].plastic_energy_mj
        );
        assert!(share > 0.5, "plastic share of the work {share}");
        worst.push(max_err);
    }
    println!("error ratio on halving ΔU: {:.2}", worst[0] / worst[1]);
    assert!(
        worst[0] / worst[1] > 3.0,
        "balance error does not converge as ΔU² ({worst:?})"
    );
}

#[test]
fn linear_shear_is_linear_and_dissipates_nothing() {
    let mut c = case();
    c.mechanisms.shear_nonlinearity = false;
    c.load.increments = 10;
    c.validate().unwrap();
    let (rows, termination, secs) = run(&c);
    assert_eq!(termination, Termination::ReachedMaxDisplacement);
    let k0 = rows[0].nominal_stress_mpa / rows[0].applied_displacement_mm;
    let nu0 = -rows[0].nominal_strain_y / rows[0].nominal_strain_x;
    let mut max_err = 0.0f64;
    for r in &rows {
        let k = r.nominal_stress_mpa / r.applied_displacement_mm;
        let nu = -r.nominal_strain_y / r.nominal_strain_x;
        assert!((k - k0).abs() <= 1e-9 * k0, "σ/U {k} vs {k0}");
        assert!((nu - nu0).abs() <= 1e-9 * nu0.abs(), "−εy/εx {nu} vs {nu0}");
        assert_eq!(r.plastic_energy_mj, 0.0);
        assert_eq!(r.dissipated_energy_mj, 0.0);
        assert!(r.energy_balance_error < 1e-9, "balance {}", r.energy_balance_error);
        max_err = max_err.max(r.energy_balance_error);
    }
    // Elastic [±45] laminate (CLT, plies bonded): Ex = Q̄11 − Q̄12²/Q̄11 with
    // Q̄11 = (Q11 + Q22 + 2Q12 + 4Q66)/4, Q̄12 = (Q11 + Q22 + 2Q12 − 4Q66)/4 (about 13.9 GPa); the
    // strip's free-edge and end layers (plies uncoupled) lower it slightly.
    let (e1, e2, nu12, g12) = (43900.0, 15400.0, 0.3, 4340.0);
    let d = 1.0 - nu12 * nu12 * e2 / e1;
    let (q11, q22, q12) = (e1 / d, e2 / d, nu12 * e2 / d);
    let qb11 = (q11 + q22 + 2.0 * q12 + 4.0 * g12) / 4.0;
    let qb12 = (q11 + q22 + 2.0 * q12 - 4.0 * g12) / 4.0;
    let ex_clt = qb11 - qb12 * qb12 / qb11;
    let ex = k0 * 10.0;
    println!(
        "linear shear ({secs:.2} s): Ex = {ex:.1} MPa (CLT {ex_clt:.1}), −εy/εx = {nu0:.4}, \
         max balance error {max_err:.1e}"
    );
    assert!((ex - ex_clt).abs() / ex_clt < 0.02);
    assert!((nu0 - qb12 / qb11).abs() / (qb12 / qb11) < 0.02);
}
