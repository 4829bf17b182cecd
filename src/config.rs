//! Case configuration: plain serde data read from one TOML file per case, validated once on load.
//!
//! Every field carries its unit in its doc comment and has a default where a sensible one exists.
//! [`CaseConfig::load`] parses the file (unknown keys are errors), merges material cards named in
//! `material_files`, and validates every value; a failure is a [`ConfigError`] that names the file,
//! the field, the offending value and the allowed range.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A configuration error: the file, the field (dotted path), the value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read the file: {message}")]
    Io {
        /// File that failed.
        file: PathBuf,
        /// OS message.
        message: String,
    },
    /// The TOML did not parse or did not match the schema (unknown key, wrong type, ...).
    #[error("{file}: {message}")]
    Parse {
        /// File that failed.
        file: PathBuf,
        /// Parser message (names the key and the line).
        message: String,
    },
    /// A command-line override `--set KEY=VALUE` could not be applied.
    #[error("{file}: override `--set {key}={value}`: {message}")]
    Override {
        /// The case file the override applies to.
        file: PathBuf,
        /// Dotted path of the field, e.g. `materials.e_glass_913.cohesive.g_ic` or `plies[1].cracking`.
        key: String,
        /// The value as given.
        value: String,
        /// What is wrong (no such table, index out of range, wrong type, unknown field, ...).
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("{file}: field `{field}` = {value} is invalid: allowed {allowed}")]
    Invalid {
        /// File that holds the value.
        file: PathBuf,
        /// Dotted path of the field, e.g. `plies[0].thickness`.
        field: String,
        /// The value as written.
        value: String,
        /// The allowed range or set.
        allowed: String,
    },
}

fn default_true() -> bool {
    true
}

/// Geometry of the specimen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum GeometryConfig {
    /// Double-notched tension quarter model (DESIGN.md section 4).
    Dnt {
        /// Specimen width W (mm).
        width: f64,
        /// Specimen length L between loaded ends (mm).
        length: f64,
        /// Notch depth a from each edge (mm), 0 < a < W/2.
        notch_depth: f64,
        /// Included angle of the V-notch (degrees), in (0, 180).
        #[serde(default = "default_notch_angle")]
        notch_angle_deg: f64,
    },
    /// Unnotched rectangular strip [0, length] x [0, width] (modelled whole, no symmetry).
    Strip {
        /// Length along the load (mm).
        length: f64,
        /// Width across the load (mm).
        width: f64,
    },
}

fn default_notch_angle() -> f64 {
    60.0
}

/// Mesh controls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshConfig {
    /// Element size le in the refined zone (mm); for strips the uniform target size.
    pub element_size: f64,
    /// DNT: length along x of the uniform refined zone from the notch plane (mm). Default 20.
    #[serde(default = "default_refine_length")]
    pub refine_length: f64,
    /// DNT: depth of the refined band below the notch tip (mm). Default 2.
    #[serde(default = "default_refine_below")]
    pub refine_below: f64,
    /// DNT: geometric growth ratio of element sizes outside the refined zone (-), >= 1. Default 1.15.
    #[serde(default = "default_growth")]
    pub growth: f64,
    /// DNT: largest element size outside the refined zone (mm). Default 1.
    #[serde(default = "default_max_size")]
    pub max_size: f64,
    /// Strip: elements along x (overrides element_size).
    #[serde(default)]
    pub nx: Option<usize>,
    /// Strip: elements along y (overrides element_size).
    #[serde(default)]
    pub ny: Option<usize>,
}

fn default_refine_length() -> f64 {
    20.0
}
fn default_refine_below() -> f64 {
    2.0
}
fn default_growth() -> f64 {
    1.15
}
fn default_max_size() -> f64 {
    1.0
}

/// Ramberg–Osgood shear nonlinearity of a material (DESIGN.md 3.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShearNonlinearityConfig {
    /// Reference shear stress τ0 (MPa), > 0.
    pub tau0: f64,
    /// Coefficient α (-), >= 0.
    pub alpha: f64,
    /// Exponent n (-), >= 1.
    pub n: f64,
}

/// Fibre rupture of a material (DESIGN.md 3.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FibreRuptureConfig {
    /// Fibre-direction failure strain εf (-), in (0, 1).
    pub strain: f64,
    /// Length ℓ (mm) along the fibres over which the rupture check averages the fibre strain:
    /// the line average, over the window of length ℓ centred on the element's centroid, of the
    /// element fibre strains of the intact elements on the same fibre line (mirrored at the DNT's
    /// symmetry plane x = 0 for fibres along x). 0 (default): each element's own average
    /// (DESIGN.md 3.5). An element at least ℓ long is checked on its own average either way. This
    /// is a regularisation for mesh studies; the reference calibration does not give ℓ.
    #[serde(default)]
    pub averaging_length: f64,
}

/// Cohesive parameters (Yang & Cox mode-separated law, DESIGN.md 3.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CohesiveConfig {
    /// Mode I toughness GIc (N/mm), > 0.
    pub g_ic: f64,
    /// Mode I strength σ̂n (MPa), > 0.
    pub sigma_n: f64,
    /// Mode II toughness GIIc (N/mm), > 0.
    pub g_iic: f64,
    /// Mode II strength τ̂s (MPa), > 0.
    pub tau_s: f64,
    /// Mode III toughness GIIIc (N/mm), > 0. Default: GIIc.
    #[serde(default)]
    pub g_iiic: Option<f64>,
    /// Mode III strength τ̂t (MPa), > 0. Default: τ̂s.
    #[serde(default)]
    pub tau_t: Option<f64>,
    /// Plateau length δ2 − δ1 of the trapezoidal law (mm), >= 0. Default 0 (triangle).
    #[serde(default)]
    pub plateau: f64,
}

