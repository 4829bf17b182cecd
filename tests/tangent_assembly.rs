//! The global tangent that the solver factorizes is the derivative of the global residual.
//!
//! Reference: a finite-difference check of the assembled tangent, K(u)·v against the central
//! difference (r(u + h v) − r(u − h v)) / 2h of the assembled internal force over the free dofs,
//! in a plastically loading state (Ramberg–Osgood shear in both plies, the elastic interface
//! between them). This checks the whole chain the factorization reads: element tangents, their
//! slots in the lower-triangle pattern (the upper triangle is not stored; the product mirrors
//! it), and the lazy scatter of the [`TangentAssembly`] schedule, which must scatter the element
//! matrices of the last evaluation and nothing else.
//! Tolerance: 1e-6 relative to ‖K v‖ (central differences with h = 1e-6 of the state's scale:
//! truncation ~h², rounding ~1e-16/h).
//!
//! Case: `assets/verification/pm45_tension.toml` (the [±45] strip of DESIGN.md 3.4) run to
//! U = 0.15 mm (τ12 ≈ 70 MPa, well into the nonlinear part of the curve), then evaluated at
//! 1.05 times its committed displacements, so that every point loads further along its curve
//! (the return map is smooth there: no point is at the kink between loading and unloading).

use afem::config::CaseConfig;
use afem::pipeline::{NewtonIteration, TangentAssembly};
use afem::resources::{Dofs, GlobalSystem, TangentState};
use afem::run::{run_case, RunOptions};
use bevy_ecs::world::World;

fn free_residual(world: &mut World) -> Vec<f64> {
    world.run_schedule(NewtonIteration);
    let dofs = world.resource::<Dofs>();
    let sys = world.resource::<GlobalSystem>();
    let mut r = vec![0.0; dofs.map.n_free];
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        if i != afem::assembly::NONE {
            r[i as usize] = sys.force[d];
        }
    }
    r
}

fn set_free(world: &mut World, base: &[f64], v: &[f64], h: f64) {
    let mut dofs = world.resource_mut::<Dofs>();
    let dofs = &mut *dofs;
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        dofs.u[d] = base[d]
            + if i != afem::assembly::NONE {
                h * v[i as usize]
            } else {
                0.0
            };
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn assembled_tangent_is_the_derivative_of_the_assembled_residual() {
    let path = afem::source_root().join("assets/verification/pm45_tension.toml");
    let mut case = CaseConfig::load(&path).expect("case loads");
    case.load.max_displacement = 0.15;
    case.load.increments = 10;
    case.validate().expect("valid case");
    let mut world = run_case(&case, &RunOptions::in_memory(2), |_| {}).expect("run").world;

    // The state: 1.05 × the committed displacements (prescribed dofs too: U grows by 5 %).
    let base: Vec<f64> = world.resource::<Dofs>().u_committed.iter().map(|u| 1.05 * u).collect();
    let n_free = world.resource::<Dofs>().map.n_free;
    let scale = base.iter().fold(0.0f64, |m, u| m.max(u.abs()));
    assert!(scale > 0.1, "the strip is loaded (largest displacement {scale} mm)");

    // Evaluate: the tangent is pending until the TangentAssembly schedule scatters it.
    set_free(&mut world, &base, &vec![0.0; n_free], 0.0);
    let _ = free_residual(&mut world);
    assert_eq!(
        world.resource::<GlobalSystem>().tangent,
        TangentState::Pending { border: false }
    );
    world.run_schedule(TangentAssembly);
    assert_eq!(
        world.resource::<GlobalSystem>().tangent,
        TangentState::Assembled { border: false }
    );

    // A deterministic, non-degenerate direction over the free dofs.
    let v: Vec<f64> = (0..n_free).map(|i| ((i as f64) * 0.618_033_988_75).sin()).collect();
    let kv = {
        let sys = world.resource::<GlobalSystem>();
        let mut y = vec![0.0; n_free];
        sys.pattern.symmetric_mul_add(&sys.values, &v, &mut y);
        y
    };

    let h = 1e-6 * scale;
    set_free(&mut world, &base, &v, h);
    let rp = free_residual(&mut world);
    set_free(&mut world, &base, &v, -h);
    let rm = free_residual(&mut world);
    let fd: Vec<f64> = rp.iter().zip(&rm).map(|(p, m)| (p - m) / (2.0 * h)).collect();
    let err: Vec<f64> = kv.iter().zip(&fd).map(|(a, b)| a - b).collect();
    let rel = norm(&err) / norm(&kv);
    println!("‖K v − FD‖ / ‖K v‖ = {rel:.3e} over {n_free} free dofs");
    assert!(rel < 1e-6, "assembled tangent against finite differences: {rel:.3e}");

    // The check has teeth: the tangent here is not the elastic one (the state is nonlinear), so
    // an element matrix from another state would show. The elastic tangent: at 1e-6 of the state.
    let tiny: Vec<f64> = base.iter().map(|u| 1e-6 * u).collect();
    set_free(&mut world, &tiny, &vec![0.0; n_free], 0.0);
    let _ = free_residual(&mut world);
    world.run_schedule(TangentAssembly);
    let kv_el = {
        let sys = world.resource::<GlobalSystem>();
        let mut y = vec![0.0; n_free];
        sys.pattern.symmetric_mul_add(&sys.values, &v, &mut y);
        y
    };
    let diff: Vec<f64> = kv.iter().zip(&kv_el).map(|(a, b)| a - b).collect();
    let softening = norm(&diff) / norm(&kv);
    println!("‖K v − K_elastic v‖ / ‖K v‖ = {softening:.3e}");
    assert!(
        softening > 1e-2,
        "the state must be nonlinear for the check to mean anything"
    );
}
