//! ECS resources: mesh geometry, dof map and displacements, the global sparse system, load state,
//! solver settings, measurements and timers.

use bevy_ecs::prelude::*;

use crate::assembly::{DofMap, SparsePattern};
use crate::cohesive::YangCoxLaw;
use crate::config::CaseConfig;
use crate::mesh::Mesh;
use crate::solver::{LinearSolver, SolverCounters};

/// The case as loaded (user-given parameters).
#[derive(Resource, Clone, Debug)]
pub struct Case(pub CaseConfig);

/// Shared in-plane mesh and derived geometry.
#[derive(Resource, Clone, Debug)]
pub struct MeshGeometry {
    /// The mesh.
    pub mesh: Mesh,
    /// Number of modelled plies.
    pub n_plies: usize,
    /// Width carried by the model, for the nominal stress (mm): W/2 for the DNT quarter, W for a strip.
    pub modelled_width: f64,
    /// Length of the model along the load (mm): L/2 for the DNT quarter, L for a strip.
    pub modelled_length: f64,
    /// Total modelled thickness Σt (mm).
    pub thickness: f64,
    /// Gauge node, the factor that turns its displacement along the load into the gauge
    /// displacement (2 by symmetry for the DNT quarter), and the load axis (0 = x, 1 = y).
    pub gauge: (usize, f64, usize),
}

impl MeshGeometry {
    /// Global dof of (ply, node, component).
    #[inline]
    pub fn dof(&self, ply: usize, node: usize, comp: usize) -> usize {
        2 * (ply * self.mesh.nodes.len() + node) + comp
    }
}

/// Material model of one interface.
#[derive(Clone, Copy, Debug)]
pub enum InterfaceModel {
    /// Linear elastic sliding (delamination off).
    Elastic {
        /// Stiffness along x (N/mm³).
        kx: f64,
        /// Stiffness along y (N/mm³).
        ky: f64,
    },
    /// Yang & Cox cohesive law, modes II (x) and III (y).
    Cohesive(YangCoxLaw),
}

/// Cohesive laws of the intra-ply cracks, one per ply (None: the ply cannot crack).
#[derive(Resource, Clone, Debug, Default)]
pub struct CrackLaws(pub Vec<Option<YangCoxLaw>>);

/// Interface models, one per interface (between plies i and i + 1).
#[derive(Resource, Clone, Debug, Default)]
pub struct InterfaceModels(pub Vec<InterfaceModel>);

/// Dof map and displacement vectors (contiguous arrays over all dofs).
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Dofs {
    /// Free/prescribed numbering.
    pub map: DofMap,
    /// Current (trial) displacements.
    pub u: Vec<f64>,
    /// Displacements of the last converged increment.
    pub u_committed: Vec<f64>,
    /// Prescribed increments of the current increment (zero on free dofs), for the predictor.
    pub du_prescribed: Vec<f64>,
    /// Global dofs whose reaction forms the load F (x dofs on the loaded end).
    pub load_dofs: Vec<usize>,
    /// Topology version: bumped whenever the dof set changes (augmentation).
    pub topology: u64,
    /// Prescribed physical dofs (ghost dofs inherit their node's condition).
    pub base_prescribed: Vec<(usize, f64)>,
    /// Ghost dof → the physical dof it copies.
    pub ghost_parent: std::collections::BTreeMap<usize, usize>,
    /// Ghost dofs that inherit their physical dof's Dirichlet condition.
    pub ghost_inherits: std::collections::BTreeSet<usize>,
}

/// Mesh adjacency and entity lookup tables, built once.
#[derive(Resource, Clone, Debug, Default)]
pub struct Topology {
    /// Elements sharing at least one node with each element.
    pub node_neighbours: Vec<Vec<usize>>,
    /// Element across each edge.
    pub edge_neighbours: Vec<[Option<usize>; 4]>,
    /// Ply-element entity per (ply, quad).
    pub ply_elements: Vec<Vec<Entity>>,
    /// Interface-element entity per (interface, quad).
    pub interfaces: Vec<Vec<Entity>>,
    /// Ply entities.
    pub plies: Vec<Entity>,
}