impl CohesiveConfig {
    /// Mode III toughness (N/mm), defaulting to mode II.
    pub fn g_iiic(&self) -> f64 {
        self.g_iiic.unwrap_or(self.g_iic)
    }
    /// Mode III strength (MPa), defaulting to mode II.
    pub fn tau_t(&self) -> f64 {
        self.tau_t.unwrap_or(self.tau_s)
    }
}

/// A transversely isotropic ply material.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialConfig {
    /// Fibre-direction modulus E1 (MPa).
    pub e1: f64,
    /// Transverse modulus E2 = E3 (MPa).
    pub e2: f64,
    /// Major Poisson ratio ν12 = ν13 (-).
    pub nu12: f64,
    /// Transverse Poisson ratio ν23 (-). Default 0.3.
    #[serde(default = "default_nu23")]
    pub nu23: f64,
    /// In-plane shear modulus G12 = G13 (MPa).
    pub g12: f64,
    /// Ramberg–Osgood in-plane shear nonlinearity; absent = linear shear.
    #[serde(default)]
    pub shear_nonlinearity: Option<ShearNonlinearityConfig>,
    /// Fibre rupture; absent = no rupture.
    #[serde(default)]
    pub fibre_rupture: Option<FibreRuptureConfig>,
    /// Cohesive law for intra-ply cracks and the interfaces it bounds.
    #[serde(default)]
    pub cohesive: Option<CohesiveConfig>,
}

fn default_nu23() -> f64 {
    0.3
}

impl MaterialConfig {
    /// Out-of-plane shear modulus across the fibres, G23 = E2 / (2 (1 + ν23)) (MPa).
    pub fn g23(&self) -> f64 {
        self.e2 / (2.0 * (1.0 + self.nu23))
    }
}

/// One ply of the modelled stack, listed from the top (ply 0) down.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlyConfig {
    /// Fibre angle θ from the global x axis (degrees).
    pub angle_deg: f64,
    /// Thickness (mm), > 0.
    pub thickness: f64,
    /// Name of the material (a key of `materials`).
    pub material: String,
    /// Allow intra-ply cracks in this ply (A-FEM). Default true.
    #[serde(default = "default_true")]
    pub cracking: bool,
    /// The material's Ramberg–Osgood shear law in this ply (false: linear shear in this ply
    /// only, a study switch; `mechanisms.shear_nonlinearity = false` turns it off in every
    /// ply). Default true.
    #[serde(default = "default_true")]
    pub shear_nonlinearity: bool,
}

/// Interfaces between consecutive plies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct InterfaceConfig {
    /// Initial shear stiffness K (N/mm³) for both sliding directions; default: the physical
    /// through-thickness shear stiffness K = 3 / (t_a/G_a + t_b/G_b) (DESIGN.md 2.2).
    #[serde(default)]
    pub stiffness: Option<f64>,
    /// Cohesive parameters of the interfaces; default: those of the upper ply's material.
    #[serde(default)]
    pub cohesive: Option<CohesiveConfig>,
}

/// Which damage mechanisms run (DESIGN.md 3.6). Each defaults to on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MechanismsConfig {
    /// Delaminating interfaces (false: linear elastic interfaces).
    #[serde(default = "default_true")]
    pub delamination: bool,
    /// Intra-ply cracking anywhere (A-FEM); per-ply switch in `plies[].cracking`.
    #[serde(default = "default_true")]
    pub intra_ply_cracking: bool,
    /// Ramberg–Osgood shear nonlinearity (false: linear shear).
    #[serde(default = "default_true")]
    pub shear_nonlinearity: bool,
    /// Fibre rupture.
    #[serde(default = "default_true")]
    pub fibre_rupture: bool,
}

impl Default for MechanismsConfig {
    fn default() -> Self {
        Self {
            delamination: true,
            intra_ply_cracking: true,
            shear_nonlinearity: true,
            fibre_rupture: true,
        }
    }
}

/// Intra-ply cracking (A-FEM) controls (DESIGN.md 3.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrackingConfig {
    /// Initial stiffness of the intra-ply crack cohesive law, modes I and II (N/mm³). It makes the
    /// law nearly rigid before softening (the crack is inserted at the peak stress). Default 1e7.
    #[serde(default = "default_crack_stiffness")]
    pub stiffness: f64,
    /// Snap tolerance as a fraction of the shortest element edge (-): a crack line closer than
    /// this to a node is moved off it, so no sub-domain is a sliver. Default 0.02.
    #[serde(default = "default_snap")]
    pub snap: f64,
    /// Gauss points per cohesive segment (1–4). Default 3.
    #[serde(default = "default_segment_points")]
    pub segment_points: usize,
    /// Single pre-placed crack mode: the only crack allowed starts in the element of ply
    /// `single_crack_ply` that contains this point (mm), and may only grow from there.
    #[serde(default)]
    pub single_crack_at: Option<[f64; 2]>,
    /// Ply of the single pre-placed crack.
    #[serde(default)]
    pub single_crack_ply: usize,
    /// Largest number of elements augmented in one damage round (-). Default 50.
    #[serde(default = "default_max_insertions")]
    pub max_insertions_per_round: usize,
    /// Where the growth check of an element just ahead of a crack tip takes its stress:
    /// "tip" (default: the larger of the element average and the stress extrapolated from the
    /// element's Gauss points to the tip's exit point) or "element_average" (DESIGN.md 3.2 to the
    /// letter). New cracks always use the element average.
    #[serde(default)]
    pub growth_stress: GrowthStress,
    /// Whether DESIGN.md 3.3's minimum-spacing rule also stops a crack from growing (true, the
    /// default, DESIGN to the letter: no crack enters an element that shares a node with an
    /// element cut by another crack of the same ply, its own tip's continuation included).
    /// false: a crack tip may continue into the uncut element ahead of it whatever cuts the
    /// elements around it; new cracks keep the rule. A study option (README "Mesh: the fine
    /// case"): on the finer meshes a short split on the row beside the main split,
    /// ahead of its tip, arrests the split for good.
    #[serde(default = "default_true")]
    pub block_growth: bool,
}

