//! Equilibrium: the Newton–Raphson loop (its own schedule, single-threaded executor) and the
//! damage rounds that re-equilibrate at the same load until nothing changes.

use bevy_ecs::prelude::*;

use crate::pipeline::{DamageRound, NewtonIteration};
use crate::resources::{Case, Dofs, Equilibrium, GlobalSystem, StageTimers};

/// Relative residual of the last Newton iterate, and the largest reaction norm of a converged
/// state so far (N), the floor of the residual's reference force.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct LastResidual(pub f64, pub f64);

/// Number of attempts accepted by the stall rule (residual between `solver.residual_tolerance`
/// and `solver.stall_tolerance` after every Newton phase).
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct StalledIncrements(pub usize);

/// The iterate with the smallest relative residual below `solver.stall_tolerance` seen in the
/// current attempt (its displacements), the state the stall rule accepts.
#[derive(Resource, Clone, Debug, Default)]
pub struct BestIterate {
    /// Its relative residual (∞ when none).
    pub rel: f64,
    /// Its displacements.
    pub u: Vec<f64>,
}

/// Set by damage systems when they changed the model (rupture, new cracks): triggers another
/// equilibrium at the same load.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct DamageChanged(pub bool);

/// Runs the Newton schedule to convergence, then the damage round; repeats while the damage
/// round changed anything (bounded by `solver.max_damage_rounds`).
pub fn solve_equilibrium(world: &mut World) {
    let settings = world.resource::<Case>().0.solver.clone();
    {
        // Pseudo-time of the increment for the viscous regularisation: ΔU / U_max.
        let umax = world.resource::<Case>().0.load.max_displacement;
        let l = world.resource::<crate::resources::LoadState>();
        let dt = if l.pseudo_dt > 0.0 {
            l.pseudo_dt
        } else {
            ((l.applied - l.committed) / umax).abs()
        };
        world.resource_mut::<crate::resources::TangentMode>().viscosity = if settings.viscosity > 0.0 && dt > 0.0 {
            settings.viscosity / dt
        } else {
            0.0
        };
    }
    let mut eq = Equilibrium::default();
    // (mechanical energy U + D at the last equilibrium, ruptures pending before its damage round)
    let mut before: Option<(f64, usize)> = None;
    for round in 0..settings.max_damage_rounds {
        eq.rounds = round + 1;
        match newton_with_fallback(world, &settings, round == 0) {
            Ok((iters, res)) => {
                eq.iterations += iters;
                eq.residual = res;
            }
            Err((iters, msg)) => {
                eq.iterations += iters;
                eq.failure = Some(msg);
                world.insert_resource(eq);
                return;
            }
        }
        if round == 0 {
            // External work is done on the way to the first equilibrium; damage rounds run at
            // fixed prescribed displacements and do no work.
            let dofs = world.resource::<Dofs>();
            let sys = world.resource::<GlobalSystem>();
            eq.first_forces = dofs.map.prescribed.iter().map(|&(d, _)| (d, sys.force[d])).collect();
        }
        let total = mechanical_energy(world);
        if let Some((e_before, n_before)) = before {
            book_rupture_release(world, n_before, e_before - total);
        }
        let n_pending = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len();
        before = Some((total, n_pending));
        world.resource_mut::<DamageChanged>().0 = false;
        let t0 = std::time::Instant::now();
        world.run_schedule(DamageRound);
        if std::env::var_os("AFEM_DEBUG_NEWTON").is_some() {
            eprintln!("damage round {round}: changed {}", world.resource::<DamageChanged>().0);
        }
        world.resource_mut::<StageTimers>().damage += t0.elapsed().as_secs_f64();
        if !world.resource::<DamageChanged>().0 {
            eq.converged = true;
            world.insert_resource(eq);
            return;
        }
    }
    eq.failure = Some(format!(
        "damage did not settle within {} re-equilibrations at one load level",
        settings.max_damage_rounds
    ));
    world.insert_resource(eq);
}

type Trials = (
    Vec<Vec<crate::cohesive::CohesivePoint>>,
    Vec<Vec<crate::cohesive::CohesivePoint>>,
);

/// Copies the cohesive trial states (interfaces, segments) in query order.
fn save_trials(world: &mut World) -> Trials {
    let mut qi = world.query::<&crate::components::InterfacePoints>();
    let a = qi.iter(world).map(|p| p.trial.clone()).collect();
    let mut qs = world.query::<&crate::components::SegmentPoints>();
    let b = qs.iter(world).map(|p| p.trial.clone()).collect();
    (a, b)
}