/// The global system: fixed pattern, values, internal forces and the cached factorization.
#[derive(Resource, Default)]
pub struct GlobalSystem {
    /// Pattern of the reduced tangent.
    pub pattern: SparsePattern,
    /// Tangent values in pattern order.
    pub values: Vec<f64>,
    /// Internal force over all dofs.
    pub force: Vec<f64>,
    /// Predictor right-hand side (reduced), filled when `predictor` is set.
    pub predictor_rhs: Vec<f64>,
    /// Compute the tangent-predictor term in the next scatter.
    pub predictor: bool,
    /// Compute the border terms of dissipation control in the next scatter.
    pub border: bool,
    /// Border column (reduced): `−K_fp û`, û = the prescribed dofs' factors (filled when `border`).
    pub border_rhs: Vec<f64>,
    /// Border corner `ûᵀ K_pp û` (N/mm, filled when `border`).
    pub border_kuu: f64,
    /// û over all dofs (the prescribed factors, 0 on free dofs), scratch of the border scatter.
    pub u_hat: Vec<f64>,
    /// Boundaries of the per-thread ranges of `values` for the parallel tangent scatter
    /// ([`crate::assembly::balanced_ranges`] over the elements' slot spans; rebuilt with the
    /// pattern).
    pub tangent_ranges: Vec<usize>,
    /// Boundaries of the per-thread ranges of `force` for the parallel residual scatter (over
    /// the elements' dof spans).
    pub force_ranges: Vec<usize>,
    /// Topology the pattern/slots were built for (`u64::MAX` = never).
    pub built_for: u64,
    /// The solver (symbolic analysis of `pattern`).
    pub solver: Option<LinearSolver>,
    /// Counters carried over topology changes.
    pub counters: SolverCounters,
    /// Pattern builds performed.
    pub pattern_builds: usize,
    /// Assemblies (element evaluations and scatters of the residual) performed.
    pub assemblies: usize,
    /// Scatters of the tangent (with or without the border terms) performed: identifies the
    /// border column that goes with the current factorization.
    pub tangent_scatters: usize,
    /// Whether `values` (and the border terms) hold the tangent of the last evaluation.
    pub tangent: TangentState,
}

/// The work counters of [`GlobalSystem`]: the solver's (those of the live solver when there is
/// one, else the ones carried over topology changes), pattern builds, assemblies and tangent
/// scatters. Kept, like [`crate::systems::solve::SolveLedgers`], by the stepper's snapshot
/// before an attempt and by the restart file (byte layout: these fields in this order).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SystemCounters {
    /// [`GlobalSystem::counters`] (or the live solver's).
    pub counters: SolverCounters,
    /// [`GlobalSystem::pattern_builds`].
    pub pattern_builds: usize,
    /// [`GlobalSystem::assemblies`].
    pub assemblies: usize,
    /// [`GlobalSystem::tangent_scatters`].
    pub tangent_scatters: usize,
}

impl SystemCounters {
    /// The counters of `sys`.
    pub fn capture(sys: &GlobalSystem) -> Self {
        Self {
            counters: sys.solver.as_ref().map(|s| s.counters).unwrap_or(sys.counters),
            pattern_builds: sys.pattern_builds,
            assemblies: sys.assemblies,
            tangent_scatters: sys.tangent_scatters,
        }
    }

    /// Puts them into `sys` (and into its live solver, if any).
    pub fn restore(self, sys: &mut GlobalSystem) {
        sys.counters = self.counters;
        if let Some(s) = sys.solver.as_mut() {
            s.counters = self.counters;
        }
        sys.pattern_builds = self.pattern_builds;
        sys.assemblies = self.assemblies;
        sys.tangent_scatters = self.tangent_scatters;
    }
}

/// State of the global tangent relative to the last evaluation ([`GlobalSystem::tangent`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TangentState {
    /// Nothing evaluated yet.
    #[default]
    Empty,
    /// The element matrices of the last evaluation are in the entities' local systems but not
    /// yet scattered; `border`: the border terms of dissipation control are to be scattered too.
    Pending {
        /// Scatter the border terms.
        border: bool,
    },
    /// `values` holds the tangent of the last evaluation (with the border terms if `border`).
    Assembled {
        /// The border terms were scattered.
        border: bool,
    },
    /// The last evaluation computed no element matrices ([`SkipElementMatrices`]): a chord step
    /// solves with the factor it has; a factorization needs the evaluation again, with them.
    Missing,
}