/// How the load stepper follows the equilibrium path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PathFollowing {
    /// Displacement control throughout (the run stops at a snap-back).
    #[default]
    Displacement,
    /// Displacement control until the first failed attempt, then dissipation control.
    Dissipation,
}

/// Where a secant phase starts after a failed consistent phase (`solver.secant_start`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SecantStart {
    /// The Newton sequence's start (the committed state and the load of the attempt).
    #[default]
    Start,
    /// The consistent phase's last iterate.
    Last,
    /// The consistent phase's iterate of the smallest relative residual.
    Best,
}

/// Stress used by the growth check of an element across a crack tip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GrowthStress {
    /// max(f(element average), f(stress extrapolated to the tip point)).
    #[default]
    Tip,
    /// The element average only.
    ElementAverage,
}

fn default_crack_stiffness() -> f64 {
    1e7
}
fn default_snap() -> f64 {
    0.02
}
fn default_segment_points() -> usize {
    3
}
fn default_max_insertions() -> usize {
    50
}

impl Default for CrackingConfig {
    fn default() -> Self {
        Self {
            stiffness: default_crack_stiffness(),
            snap: default_snap(),
            segment_points: default_segment_points(),
            single_crack_at: None,
            single_crack_ply: 0,
            max_insertions_per_round: default_max_insertions(),
            growth_stress: GrowthStress::default(),
            block_growth: true,
        }
    }
}

/// Boundary conditions of a strip (the DNT quarter model's are fixed by its symmetry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundaryConfig {
    /// Plies (indices into `plies`) that receive the prescribed end displacement; default all.
    #[serde(default)]
    pub loaded_plies: Option<Vec<usize>>,
    /// Strip: treat y = 0 as a symmetry plane (u_y = 0 there). Default false: the strip is
    /// modelled whole and only u_y at the node (0, 0) is fixed.
    #[serde(default)]
    pub y_symmetry: bool,
    /// Strip: suppress the transverse displacement everywhere (a 1-D model along the load, used by
    /// the shear-lag checks). Default false.
    #[serde(default)]
    pub fix_uy_everywhere: bool,
    /// Strip: load axis, "x" (default: u_x = 0 on x = 0, u_x = U on x = length) or "y" (u_y = 0 on
    /// y = 0, u_y = U on y = width; the same strip rotated by 90°).
    #[serde(default)]
    pub load_axis: LoadAxis,
    /// Strip: in-plane double cantilever (DESIGN.md 7.6) instead of tension: the end x = length is
    /// clamped (u_x = u_y = 0) and the end x = 0 is opened, u_y = +U/2 on the nodes above the
    /// mid-line and −U/2 below it (U = the opening δ); the load is the reaction of the upper arm.
    #[serde(default)]
    pub dcb: bool,
    /// DCB starter notch length a0 (mm, default 0): the element row on the mid-line (an odd
    /// `mesh.ny` puts one there) is removed for x < a0, a saw-cut of one row's width from which
    /// the split starts by augmentation.
    #[serde(default)]
    pub dcb_notch_length: f64,
}

/// Axis of the prescribed end displacement of a strip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LoadAxis {
    /// Load along x.
    #[default]
    X,
    /// Load along y.
    Y,
}

impl Default for BoundaryConfig {
    fn default() -> Self {
        Self {
            loaded_plies: None,
            y_symmetry: false,
            fix_uy_everywhere: false,
            load_axis: LoadAxis::X,
            dcb: false,
            dcb_notch_length: 0.0,
        }
    }
}

/// Displacement-controlled loading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadConfig {
    /// Largest applied end displacement U_max (mm), > 0.
    pub max_displacement: f64,
    /// Number of equal increments to U_max at the initial step size (-), >= 1.
    #[serde(default = "default_increments")]
    pub increments: usize,
    /// Smallest increment as a fraction of the initial one before giving up (-). Default 1/64.
    #[serde(default = "default_min_fraction")]
    pub min_increment_fraction: f64,
    /// Largest increment as a multiple of the initial one (-). Default 1.
    #[serde(default = "default_max_factor")]
    pub max_increment_factor: f64,
    /// Stop when the load falls below this fraction of the peak (-), in (0, 1). Default 0.5.
    #[serde(default = "default_drop")]
    pub stop_load_fraction: f64,
}

fn default_increments() -> usize {
    20
}
fn default_min_fraction() -> f64 {
    1.0 / 64.0
}
fn default_max_factor() -> f64 {
    1.0
}
fn default_drop() -> f64 {
    0.5
}

