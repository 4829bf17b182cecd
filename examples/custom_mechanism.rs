//! Adding a damage mechanism from outside the library: a simple matrix-damage rule.
//!
//! What it shows: a user-defined component (`MatrixDamage`) and two user systems added to afem's
//! schedules without editing the library. After every equilibrium the rule
//! `d = clamp((σ22/σ̂n − r0)/(1 − r0), 0, d_max)` (irreversible, r0 = 0.7) raises the damage of ply
//! elements whose transverse stress approaches the strength; inside every Newton iterate a second
//! system, ordered after the ply kernels, scales each damaged element's tangent and internal force
//! by (1 − d). When any damage grows, the system sets `DamageChanged` and the pipeline
//! re-equilibrates at the same load, as it does for the built-in mechanisms.
//!
//! Run: `cargo run --release --example custom_mechanism` (set `AFEM_EXAMPLE_SHORT=1` for a quick run).
//!
//! 1. load the cross-ply strip case, switch off the built-in cracking;
//! 2. define the component and the two systems;
//! 3. add them to the `DamageRound` and `NewtonIteration` schedules through `run_case_with`;
//! 4. run, and compare the stress–strain response with and without the mechanism.
//!
//! The energy ledger does not know this mechanism's dissipation (it is not booked), so the run
//! reports the balance error it leaves; a real mechanism would book it as the built-in ones do.

use afem::components::{ElementAverage, InitiationIndex, LocalSystem, PlyElement, PlyParams};
use afem::config::CaseConfig;
use afem::pipeline::{DamageRound, DamageStage, NewtonIteration, NewtonStage};
use afem::resources::History;
use afem::run::{run_case, run_case_with, RunOptions};
use afem::systems::solve::DamageChanged;
use bevy_ecs::prelude::*;

/// Step 2: the user's component — a scalar matrix damage per ply element.
#[derive(Component, Default, Clone, Copy)]
struct MatrixDamage {
    d: f64,
}

const ONSET: f64 = 0.7;
const D_MAX: f64 = 0.9;

/// Step 2: the damage rule, run after each equilibrium (reads the element-averaged stress).
fn grow_matrix_damage(
    mut commands: Commands,
    plies: Query<&PlyParams>,
    mut q: Query<(Entity, &PlyElement, &ElementAverage, Option<&mut MatrixDamage>), With<InitiationIndex>>,
    mut changed: ResMut<DamageChanged>,
) {
    for (e, el, avg, dmg) in q.iter_mut() {
        let Ok(p) = plies.get(el.ply) else { continue };
        let Some((sigma_n, _)) = p.strengths else { continue };
        let r = avg.stress_local[1] / sigma_n;
        let target = ((r - ONSET) / (1.0 - ONSET)).clamp(0.0, D_MAX);
        match dmg {
            Some(mut m) if target > m.d + 1e-3 => {
                m.d = target;
                changed.0 = true;
            }
            None if target > 1e-3 => {
                commands.entity(e).insert(MatrixDamage { d: target });
                changed.0 = true;
            }
            _ => {}
        }
    }
}

/// Step 2: the stiffness effect, run inside every Newton iterate after the ply kernels. (In an
/// evaluation before a chord step the kernels skip their matrices, `SkipElementMatrices`: `k`
/// then holds numbers of an earlier evaluation that are never scattered, and scaling them again
/// does no harm; the next evaluation with matrices writes `k` afresh.)
fn apply_matrix_damage(mut q: Query<(&MatrixDamage, &mut LocalSystem)>) {
    for (m, mut ls) in q.iter_mut() {
        let s = 1.0 - m.d;
        ls.k.iter_mut().for_each(|k| *k *= s);
        ls.f.iter_mut().for_each(|f| *f *= s);
    }
}

fn main() {
    // Step 1: the case.
    let short = std::env::var_os("AFEM_EXAMPLE_SHORT").is_some();
    let path = afem::source_root().join("assets/cross_ply_strip.toml");
    let mut case = CaseConfig::load(&path).expect("case");
    case.mechanisms.intra_ply_cracking = false;
    case.mesh.element_size = if short { 0.25 } else { 0.1 };
    case.load.max_displacement = 0.2; // 1 % strain: σ90 goes past σ̂n·ONSET
    case.load.increments = if short { 10 } else { 40 };
    let opts = RunOptions::in_memory(2);

    // Step 3: the same case with the mechanism added to the schedules.
    let mut with = run_case_with(
        &case,
        &opts,
        |world| {
            world.schedule_scope(DamageRound, |_, s| {
                s.add_systems(grow_matrix_damage.in_set(DamageStage::Initiation));
            });
            world.schedule_scope(NewtonIteration, |_, s| {
                s.add_systems(
                    apply_matrix_damage
                        .in_set(NewtonStage::Evaluate)
                        .after(afem::systems::assemble::assemble_plies),
                );
            });
        },
        |_| {},
    )
    .expect("run with the mechanism");
    let without = run_case(&case, &opts, |_| {}).expect("run without");

    // Step 4: compare.
    let h1 = with.world.resource::<History>().clone();
    let h0 = without.world.resource::<History>().clone();
    println!("strain_pct,stress_without_mpa,stress_with_matrix_damage_mpa,balance_error_with");
    for (a, b) in h0.rows.iter().zip(&h1.rows) {
        println!(
            "{:.3},{:.2},{:.2},{:.2e}",
            100.0 * a.applied_displacement_mm / 20.0,
            a.nominal_stress_mpa,
            b.nominal_stress_mpa,
            b.energy_balance_error
        );
    }
    let mut q = with.world.query::<&MatrixDamage>();
    let n = q.iter(&with.world).count();
    let dmax = q.iter(&with.world).map(|m| m.d).fold(0.0, f64::max);
    println!(
        "damaged elements {n}, largest damage {dmax:.3}; end stress {:.2} MPa (without: {:.2} MPa)",
        h1.rows.last().map(|r| r.nominal_stress_mpa).unwrap_or(0.0),
        h0.rows.last().map(|r| r.nominal_stress_mpa).unwrap_or(0.0)
    );
}
