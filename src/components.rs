//! ECS components: plain data on the physical objects (plies, ply elements, interface elements).
//!
//! User-given parameters ([`PlyParams`]) are kept apart from solver state ([`PlyIntegration`],
//! [`LocalSystem`], ...). Relations are `Entity` links ([`PlyElement::ply`],
//! [`InterfaceElement::upper`], [`InterfaceElement::lower`]).

use bevy_ecs::prelude::*;

use crate::cohesive::CohesivePoint;
use crate::element::{InterfacePointOut, ParentPoint};
use crate::material::{PlyLaw, PlyPoint};

/// A ply of the modelled stack.
#[derive(Component, Clone, Debug)]
pub struct Ply {
    /// Position in the stack, 0 = top.
    pub index: usize,
    /// Fibre angle from global x (radians).
    pub angle_rad: f64,
    /// Thickness (mm).
    pub thickness_mm: f64,
    /// Material name.
    pub material: String,
}

/// User-given constitutive parameters of a ply (never changed by the solver).
#[derive(Component, Clone, Debug)]
pub struct PlyParams {
    /// The ply law (moduli, angle, shear nonlinearity, rupture strain).
    pub law: PlyLaw,
    /// Intra-ply cracking allowed in this ply.
    pub cracking: bool,
    /// Peak tractions (σ̂n, τ̂s) of the ply's cohesive law for the initiation check (MPa).
    pub strengths: Option<(f64, f64)>,
}

/// A ply element: one in-plane quad of one ply.
#[derive(Component, Clone, Debug)]
pub struct PlyElement {
    /// The owning ply entity.
    pub ply: Entity,
    /// Index of the owning ply in the stack.
    pub ply_index: usize,
    /// Index of the quad in the shared in-plane mesh.
    pub quad: usize,
    /// Mesh node indices (counter-clockwise).
    pub nodes: [usize; 4],
}

/// Global dofs of an assembled entity, in the order of its local matrix.
#[derive(Component, Clone, Debug, Default)]
pub struct ElementDofs(pub Vec<usize>);

/// Value slots of the local matrix entries in the global CSC pattern (see
/// [`crate::assembly::SparsePattern::slots`]); rebuilt when the dof topology changes.
#[derive(Component, Clone, Debug, Default)]
pub struct ScatterSlots(pub Vec<u32>);

/// Local tangent (row-major) and internal force of the last evaluation, written by the kernels.
#[derive(Component, Clone, Debug, Default)]
pub struct LocalSystem {
    /// Tangent, n×n row-major.
    pub k: Vec<f64>,
    /// Internal force, n.
    pub f: Vec<f64>,
}

/// Integration points of a ply element and their committed and trial states.
#[derive(Component, Clone, Debug, Default)]
pub struct PlyIntegration {
    /// Parent-domain points (ξ, η, w).
    pub points: Vec<ParentPoint>,
    /// State at the last converged increment.
    pub committed: Vec<PlyPoint>,
    /// State of the current trial (Newton iterate).
    pub trial: Vec<PlyPoint>,
}

/// Element-averaged quantities of a ply element (volume average over its integration points).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct ElementAverage {
    /// Stress in the ply frame [σ11, σ22, τ12] (MPa).
    pub stress_local: [f64; 3],
    /// Strain in the ply frame [ε11, ε22, γ12] (-).
    pub strain_local: [f64; 3],
    /// Global stress [σx, σy, τxy] (MPa).
    pub stress_global: [f64; 3],
    /// Plastic shear strain magnitude, averaged (-).
    pub plastic_shear: f64,
}

/// Quadratic initiation index f = (⟨σn⟩/σ̂n)² + (τs/τ̂s)² of an uncracked ply element (DESIGN.md 3.2).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct InitiationIndex(pub f64);

/// Energies of an assembled entity at the last evaluation (mJ).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct EnergyState {
    /// Recoverable energy.
    pub stored: f64,
    /// Dissipated energy so far.
    pub dissipated: f64,
}

/// An interface element between two consecutive plies over one in-plane quad.
#[derive(Component, Clone, Debug)]
pub struct InterfaceElement {
    /// Upper ply entity (smaller stack index).
    pub upper: Entity,
    /// Lower ply entity.
    pub lower: Entity,
    /// Index of the interface (between plies `index` and `index + 1`).
    pub index: usize,
    /// Quad index in the shared mesh.
    pub quad: usize,
    /// Mesh node indices.
    pub nodes: [usize; 4],
}

/// Cohesive state of an interface element's 2×2 integration points.
#[derive(Component, Clone, Debug, Default)]
pub struct InterfacePoints {
    /// Committed states.
    pub committed: [CohesivePoint; 4],
    /// Trial states.
    pub trial: [CohesivePoint; 4],
    /// Sliding, traction and damage at each point (last evaluation).
    pub out: [InterfacePointOut; 4],
}

/// Fibre rupture state of a ply element (DESIGN.md 3.5).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct FibreRupture {
    /// Fibres ruptured (permanent once the increment is committed).
    pub ruptured: bool,
    /// Elastic energy released at rupture, booked as dissipation (mJ).
    pub dissipated_mj: f64,
}