/// Newton–Raphson controls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Residual tolerance relative to the reaction force (-). Default 1e-6.
    #[serde(default = "default_rtol")]
    pub residual_tolerance: f64,
    /// Energy-norm tolerance |δu·r| relative to the first iteration's (-). Default 1e-10.
    #[serde(default = "default_etol")]
    pub energy_tolerance: f64,
    /// Largest number of Newton iterations per attempt (-). Default 25.
    #[serde(default = "default_max_iter")]
    pub max_iterations: usize,
    /// Increments converging in at most this many iterations let the step grow (-). Default 4.
    #[serde(default = "default_easy")]
    pub easy_iterations: usize,
    /// Line search on/off. Default true.
    #[serde(default = "default_true")]
    pub line_search: bool,
    /// Viscous regularisation η of the cohesive laws (interfaces and intra-ply cracks) (N/mm³,
    /// default 0 = off): a point that has not failed carries the extra traction
    /// (η/Δt)(δ − δ_committed), Δt = ΔU/U_max, so a cut-back step is more damped; the energy it
    /// dissipates is booked (`viscous_energy_mj`) and is part of the energy balance.
    #[serde(default)]
    pub viscosity: f64,
    /// Relaxation at the smallest step (-, default 0 = off; needs `viscosity` > 0): when an
    /// attempt fails at the smallest step, hold U and take pseudo-time steps of ΔU_min/U_max, at
    /// most this many in a row, so that an unstable crack advances gradually under the viscous
    /// term and the load drops at fixed displacement. A failed step halves the pseudo-time step
    /// (down to 1/1024 of it), a converged one doubles it back towards ΔU_min/U_max, and a quiet
    /// one (no insertion, load steady to 0.1 %) doubles it on, up to 1024 ΔU_min/U_max
    /// (`pipeline::MAX_RELAXATION_DT`): loading resumes after a quiet step of that length, where
    /// the viscous term is 1/1024 of the smallest loading step's, or when a step longer than
    /// ΔU_min/U_max fails (the state before it, quiet, is then the rest).
    #[serde(default)]
    pub relaxation_steps: usize,
    /// Path following (default "displacement"): "dissipation" switches to dissipation control
    /// (the secant dissipation-based arc length, `systems::solve::DissipationConstraint`) at the
    /// first failed displacement attempt, so that limit points and snap-backs are followed with U
    /// and the load both free to fall.
    #[serde(default)]
    pub path_following: PathFollowing,
    /// First dissipation step τ under dissipation control (mJ, > 0). Default: the secant
    /// dissipation ½(P₀ΔU − U₀ΔP) of the last converged displacement increment (at least 1e-3 of
    /// the external work so far).
    #[serde(default)]
    pub dissipation_step: Option<f64>,
    /// Largest dissipation step τ under dissipation control (mJ, > 0): τ₀ and every later τ are
    /// capped here, so that a steady crack is followed in increments of at most this energy (a
    /// resolution of the load–displacement curve, e.g. 0.2 mJ = GIIc × 0.22 mm² on the cut-ply
    /// strip). Default: none (τ grows by 1.5 after easy steps, limited only through |ΔU|).
    #[serde(default)]
    pub max_dissipation_step: Option<f64>,
    /// Under `path_following = "dissipation"`: the applied displacement U (mm, ≥ 0) from which
    /// dissipation control runs even if no attempt failed (0 = from the start; from an elastic
    /// state each increment then begins with a displacement step). Default: none, the switch
    /// comes at the first failed attempt. It sets the first switch only: after a resumption
    /// from rest under displacement control the stepper switches again at a failed attempt.
    #[serde(default)]
    pub dissipation_from: Option<f64>,
    /// Stall acceptance (-): when every Newton phase (consistent, secant, consistent, secant)
    /// fails but the best iterate's relative residual is at most this, the attempt is accepted
    /// and counted in `summary.json` (`stalled_attempts`) and the history's `relative_residual`.
    /// Default: equal to `residual_tolerance` (disabled).
    #[serde(default)]
    pub stall_tolerance: Option<f64>,
    /// Tolerance of the intermediate equilibria of a fibre-rupture cascade (-, relative residual
    /// in (0, 1); default: none, every equilibrium to `residual_tolerance`). Once a damage round
    /// of a load level has ruptured fibres, the load level goes on round by round at fixed U
    /// (the rupture step, or a step at held U), each equilibrium followed by a damage round that
    /// ruptures more elements: such an equilibrium only decides which elements rupture next.
    /// With this set, the equilibria after a rupture are solved to this tolerance (the energy
    /// tolerance raised to 1e-6 if below). When a damage round then changes nothing, the same state is
    /// solved on to `residual_tolerance` and the damage round runs again: the load level ends
    /// only at an equilibrium of the full tolerance (or the stall rule), as without it. The
    /// equilibria before the first rupture are untouched, so the path to the peak is the same
    /// bit for bit.
    #[serde(default)]
    pub cascade_tolerance: Option<f64>,
    /// Largest number of damage/re-equilibration rounds at one load level (-). Default 50.
    #[serde(default = "default_rounds")]
    pub max_damage_rounds: usize,
    /// End a Newton phase whose iterate comes back to one of its last 32 iterates to within
    /// 1e-9 of the largest displacement, with no iterate of that cycle under the stall
    /// tolerance: it would fail at its iteration limit (counted in `summary.json`,
    /// `cycles_ended`, `cycle_iterations_saved`). Default true.
    #[serde(default = "default_true")]
    pub cycle_check: bool,
    /// In the steps at held U (the rupture step and relaxation, with `viscosity`), the viscous
    /// traction acts on failed cohesive points as well. A fragment cut off by a failed crack, a
    /// delaminated interface and a free edge has no other stiffness there, and its dofs fly off
    /// (measured on the short DNT at le = 0.55 mm: a ghost dof of the 90° ply at the notch flank
    /// jumped 0.8 mm per iterate and Newton cycled with period 5 at every pseudo-time step).
    /// In every other step (displacement and dissipation control), a Newton sequence that ran
    /// away (an iterate beyond the model's size) is retried once from its start with the drag
    /// η/Δt on failed points only (`drag_retries` in `summary.json`). Default true.
    #[serde(default = "default_true")]
    pub viscous_failed_points: bool,
    /// Fraction of the secant stiffness t/δ that the Newton loop's secant phases use on the
    /// softening branches of the cohesive laws, in (0, 1]. 1 is the secant itself, the stiffest
    /// choice (convergence about 0.95 per iteration on the DNT); smaller values are closer to
    /// the consistent tangent and converge faster where the elastic surroundings hold the
    /// softening points (measured on six short-DNT variants: 10 827 against 12 270 iterations
    /// over all attempts at 0.25). But under dissipation control a softer tangent also moves
    /// which root of the constraint Newton finds: at 0.25 the short DNT without relaxation ended
    /// at a step refused as elastic unloading instead of at the rupture (`tests/dnt_load_drop.rs`
    /// fails). The unloading stiffness of dissipation control always uses the secant itself.
    /// Default 1.
    #[serde(default = "default_secant_scale")]
    pub secant_scale: f64,
    /// Largest extrapolation α of a secant-phase Newton step (-, in [1, 1000]; 1 = off): when
    /// the directional residual s(α) = δu·r(u + α δu) has the same sign at α = 1 as at 0 (the
    /// step stopped short), the step goes on to the zero of the secant through s(0) and s(1), at
    /// most α_max, and is kept there if the energy along the step is lower there than at α = 1
    /// and the residual norm has not grown tenfold (one more evaluation;
    /// `systems::solve::extrapolation_accepted`). The secant phases converge linearly, about
    /// 0.95 per iteration on the DNT, so α* ≈ 1/(1 − 0.95) = 20. Default 20.
    #[serde(default = "default_extrapolation")]
    pub secant_extrapolation: f64,
    /// Secant iterations per factorization (-, in [1, 1000]; 1 = factorize every iteration): a
    /// secant phase factorizes its matrix at its first iteration and then every this many, and
    /// solves with the last factor in between (a chord iteration; the secant phase is a
    /// linearly converging fixed-point iteration anyway, and its matrix changes only where
    /// points soften). Under dissipation control the border terms of the factorized matrix are
    /// kept with it. A consistent phase factorizes at each iteration. Default 3.
    #[serde(default = "default_secant_factor_reuse")]
    pub secant_factor_reuse: usize,
    /// Factorize the tangent as two domains and a separator, one domain per thread
    /// (`src/domains.rs`), where the system has at least 4 000 dofs and a balanced split; a
    /// factorization that fails that way is redone on the whole matrix. `false` (default): the
    /// whole matrix, on one thread. The split's solutions differ in their last bits, and the
    /// path through the model follows them (README, "Performance").
    #[serde(default)]
    pub two_domains: bool,
    /// Judge the energy criterion at the iterate itself: when an iterate meets the residual
    /// tolerance but the energy of the correction that led to it, |δu_{k−1}·r_{k−1}|, is still
    /// above `energy_tolerance`, the energy of the next correction, |δu_k·r_k| with δu_k solved
    /// with the last factor (one triangular solve, no assembly or factorization), decides
    /// instead. `false` (default): the lagged energy alone, which in quadratic convergence costs
    /// one more iteration per Newton phase. The converged states meet the same tolerances, but
    /// the path through the model moves with them (README, "Performance").
    #[serde(default)]
    pub energy_lookahead: bool,
    /// Where the secant phase of a Newton sequence whose consistent phase failed starts:
    /// `"start"` (default), the sequence's own start; `"last"`, the consistent phase's last
    /// iterate; `"best"`, its iterate of the smallest relative residual (both when the iterate
    /// did not run away and its relative residual is below 1, else the start). From an iterate
    /// of the consistent phase the cohesive points that failed during it stay failed in the
    /// secant phase's first iterate, so a front of failing points is not resolved twice. The
    /// path through the model moves with it (README, "Performance").
    #[serde(default)]
    pub secant_start: SecantStart,
}