/// Whether the element kernels skip their tangent matrices in the next evaluations (force,
/// trial states and energies only). The solver sets it before the evaluations that a chord step
/// of a secant phase follows (`solver.secant_factor_reuse`), which reuses an older
/// factorization; a mechanism added as a system after the kernels that edits the local matrices
/// ([`crate::components::LocalSystem::k`]) then edits stale numbers that are never scattered.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct SkipElementMatrices(pub bool);

/// Load state of the displacement-controlled driver.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct LoadState {
    /// Applied end displacement U of the current trial (mm).
    pub applied: f64,
    /// U of the last converged increment (mm).
    pub committed: f64,
    /// Number of converged increments so far.
    pub increment: usize,
    /// Pseudo-time step of a relaxation step at fixed U (0: the increment's ΔU/U_max).
    pub pseudo_dt: f64,
    /// Load P conjugate to U at the last converged increment (N): P = Σ_d f_d R_d over the
    /// prescribed dofs d with factors f_d (u_d = f_d U), so that dW = P dU.
    pub committed_force: f64,
    /// Path constraint of the current increment: `None` = displacement control (U = `applied`);
    /// `Some(τ)` = dissipation control (mJ), U is an unknown of Newton (see
    /// [`crate::systems::solve`]).
    pub dissipation_step: Option<f64>,
    /// Σ of the entities' booked dissipation at the last converged increment (mJ; fibre-rupture
    /// releases excluded).
    pub committed_dissipation: f64,
    /// Under dissipation control: U of the displacement step taken instead when the committed
    /// state responds elastically (mm).
    pub displacement_target: f64,
    /// The increment is a relaxation or rupture step (held U after an unstable failure at the
    /// smallest step): what it releases beyond the laws is booked as the dynamic release.
    pub unstable_step: bool,
}

/// Outcome of the last equilibrium attempt.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Equilibrium {
    /// Converged.
    pub converged: bool,
    /// Newton iterations of the attempt (all damage rounds).
    pub iterations: usize,
    /// Damage rounds (re-equilibrations at the same load).
    pub rounds: usize,
    /// Why it failed, if it did.
    pub failure: Option<String>,
    /// Last relative residual.
    pub residual: f64,
    /// Forces on the prescribed dofs at the first equilibrium of the increment (before any damage
    /// round), sorted by dof: the work integral uses these.
    pub first_forces: Vec<(usize, f64)>,
    /// External work of the increment (mJ), summed round by round, under dissipation control
    /// (U moves in every round); `None` under displacement control.
    pub round_work: Option<f64>,
    /// Under dissipation control: the first equilibrium was a displacement step to
    /// `LoadState.displacement_target`, because the dissipation predictor was not usable (an
    /// elastic response: P₀ − U₀·K_t ≤ 0, or |ΔU| above the largest displacement step).
    pub fell_back_to_displacement: bool,
    /// Fibre ruptures of the attempt when it failed (0 if it converged or ruptured nothing): the
    /// stepper tells an unstable rupture cascade from other non-convergence by it.
    pub ruptures_at_failure: usize,
    /// Under dissipation control: the attempt converged at a U past `load.max_displacement` and
    /// was refused for that alone; the stepper ends the run with a displacement step to U_max.
    /// (Not saved in the checkpoint: it concerns only the attempt just refused, which a resumed
    /// run takes again.)
    #[serde(skip)]
    pub past_max_displacement: bool,
}

impl Equilibrium {
    /// The attempt was abandoned because the run was interrupted (Ctrl-C): its failure is
    /// [`crate::systems::solve::INTERRUPTED_FAILURE`]. The stepper rolls it back without
    /// counting or logging it, and the run stops at the last converged increment.
    pub fn interrupted(&self) -> bool {
        !self.converged && self.failure.as_deref() == Some(crate::systems::solve::INTERRUPTED_FAILURE)
    }
}