/// Restores what [`save_trials`] copied (same entities, same order).
fn restore_trials(world: &mut World, t: &Trials) {
    let mut qi = world.query::<&mut crate::components::InterfacePoints>();
    for (mut p, v) in qi.iter_mut(world).zip(&t.0) {
        p.trial.copy_from_slice(v);
    }
    let mut qs = world.query::<&mut crate::components::SegmentPoints>();
    for (mut p, v) in qs.iter_mut(world).zip(&t.1) {
        p.trial.copy_from_slice(v);
    }
}

/// Stored plus dissipated energy of every assembled entity (mJ), rupture releases excluded.
fn mechanical_energy(world: &mut World) -> f64 {
    let mut q = world.query::<&crate::components::EnergyState>();
    q.iter(world).map(|e| e.stored + e.dissipated).sum()
}

/// Fibre rupture happens at fixed displacement: the energy the structure releases while it
/// re-equilibrates after the ruptures of the last damage round (the drop of U + D_other) is the
/// rupture dissipation. It is shared among those elements in proportion to their fixed-strain
/// release (computed when they ruptured).
fn book_rupture_release(world: &mut World, n_before: usize, release: f64) {
    let new: Vec<Entity> = world.resource::<crate::systems::damage::PendingDamage>().ruptured[n_before..].to_vec();
    if new.is_empty() {
        return;
    }
    let weights: Vec<f64> = new
        .iter()
        .map(|&e| {
            world
                .get::<crate::components::FibreRupture>(e)
                .map(|f| f.dissipated_mj)
                .unwrap_or(0.0)
        })
        .collect();
    let total: f64 = weights.iter().sum();
    for (&e, &w) in new.iter().zip(&weights) {
        let share = if total > 0.0 { w / total } else { 1.0 / new.len() as f64 };
        if let Some(mut fr) = world.get_mut::<crate::components::FibreRupture>(e) {
            fr.dissipated_mj = share * release;
        }
    }
}

/// Evaluates the Newton schedule at the current displacements and returns (‖r_f‖, reference force).
fn evaluate(world: &mut World) -> (Vec<f64>, f64) {
    world.run_schedule(NewtonIteration);
    let dofs = world.resource::<Dofs>();
    let sys = world.resource::<GlobalSystem>();
    let mut r = vec![0.0; dofs.map.n_free];
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        if i != crate::assembly::NONE {
            r[i as usize] = sys.force[d];
        }
    }
    let fref = dofs
        .map
        .prescribed
        .iter()
        .map(|&(d, _)| sys.force[d] * sys.force[d])
        .sum::<f64>()
        .sqrt();
    (r, fref)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn add_free(world: &mut World, step: &[f64], scale: f64) {
    let mut dofs = world.resource_mut::<Dofs>();
    let dofs = &mut *dofs;
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        if i != crate::assembly::NONE {
            dofs.u[d] += scale * step[i as usize];
        }
    }
}

/// Factorizes the current tangent and solves K x = b.
fn linear_solve(world: &mut World, b: &mut [f64]) -> Result<(), String> {
    let mut sys = world.resource_mut::<GlobalSystem>();
    let sys = &mut *sys;
    let solver = sys.solver.as_mut().ok_or("no symbolic factorization")?;
    solver.factorize(&sys.values).map_err(|e| e.to_string())?;
    solver.solve(&sys.values, b).map_err(|e| e.to_string())?;
    let (num, sol) = (solver.times.numeric, solver.times.solve);
    sys.counters = solver.counters;
    let mut t = world.resource_mut::<StageTimers>();
    t.numeric += num;
    t.solve += sol;
    Ok(())
}