fn default_secant_factor_reuse() -> usize {
    3
}

fn default_extrapolation() -> f64 {
    20.0
}

fn default_secant_scale() -> f64 {
    1.0
}

fn default_rtol() -> f64 {
    1e-6
}
fn default_etol() -> f64 {
    1e-10
}
fn default_max_iter() -> usize {
    25
}
fn default_easy() -> usize {
    4
}
fn default_rounds() -> usize {
    50
}

impl SolverConfig {
    /// Whether the viscous rupture step (and relaxation at fixed U) is configured:
    /// `relaxation_steps` > 0 with a viscosity > 0.
    pub fn rupture_step_available(&self) -> bool {
        self.relaxation_steps > 0 && self.viscosity > 0.0
    }
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            residual_tolerance: default_rtol(),
            energy_tolerance: default_etol(),
            max_iterations: default_max_iter(),
            easy_iterations: default_easy(),
            line_search: true,
            cycle_check: true,
            viscous_failed_points: true,
            secant_scale: default_secant_scale(),
            secant_extrapolation: default_extrapolation(),
            secant_factor_reuse: default_secant_factor_reuse(),
            two_domains: false,
            energy_lookahead: false,
            secant_start: SecantStart::Start,
            stall_tolerance: None,
            cascade_tolerance: None,
            viscosity: 0.0,
            relaxation_steps: 0,
            path_following: PathFollowing::default(),
            dissipation_step: None,
            max_dissipation_step: None,
            dissipation_from: None,
            max_damage_rounds: default_rounds(),
        }
    }
}

/// Outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Write the Rerun recording `<name>.rrd` (needs the `rerun` cargo feature). Default true.
    #[serde(default = "default_true")]
    pub rerun: bool,
    /// Magnification of displacements in the logged deformed meshes (-). Default 10.
    #[serde(default = "default_scale")]
    pub deformation_scale: f64,
    /// Gauge (reference) point x position (mm); the gauge displacement is twice its u_x.
    /// Default: the loaded end, so the gauge displacement equals 2U.
    #[serde(default)]
    pub gauge_x: Option<f64>,
    /// Gauge point y position (mm). Default 0 (the specimen's centre line).
    #[serde(default)]
    pub gauge_y: f64,
}

fn default_scale() -> f64 {
    10.0
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            rerun: true,
            deformation_scale: default_scale(),
            gauge_x: None,
            gauge_y: 0.0,
        }
    }
}