/// Per-stage wall-clock totals (seconds), Rapier-style.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct StageTimers {
    /// Element kernels (ply + interface).
    pub elements: f64,
    /// Scatter into the global system.
    pub scatter: f64,
    /// Pattern and slot builds.
    pub pattern: f64,
    /// Symbolic analyses.
    pub symbolic: f64,
    /// Numeric factorizations.
    pub numeric: f64,
    /// Triangular solves.
    pub solve: f64,
    /// Damage checks and augmentation.
    pub damage: f64,
    /// Output (CSV, Rerun).
    pub output: f64,
}

/// Measured response of the current (trial) state; becomes a history row on commit.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Measures {
    /// Converged increment number (1-based).
    pub increment: usize,
    /// Applied end displacement U (mm).
    pub applied_displacement_mm: f64,
    /// Gauge displacement (mm).
    pub gauge_displacement_mm: f64,
    /// Nominal stress F / (modelled width · Σt) (MPa).
    pub nominal_stress_mpa: f64,
    /// Reaction force F at the loaded end (N).
    pub reaction_force_n: f64,
    /// Split length (mm).
    pub split_length_mm: f64,
    /// Transverse crack instances in 90° plies.
    pub transverse_cracks: usize,
    /// Transverse cracks per mm of split length.
    pub transverse_crack_density_per_mm: f64,
    /// Open transverse cracks (a failed cohesive point somewhere).
    pub open_transverse_cracks: usize,
    /// Open transverse cracks per mm of split length (same band as the density).
    pub open_transverse_crack_density_per_mm: f64,
    /// The uncut element across the split's growing tip (the next element the split enters;
    /// all zero without a split): what the growth check sees there. Not kept in restart files
    /// (recomputed every increment; written to `history.csv` as the `split_tip_*` columns).
    #[serde(skip)]
    pub split_tip: SplitTipState,
    /// Fully failed interface area, D ≥ 1 (mm²).
    pub delaminated_area_mm2: f64,
    /// Delamination wedge angle (degrees).
    pub delamination_angle_deg: f64,
    /// Ruptured ply elements.
    pub fibre_ruptures: usize,
    /// Total dissipated energy (mJ).
    pub dissipated_energy_mj: f64,
    /// External work (mJ).
    pub external_work_mj: f64,
    /// Newton iterations of this increment.
    pub newton_iterations: usize,
    /// Wall time since the start (s).
    pub wall_time_s: f64,
    /// Stored elastic energy (mJ).
    pub stored_energy_mj: f64,
    /// Energy dissipated by delamination (mJ).
    pub delamination_energy_mj: f64,
    /// Energy dissipated by shear plasticity (mJ).
    pub plastic_energy_mj: f64,
    /// Energy dissipated by intra-ply cracks (mJ).
    pub crack_energy_mj: f64,
    /// Of the delamination and crack energies, the part dissipated by the viscous
    /// regularisation (`solver.viscosity`) (mJ).
    pub viscous_energy_mj: f64,
    /// Energy released by fibre rupture (mJ).
    pub rupture_energy_mj: f64,
    /// Dynamic release (mJ, cumulative): in relaxation and rupture steps (held U after an
    /// unstable failure), the energy the structure gives up beyond what the laws book, W − U − D
    /// gained in the step. A quasi-static model has no kinetic energy; in the test this energy
    /// leaves the drop as motion, sound and heat. Not dissipated by any law of the model, so not
    /// part of `dissipated_energy_mj`; the energy balance counts it apart.
    pub dynamic_release_mj: f64,
    /// Relative residual of the accepted equilibrium (-).
    pub relative_residual: f64,
    /// |W − U − D − R| / W (-), R = `dynamic_release_mj` (0 unless a relaxation or rupture step
    /// ran; within those steps the error therefore stays at the value it had before them).
    pub energy_balance_error: f64,
    /// Interface process-zone area (mm²): points past the peak traction (softening) but not failed.
    pub process_zone_area_mm2: f64,
    /// Average strain εx over the model (-).
    pub nominal_strain_x: f64,
    /// Average strain εy over the model (-).
    pub nominal_strain_y: f64,
    /// Internal forces on the prescribed dofs (dof, force), sorted by dof, at this state (for the
    /// work integral).
    #[serde(skip)]
    pub prescribed_forces: Vec<(usize, f64)>,
    /// Load P = Σ_d f_d R_d conjugate to U (N), the force of dissipation control.
    #[serde(skip)]
    pub conjugate_load_n: f64,
    /// Intra-ply crack instances.
    pub cracks: usize,
    /// Cut ply elements.
    pub cut_elements: usize,
    /// Split length past peak traction (mm).
    pub split_open_length_mm: f64,
    /// Largest element-averaged fibre strain ε11 of the ply elements over a delaminated interface
    /// point (any failed point in the interface element of the same quad) (-).
    pub max_fibre_strain_delaminated: f64,
}