/// Consistent-tangent Newton; if it fails, the same attempt is restarted from the same point with
/// secant stiffness on the softening branches of the cohesive laws (positive semi-definite,
/// linearly convergent, allowed four times the iterations) to a relaxed residual of 1e-4, then
/// finished with the consistent tangent (or, failing that, the secant) to the requested
/// tolerance, before the load stepper cuts back. The iteration limit therefore applies per
/// phase: an attempt may take up to 10 × `solver.max_iterations` iterations in all.
fn newton_with_fallback(
    world: &mut World,
    s: &crate::config::SolverConfig,
    predictor: bool,
) -> Result<(usize, f64), (usize, String)> {
    let u0 = world.resource::<Dofs>().u.clone();
    let trials0 = save_trials(world);
    world.insert_resource(BestIterate {
        rel: f64::INFINITY,
        u: Vec::new(),
    });
    let (it1, msg) = match newton(world, s, predictor) {
        Ok(r) => return Ok(r),
        Err(e) => e,
    };
    // Secant phase from the same start, to a relaxed residual (1e-4) or the requested one.
    world.resource_mut::<Dofs>().u.copy_from_slice(&u0);
    restore_trials(world, &trials0);
    let mut relaxed = s.clone();
    relaxed.max_iterations = 4 * s.max_iterations;
    relaxed.residual_tolerance = s.residual_tolerance.max(1e-4);
    relaxed.energy_tolerance = s.energy_tolerance.max(1e-6);
    world.resource_mut::<crate::resources::TangentMode>().secant = true;
    let r = newton(world, &relaxed, predictor);
    world.resource_mut::<crate::resources::TangentMode>().secant = false;
    let (it2, rel2) = match r {
        Ok(v) => v,
        Err((it2, msg2)) => {
            if let Some(rel) = accept_best(world, s) {
                return Ok((it1 + it2, rel));
            }
            return Err((it1 + it2, format!("{msg}; secant fallback: {msg2}")));
        }
    };
    if rel2 <= s.residual_tolerance {
        return Ok((it1 + it2, rel2));
    }
    // Close to equilibrium: finish with the consistent tangent, else with the secant.
    let u1 = world.resource::<Dofs>().u.clone();
    let trials1 = save_trials(world);
    match newton(world, s, false) {
        Ok((it3, rel)) => Ok((it1 + it2 + it3, rel)),
        Err((it3, _)) => {
            world.resource_mut::<Dofs>().u.copy_from_slice(&u1);
            restore_trials(world, &trials1);
            world.resource_mut::<crate::resources::TangentMode>().secant = true;
            let mut full = s.clone();
            full.max_iterations = 4 * s.max_iterations;
            let r = newton(world, &full, false);
            world.resource_mut::<crate::resources::TangentMode>().secant = false;
            match r {
                Ok((it4, rel)) => Ok((it1 + it2 + it3 + it4, rel)),
                Err((it4, msg4)) => match accept_best(world, s) {
                    Some(rel) => Ok((it1 + it2 + it3 + it4, rel)),
                    None => Err((it1 + it2 + it3 + it4, format!("{msg}; secant fallback: {msg4}"))),
                },
            }
        }
    }
}

/// The stall rule: when every Newton phase failed, accept the best iterate of the attempt if its
/// relative residual is below `solver.stall_tolerance` (restored and re-evaluated, and counted
/// in [`StalledIncrements`]). Returns its residual, or None.
fn accept_best(world: &mut World, s: &crate::config::SolverConfig) -> Option<f64> {
    let tol = s.stall_tolerance?;
    let best = world.resource::<BestIterate>().clone();
    if !(best.rel <= tol) || best.u.is_empty() {
        return None;
    }
    world.resource_mut::<Dofs>().u.copy_from_slice(&best.u);
    let (r, fref) = evaluate(world);
    let scale = world.resource::<LastResidual>().1;
    let rel = norm(&r) / fref.max(0.1 * scale).max(1e-12);
    let mut lr = world.resource_mut::<LastResidual>();
    lr.0 = rel;
    lr.1 = lr.1.max(fref);
    world.resource_mut::<StalledIncrements>().0 += 1;
    Some(rel)
}