/// One case, as written in its TOML file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseConfig {
    /// Case name; names the output folder and the recording.
    pub name: String,
    /// Material card files (TOML, one `[NAME]` table per material) relative to this file.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub material_files: Vec<String>,
    /// Inline materials by name (override cards of the same name).
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialConfig>,
    /// Specimen geometry.
    pub geometry: GeometryConfig,
    /// Mesh controls.
    pub mesh: MeshConfig,
    /// The modelled plies, top down.
    pub plies: Vec<PlyConfig>,
    /// Interfaces.
    #[serde(default)]
    pub interface: InterfaceConfig,
    /// Mechanism switches.
    #[serde(default)]
    pub mechanisms: MechanismsConfig,
    /// Intra-ply cracking controls.
    #[serde(default)]
    pub cracking: CrackingConfig,
    /// Boundary conditions (strips).
    #[serde(default)]
    pub boundary: BoundaryConfig,
    /// Loading.
    pub load: LoadConfig,
    /// Newton solver.
    #[serde(default)]
    pub solver: SolverConfig,
    /// Outputs.
    #[serde(default)]
    pub output: OutputConfig,
    /// The file this case was read from (set by `load`).
    #[serde(skip)]
    pub source: PathBuf,
}

/// Validation context: the file and a collector of the first error.
struct Check<'a> {
    file: &'a Path,
}

impl Check<'_> {
    fn range(&self, field: &str, v: f64, lo: f64, hi: f64, lo_open: bool, hi_open: bool) -> Result<(), ConfigError> {
        let ok = v.is_finite() && (if lo_open { v > lo } else { v >= lo }) && (if hi_open { v < hi } else { v <= hi });
        if ok {
            Ok(())
        } else {
            let l = if lo_open { "(" } else { "[" };
            let h = if hi_open { ")" } else { "]" };
            let fmt = |x: f64| {
                if x.is_infinite() {
                    if x > 0.0 {
                        "inf".to_string()
                    } else {
                        "-inf".to_string()
                    }
                } else {
                    format!("{x}")
                }
            };
            Err(self.invalid(field, format!("{v}"), format!("{l}{}, {}{h}", fmt(lo), fmt(hi))))
        }
    }
    fn positive(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        self.range(field, v, 0.0, f64::INFINITY, true, true)
    }
    fn invalid(&self, field: &str, value: String, allowed: String) -> ConfigError {
        ConfigError::Invalid {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            value,
            allowed,
        }
    }
}

/// One step of an override key: a table key, optionally indexing into an array (`plies[1]`).
#[derive(Debug)]
struct KeySegment {
    name: String,
    index: Option<usize>,
}

fn parse_key(key: &str) -> Result<Vec<KeySegment>, String> {
    if key.is_empty() {
        return Err("empty key".into());
    }
    key.split('.')
        .map(|part| {
            let (name, index) = match part.split_once('[') {
                Some((n, rest)) => {
                    let i = rest
                        .strip_suffix(']')
                        .and_then(|i| i.parse::<usize>().ok())
                        .ok_or_else(|| format!("`{part}`: an index is written `name[0]`"))?;
                    (n, Some(i))
                }
                None => (part, None),
            };
            if name.is_empty() {
                return Err(format!("empty name in `{key}`"));
            }
            Ok(KeySegment {
                name: name.to_string(),
                index,
            })
        })
        .collect()
}