impl Measures {
    /// The internal force on prescribed dof `d` at this state (N; 0 if `d` is not prescribed).
    pub fn prescribed_force(&self, d: usize) -> f64 {
        self.prescribed_forces
            .binary_search_by_key(&d, |x| x.0)
            .map(|k| self.prescribed_forces[k].1)
            .unwrap_or(0.0)
    }
}

/// The state of the uncut ply element across the split's growing tip (the one the split enters
/// next): element averages in the ply frame and its initiation index.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SplitTipState {
    /// Quad of the element.
    pub quad: usize,
    /// |τ12| (MPa), element average.
    pub shear_stress_mpa: f64,
    /// |τ12| (MPa) extrapolated to the split's tip point (what the growth check reads besides
    /// the average, `cracking.growth_stress = "tip"`; 0 when it is not computed).
    pub shear_stress_at_tip_mpa: f64,
    /// |γ12| (-), element average.
    pub shear_strain: f64,
    /// Plastic shear strain magnitude (-), element average (Ramberg–Osgood).
    pub plastic_shear_strain: f64,
    /// Initiation index f (DESIGN 3.2): the split enters the element at f ≥ 1.
    pub initiation_index: f64,
}

/// The run's accumulated results.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct History {
    /// One row per converged increment.
    pub rows: Vec<Measures>,
    /// Peak nominal stress so far (MPa).
    pub peak_stress: f64,
}

/// Run-level facts.
#[derive(Resource, Clone, Copy, Debug)]
pub struct RunInfo {
    /// Start instant.
    pub start: std::time::Instant,
    /// Threads used for element kernels.
    pub threads: usize,
}

/// Tangent used by the cohesive kernels: consistent (default), or secant on softening branches
/// (the Newton loop's fallback when the consistent Newton fails), with the viscous regularisation
/// of the current increment. The resource holds the kernels' [`crate::element::CohesiveMode`]
/// itself (its fields are reached through `Deref`), set by the solver per increment and phase.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct TangentMode(pub crate::element::CohesiveMode);

impl std::ops::Deref for TangentMode {
    type Target = crate::element::CohesiveMode;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for TangentMode {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl TangentMode {
    /// The kernels' view of the mode.
    pub fn cohesive(&self) -> crate::element::CohesiveMode {
        self.0
    }
}

/// The assembled entities (ply elements, interface elements, cohesive segments) in one stable
/// order, by (kind, ply or interface index, quad), rebuilt with the pattern at each dof topology.
///
/// Every floating-point sum over these entities (the scatter into the global system, the energy
/// ledger, the fibre-rupture shares) runs in this order. The ECS's own query order follows its
/// archetypes, whose order depends on the history of every archetype and resource created, and
/// so changed with unrelated things, such as whether the Rerun recording is written (measured: a
/// 16th-digit difference after the first crack insertion, because the two new archetypes of cut
/// elements and segments were visited in the other order).
#[derive(Resource, Clone, Debug, Default)]
pub struct AssemblyOrder {
    /// The entities, sorted by key.
    pub entities: Vec<bevy_ecs::entity::Entity>,
}

impl AssemblyOrder {
    /// Σ f(energy state) over the assembled entities, in the stable order.
    pub fn sum_energy(world: &bevy_ecs::world::World, f: impl Fn(&crate::components::EnergyState) -> f64) -> f64 {
        world
            .resource::<AssemblyOrder>()
            .entities
            .iter()
            .filter_map(|&e| world.get::<crate::components::EnergyState>(e))
            .map(f)
            .sum()
    }
}