/// Newton–Raphson at fixed load. With `predictor`, the first iteration is the tangent predictor
/// `K_ff δu_f = −r_f − K_fp Δu_p` at the converged state, after which the prescribed increments are
/// applied. Converged when ‖r_f‖ ≤ tol_r · max(F_ref, ε) and |δu·r| ≤ tol_e · |δu₀·r₀|.
/// Returns (iterations, relative residual) or (iterations, failure message).
fn newton(
    world: &mut World,
    s: &crate::config::SolverConfig,
    predictor: bool,
) -> Result<(usize, f64), (usize, String)> {
    let mut iters = 0;
    let mut energy0 = 0.0f64;
    if predictor {
        world.resource_mut::<GlobalSystem>().predictor = true;
        let (r, _) = evaluate(world);
        world.resource_mut::<GlobalSystem>().predictor = false;
        let mut b: Vec<f64> = {
            let sys = world.resource::<GlobalSystem>();
            r.iter().zip(&sys.predictor_rhs).map(|(ri, pi)| -ri + pi).collect()
        };
        let rhs = b.clone();
        linear_solve(world, &mut b).map_err(|m| (0, m))?;
        energy0 = dot(&b, &rhs).abs();
        add_free(world, &b, 1.0);
        let mut dofs = world.resource_mut::<Dofs>();
        let dofs = &mut *dofs;
        for (u, du) in dofs.u.iter_mut().zip(&dofs.du_prescribed) {
            *u += du;
        }
        iters += 1;
    }
    let (mut r, mut fref) = evaluate(world);
    // After the predictor only the residual decides (a linear problem converges in one step).
    let mut last_energy = 0.0;
    loop {
        let rn = norm(&r);
        if !rn.is_finite() {
            return Err((iters, "residual is not finite".into()));
        }
        // Reference force: the current reaction, but not less than a tenth of the largest
        // converged one (a fully separated specimen carries ~no load, and its residual must
        // still be judged against the forces the model has carried).
        let scale = world.resource::<LastResidual>().1;
        let rel = rn / fref.max(0.1 * scale).max(1e-12);
        world.resource_mut::<LastResidual>().0 = rel;
        if s.stall_tolerance.is_some_and(|t| rel <= t) && rel < world.resource::<BestIterate>().rel {
            let u = world.resource::<Dofs>().u.clone();
            let mut best = world.resource_mut::<BestIterate>();
            best.rel = rel;
            best.u = u;
        }
        if std::env::var_os("AFEM_DEBUG_NEWTON").is_some() {
            let mut qi = world.query::<&crate::components::InterfacePoints>();
            let fi: usize = qi
                .iter(world)
                .map(|p| p.trial.iter().filter(|t| t.failed).count())
                .sum();
            let mut qs = world.query::<&crate::components::SegmentPoints>();
            let fs: usize = qs
                .iter(world)
                .map(|p| p.trial.iter().filter(|t| t.failed).count())
                .sum();
            let ns: usize = qs.iter(world).count();
            // Branch indicators: points loading past their committed δmax, failed crack points in
            // contact (δn < 0).
            let grows = |t: &crate::cohesive::CohesivePoint, c: &crate::cohesive::CohesivePoint| {
                (0..3).any(|i| t.max_separation[i] > c.max_separation[i])
            };
            let li: usize = qi
                .iter(world)
                .map(|p| p.trial.iter().zip(&p.committed).filter(|(t, c)| grows(t, c)).count())
                .sum();
            let ls: usize = qs
                .iter(world)
                .map(|p| p.trial.iter().zip(&p.committed).filter(|(t, c)| grows(t, c)).count())
                .sum();
            let contact: usize = qs
                .iter(world)
                .map(|p| {
                    p.trial
                        .iter()
                        .zip(&p.out)
                        .filter(|(t, o)| t.failed && o.separation[0] < 0.0)
                        .count()
                })
                .sum();
            eprintln!(
                "newton it {iters} rel {rel:.3e} fref {fref:.3e} failed interface pts {fi} segment pts {fs} of {ns} segs; \
                 loading interface pts {li} segment pts {ls}; failed segment pts in contact {contact}"
            );
        }
        let energy_ok = energy0 == 0.0 || last_energy <= s.energy_tolerance * energy0;
        if rel <= s.residual_tolerance && energy_ok {
            let mut lr = world.resource_mut::<LastResidual>();
            lr.1 = lr.1.max(fref);
            return Ok((iters, rel));
        }
        if rel > 1e12 {
            return Err((iters, format!("Newton diverged (relative residual {rel:.3e})")));
        }
        if iters >= s.max_iterations {
            return Err((
                iters,
                format!(
                    "Newton did not converge in {} iterations (relative residual {rel:.3e})",
                    s.max_iterations
                ),
            ));
        }
        let mut b: Vec<f64> = r.iter().map(|x| -x).collect();
        linear_solve(world, &mut b).map_err(|m| (iters, m))?;
        iters += 1;
        let s0 = dot(&b, &r);
        if energy0 == 0.0 {
            energy0 = s0.abs();
        }
        add_free(world, &b, 1.0);
        let (mut r_new, mut f_new) = evaluate(world);
        let mut alpha = 1.0;
        if s.line_search {
            // Secant line search on s(α) = δu·r(u + α δu): when the full step overshoots
            // (s(1) of opposite sign and not reduced enough), step to the zero of the secant.
            let s1 = dot(&b, &r_new);
            if s1.is_finite() && s0 < 0.0 && s1 > 0.8 * s0.abs() {
                alpha = (s0 / (s0 - s1)).clamp(0.1, 1.0);
                add_free(world, &b, alpha - 1.0);
                let (r2, f2) = evaluate(world);
                r_new = r2;
                f_new = f2;
            }
        }
        // Near convergence a full step that raises the residual is the sign of a point hopping
        // between two branches of a law (contact/opening, loading/unloading): the iterates then
        // cycle. Backtrack along the correction (α = ½, ¼) and keep the smallest residual.
        let rel_old = rn / fref.max(0.1 * world.resource::<LastResidual>().1).max(1e-12);
        if rel_old < 1e-3 && norm(&r_new) > rn {
            let mut best = (norm(&r_new), alpha);
            let mut at = alpha;
            for trial in [0.5 * alpha, 0.25 * alpha] {
                add_free(world, &b, trial - at);
                at = trial;
                let (r2, _) = evaluate(world);
                let n2 = norm(&r2);
                if n2 < best.0 {
                    best = (n2, trial);
                }
            }
            add_free(world, &b, best.1 - at);
            alpha = best.1;
            let (r2, f2) = evaluate(world);
            r_new = r2;
            f_new = f2;
        }
        // Energy norm of the new residual along the last correction (no lag: the test applies
        // to the iterate just computed).
        last_energy = (alpha * s0).abs();
        r = r_new;
        fref = f_new;
    }
}