/// Sets `value` at `path` in `root`. Every table on the way must exist; the last key may be new
/// (an optional field left at its default), and a misspelt one is then caught by the schema.
fn set_path(root: &mut toml::Value, path: &[KeySegment], value: toml::Value) -> Result<(), String> {
    let mut here = root;
    let mut walked = String::new();
    for (i, seg) in path.iter().enumerate() {
        let last = i + 1 == path.len();
        let table = here
            .as_table_mut()
            .ok_or_else(|| format!("`{walked}` is a value, not a table"))?;
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(&seg.name);
        if last && seg.index.is_none() {
            if let Some(old) = table.get(&seg.name) {
                if old.is_table() && !value.is_table() {
                    return Err(format!("`{walked}` is a table; set one of its fields"));
                }
            }
            table.insert(seg.name.clone(), value);
            return Ok(());
        }
        if !table.contains_key(&seg.name) {
            let keys: Vec<&str> = table.keys().map(String::as_str).collect();
            return Err(format!("no `{walked}` in the case (there: {})", keys.join(", ")));
        }
        let next = table.get_mut(&seg.name).ok_or_else(|| format!("no `{walked}`"))?;
        here = match seg.index {
            None => next,
            Some(k) => {
                let arr = next
                    .as_array_mut()
                    .ok_or_else(|| format!("`{walked}` is not an array"))?;
                let n = arr.len();
                let slot = arr
                    .get_mut(k)
                    .ok_or_else(|| format!("index {k} out of range: `{walked}` has {n} entries"))?;
                walked.push_str(&format!("[{k}]"));
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
        };
    }
    Ok(())
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        file: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// What [`is_plain_name`] allows, as the error messages say it.
pub const PLAIN_NAME: &str = "a non-empty name of letters, digits, '_' or '-'";

/// A plain name (a case's `name`, a study's and its variants' names): non-empty, ASCII letters,
/// digits, `_` and `-`, so a folder name on every system.
pub fn is_plain_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-'))
}

impl CaseConfig {
    /// Reads, merges and validates a case file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read(path)?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates case text; `path` is used for messages and to resolve material files.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut case: CaseConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        case.source = path.to_path_buf();
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut merged = BTreeMap::new();
        for f in &case.material_files {
            let mpath = dir.join(f);
            let mtext = read(&mpath)?;
            let card: BTreeMap<String, MaterialConfig> = toml::from_str(&mtext).map_err(|e| ConfigError::Parse {
                file: mpath.clone(),
                message: e.to_string(),
            })?;
            for (name, m) in card {
                Check { file: &mpath }.material(&name, &m)?;
                merged.insert(name, m);
            }
        }
        for (k, v) in std::mem::take(&mut case.materials) {
            merged.insert(k, v);
        }
        case.materials = merged;
        case.validate()?;
        Ok(case)
    }

    /// The case with command-line overrides applied, each `KEY=VALUE`: KEY a dotted path into
    /// the case as [`CaseConfig::effective_toml`] writes it (materials merged under
    /// `materials.<name>`, array elements as `plies[1]`), VALUE a TOML value (`0.275`, `false`,
    /// `[1.0, 2.0]`; anything that does not parse as one is taken as a string). The result is
    /// validated like a loaded case; an error names the override and what is wrong.
    pub fn with_overrides(&self, sets: &[String]) -> Result<CaseConfig, ConfigError> {
        let err = |key: &str, value: &str, message: String| ConfigError::Override {
            file: self.source.clone(),
            key: key.to_string(),
            value: value.to_string(),
            message,
        };
        let mut root =
            toml::Value::try_from(self).map_err(|e| err("", "", format!("cannot represent the case: {e}")))?;
        for set in sets {
            let Some((key, value)) = set.split_once('=') else {
                return Err(err(set, "", "expected KEY=VALUE".into()));
            };
            let (key, value) = (key.trim(), value.trim());
            let parsed = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(value.into())),
                Err(_) => toml::Value::String(value.to_string()),
            };
            let segments = parse_key(key).map_err(|m| err(key, value, m))?;
            set_path(&mut root, &segments, parsed).map_err(|m| err(key, value, m))?;
        }
        let mut case: CaseConfig = root.try_into().map_err(|e: toml::de::Error| {
            let all = sets.join(" --set ");
            let (key, value) = all.split_once('=').unwrap_or((&all, ""));
            err(key, value, e.to_string().trim().replace('\n', " "))
        })?;
        case.source = self.source.clone();
        case.validate()?;
        Ok(case)
    }

    /// The case as one self-contained TOML text: every material inline under `materials`, no
    /// `material_files`, every default written out. `afem run` saves it as `case.toml` beside
    /// the results, so a run records exactly what it computed, overrides included, and the file
    /// runs again as it is.
    pub fn effective_toml(&self) -> Result<String, String> {
        let mut c = self.clone();
        c.material_files.clear();
        toml::to_string_pretty(&c).map_err(|e| e.to_string())
    }

    /// Validates every value; called by `load`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Check { file: &self.source };
        if !is_plain_name(&self.name) {
            return Err(c.invalid("name", format!("{:?}", self.name), PLAIN_NAME.into()));
        }
        for (name, m) in &self.materials {
            c.material(name, m)?;
        }
        match &self.geometry {
            GeometryConfig::Dnt {
                width,
                length,
                notch_depth,
                notch_angle_deg,
            } => {
                c.positive("geometry.width", *width)?;
                c.positive("geometry.length", *length)?;
                c.range("geometry.notch_depth", *notch_depth, 0.0, width / 2.0, true, true)?;
                c.range("geometry.notch_angle_deg", *notch_angle_deg, 0.0, 180.0, true, true)?;
                let flank = notch_depth * (notch_angle_deg.to_radians() / 2.0).tan();
                c.range(
                    "mesh.refine_length",
                    self.mesh.refine_length,
                    flank * 2.5,
                    length / 2.0,
                    false,
                    false,
                )?;
                c.range(
                    "mesh.refine_below",
                    self.mesh.refine_below,
                    0.0,
                    width / 2.0 - notch_depth,
                    true,
                    false,
                )?;
            }
            GeometryConfig::Strip { length, width } => {
                c.positive("geometry.length", *length)?;
                c.positive("geometry.width", *width)?;
                let a0 = self.boundary.dcb_notch_length;
                if a0 != 0.0 {
                    if !self.boundary.dcb {
                        return Err(c.invalid(
                            "boundary.dcb_notch_length",
                            format!("{a0}"),
                            "0 unless boundary.dcb = true".into(),
                        ));
                    }
                    c.range("boundary.dcb_notch_length", a0, 0.0, 0.5 * length, true, false)?;
                }
            }
        }
        c.positive("mesh.element_size", self.mesh.element_size)?;
        c.range("mesh.growth", self.mesh.growth, 1.0, 3.0, false, false)?;
        c.range(
            "mesh.max_size",
            self.mesh.max_size,
            self.mesh.element_size,
            f64::INFINITY,
            false,
            true,
        )?;
        if let Some(nx) = self.mesh.nx {
            c.range("mesh.nx", nx as f64, 1.0, 1e6, false, false)?;
        }
        if let Some(ny) = self.mesh.ny {
            c.range("mesh.ny", ny as f64, 1.0, 1e6, false, false)?;
        }
        if self.plies.is_empty() {
            return Err(c.invalid("plies", "[]".into(), "at least one ply".into()));
        }
        for (i, p) in self.plies.iter().enumerate() {
            c.range(
                &format!("plies[{i}].angle_deg"),
                p.angle_deg,
                -180.0,
                180.0,
                false,
                false,
            )?;
            c.positive(&format!("plies[{i}].thickness"), p.thickness)?;
            if !self.materials.contains_key(&p.material) {
                return Err(c.invalid(
                    &format!("plies[{i}].material"),
                    format!("{:?}", p.material),
                    format!(
                        "one of the defined materials {:?}",
                        self.materials.keys().collect::<Vec<_>>()
                    ),
                ));
            }
        }
        if let Some(k) = self.interface.stiffness {
            c.positive("interface.stiffness", k)?;
        }
        if let Some(coh) = &self.interface.cohesive {
            c.cohesive("interface.cohesive", coh)?;
        }
        if let Some(lp) = &self.boundary.loaded_plies {
            for (i, &k) in lp.iter().enumerate() {
                c.range(
                    &format!("boundary.loaded_plies[{i}]"),
                    k as f64,
                    0.0,
                    (self.plies.len() - 1) as f64,
                    false,
                    false,
                )?;
            }
            if lp.is_empty() {
                return Err(c.invalid("boundary.loaded_plies", "[]".into(), "at least one ply index".into()));
            }
        }
        c.positive("cracking.stiffness", self.cracking.stiffness)?;
        c.range("cracking.snap", self.cracking.snap, 0.0, 0.2, true, false)?;
        c.range(
            "cracking.segment_points",
            self.cracking.segment_points as f64,
            1.0,
            4.0,
            false,
            false,
        )?;
        c.range(
            "cracking.single_crack_ply",
            self.cracking.single_crack_ply as f64,
            0.0,
            (self.plies.len().max(1) - 1) as f64,
            false,
            false,
        )?;
        c.range(
            "cracking.max_insertions_per_round",
            self.cracking.max_insertions_per_round as f64,
            1.0,
            1e6,
            false,
            false,
        )?;
        c.positive("load.max_displacement", self.load.max_displacement)?;
        c.range("load.increments", self.load.increments as f64, 1.0, 1e7, false, false)?;
        c.range(
            "load.min_increment_fraction",
            self.load.min_increment_fraction,
            0.0,
            1.0,
            true,
            false,
        )?;
        c.range(
            "load.max_increment_factor",
            self.load.max_increment_factor,
            1.0,
            1e3,
            false,
            false,
        )?;
        c.range(
            "load.stop_load_fraction",
            self.load.stop_load_fraction,
            0.0,
            1.0,
            true,
            true,
        )?;
        c.range("solver.secant_scale", self.solver.secant_scale, 0.0, 1.0, true, false)?;
        c.range(
            "solver.secant_extrapolation",
            self.solver.secant_extrapolation,
            1.0,
            1e3,
            false,
            false,
        )?;
        c.range(
            "solver.residual_tolerance",
            self.solver.residual_tolerance,
            0.0,
            1.0,
            true,
            true,
        )?;
        c.range(
            "solver.energy_tolerance",
            self.solver.energy_tolerance,
            0.0,
            1.0,
            true,
            true,
        )?;
        c.range(
            "solver.secant_factor_reuse",
            self.solver.secant_factor_reuse as f64,
            1.0,
            1e3,
            false,
            false,
        )?;
        c.range(
            "solver.max_iterations",
            self.solver.max_iterations as f64,
            1.0,
            1e4,
            false,
            false,
        )?;
        c.range(
            "solver.max_damage_rounds",
            self.solver.max_damage_rounds as f64,
            1.0,
            1e5,
            false,
            false,
        )?;
        c.range("solver.viscosity", self.solver.viscosity, 0.0, 1e9, false, false)?;
        if let Some(t) = self.solver.stall_tolerance {
            c.range("solver.stall_tolerance", t, 0.0, 1.0, true, true)?;
        }
        if let Some(t) = self.solver.cascade_tolerance {
            c.range("solver.cascade_tolerance", t, 0.0, 1.0, true, true)?;
        }
        if let Some(t) = self.solver.dissipation_step {
            c.range("solver.dissipation_step", t, 0.0, 1e9, true, false)?;
        }
        if let Some(t) = self.solver.max_dissipation_step {
            c.range("solver.max_dissipation_step", t, 0.0, 1e9, true, false)?;
        }
        if let Some(u) = self.solver.dissipation_from {
            c.range("solver.dissipation_from", u, 0.0, 1e9, false, false)?;
        }
        c.range(
            "output.deformation_scale",
            self.output.deformation_scale,
            0.0,
            1e6,
            false,
            false,
        )?;
        Ok(())
    }

    /// Total modelled thickness Σt (mm).
    pub fn total_thickness(&self) -> f64 {
        self.plies.iter().map(|p| p.thickness).sum()
    }

    /// Material of ply `i`.
    pub fn ply_material(&self, i: usize) -> &MaterialConfig {
        &self.materials[&self.plies[i].material]
    }
}

impl Check<'_> {
    fn material(&self, name: &str, m: &MaterialConfig) -> Result<(), ConfigError> {
        let f = |k: &str| format!("materials.{name}.{k}");
        self.positive(&f("e1"), m.e1)?;
        self.positive(&f("e2"), m.e2)?;
        self.positive(&f("g12"), m.g12)?;
        let lim = (m.e1 / m.e2).sqrt();
        self.range(&f("nu12"), m.nu12, -lim, lim, true, true).map_err(|_| {
            self.invalid(
                &f("nu12"),
                format!("{}", m.nu12),
                format!("|nu12| < sqrt(e1/e2) = {lim:.4} (nu12^2 < E1/E2 for a positive-definite stiffness)"),
            )
        })?;
        self.range(&f("nu23"), m.nu23, -1.0, 1.0, true, true)?;
        if let Some(ro) = &m.shear_nonlinearity {
            self.positive(&f("shear_nonlinearity.tau0"), ro.tau0)?;
            self.range(
                &f("shear_nonlinearity.alpha"),
                ro.alpha,
                0.0,
                f64::INFINITY,
                false,
                true,
            )?;
            self.range(&f("shear_nonlinearity.n"), ro.n, 1.0, 100.0, false, false)?;
        }
        if let Some(fr) = &m.fibre_rupture {
            self.range(&f("fibre_rupture.strain"), fr.strain, 0.0, 1.0, true, true)?;
            self.range(
                &f("fibre_rupture.averaging_length"),
                fr.averaging_length,
                0.0,
                100.0,
                false,
                false,
            )?;
        }
        if let Some(coh) = &m.cohesive {
            self.cohesive(&f("cohesive"), coh)?;
        }
        Ok(())
    }

    fn cohesive(&self, prefix: &str, c: &CohesiveConfig) -> Result<(), ConfigError> {
        let f = |k: &str| format!("{prefix}.{k}");
        self.positive(&f("g_ic"), c.g_ic)?;
        self.positive(&f("sigma_n"), c.sigma_n)?;
        self.positive(&f("g_iic"), c.g_iic)?;
        self.positive(&f("tau_s"), c.tau_s)?;
        self.positive(&f("g_iiic"), c.g_iiic())?;
        self.positive(&f("tau_t"), c.tau_t())?;
        self.range(&f("plateau"), c.plateau, 0.0, f64::INFINITY, false, true)?;
        Ok(())
    }
}
