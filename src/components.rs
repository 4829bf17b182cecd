//! ECS components: plain data on the physical objects (plies, ply elements, interface elements).
//!
//! User-given parameters ([`PlyParams`]) are kept apart from solver state ([`PlyIntegration`],
//! [`LocalSystem`], ...). Relations are `Entity` links ([`PlyElement::ply`],
//! [`InterfaceElement::upper`], [`InterfaceElement::lower`]).

use bevy_ecs::prelude::*;

use crate::cohesive::CohesivePoint;
use crate::element::{IfPoint, InterfacePointOut, ParentPoint, SegmentPointOut};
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
#[derive(Component, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct ElementDofs(pub Vec<usize>);

/// Value slots of the local matrix entries in the global CSC pattern (see
/// [`crate::assembly::SparsePattern::slots`]); rebuilt when the dof topology changes.
#[derive(Component, Clone, Debug, Default)]
pub struct ScatterSlots {
    /// One slot per local entry (row-major), [`crate::assembly::NONE`] for an entry not stored.
    pub slots: Vec<u32>,
    /// Smallest and largest stored slot (`[u32::MAX, 0]` when none is stored): a parallel
    /// scatter skips the element in a thread whose value range this span misses.
    pub span: [u32; 2],
    /// Smallest and largest dof of the element's [`ElementDofs`] when the slots were built
    /// (`[u32::MAX, 0]` for none): the same for the force scatter.
    pub dof_span: [u32; 2],
}

impl ScatterSlots {
    /// Sets the spans of the slots and of the element's dofs `dofs`.
    pub fn set_spans(&mut self, dofs: &[usize]) {
        let stored = self.slots.iter().copied().filter(|&s| s != crate::assembly::NONE);
        self.span = [stored.clone().min().unwrap_or(u32::MAX), stored.max().unwrap_or(0)];
        self.dof_span = [
            dofs.iter().min().map_or(u32::MAX, |&d| d as u32),
            dofs.iter().max().map_or(0, |&d| d as u32),
        ];
    }
}

/// Local tangent and internal force of the last evaluation, written by the kernels: the element
/// matrix is a nalgebra matrix, entry `k[(a, b)]` = ∂f_a/∂u_b over the element's local dofs
/// ([`ElementDofs`] order).
#[derive(Component, Clone, Debug)]
pub struct LocalSystem {
    /// Tangent, n×n (N/mm).
    pub k: nalgebra::DMatrix<f64>,
    /// Internal force, n (N).
    pub f: nalgebra::DVector<f64>,
}

impl LocalSystem {
    /// A zeroed local system for `n` local dofs (the kernels fill it at the first evaluation).
    pub fn zeros(n: usize) -> Self {
        Self {
            k: nalgebra::DMatrix::zeros(n, n),
            f: nalgebra::DVector::zeros(n),
        }
    }
}

impl Default for LocalSystem {
    fn default() -> Self {
        Self::zeros(0)
    }
}

/// Integration points of a ply element and their committed and trial states.
#[derive(Component, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct PlyIntegration {
    /// Parent-domain points (ξ, η, w).
    pub points: Vec<ParentPoint>,
    /// State at the last converged increment.
    pub committed: Vec<PlyPoint>,
    /// State of the current trial (Newton iterate).
    pub trial: Vec<PlyPoint>,
}

/// Element-averaged quantities of a ply element (volume average over its integration points).
#[derive(Component, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct ElementAverage {
    /// Stress in the ply frame [σ11, σ22, τ12] (MPa).
    pub stress_local: [f64; 3],
    /// Strain in the ply frame [ε11, ε22, γ12] (-).
    pub strain_local: [f64; 3],
    /// Global stress [σx, σy, τxy] (MPa).
    pub stress_global: [f64; 3],
    /// Plastic shear strain magnitude, averaged (-).
    pub plastic_shear: f64,
    /// For an uncut element across a crack tip of its ply: the ply-frame stress [σ11, σ22, τ12]
    /// (MPa) extrapolated from its 2×2 Gauss points to the tip's exit point (the growth check,
    /// [`crate::config::GrowthStress::Tip`]); None elsewhere.
    pub tip_stress_local: Option<[f64; 3]>,
}

/// Quadratic initiation index f = (⟨σn⟩/σ̂n)² + (τs/τ̂s)² of an uncracked ply element (DESIGN.md 3.2).
#[derive(Component, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct InitiationIndex(pub f64);

/// Energies of an assembled entity at the last evaluation (mJ).
#[derive(Component, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EnergyState {
    /// Recoverable energy.
    pub stored: f64,
    /// Dissipated energy so far (viscous part included).
    pub dissipated: f64,
    /// Of which by the viscous regularisation of cohesive laws.
    pub viscous: f64,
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

/// Integration points of an interface element and their cohesive states: 2×2 Gauss over uncut
/// plies, or points on the overlay of the partitions of cut ply elements above and below.
#[derive(Component, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct InterfacePoints {
    /// Points (parent coordinates, weight, source mathematical elements).
    pub points: Vec<IfPoint>,
    /// Length of the lower ply's dof block (8, or 16 when that ply element is cut).
    pub lower_len: usize,
    /// Committed states.
    pub committed: Vec<CohesivePoint>,
    /// Trial states.
    pub trial: Vec<CohesivePoint>,
    /// Sliding, traction and damage at each point (last evaluation).
    pub out: Vec<InterfacePointOut>,
}

impl InterfacePoints {
    /// 2×2 Gauss points over two uncut plies, virgin states.
    pub fn gauss() -> Self {
        let points = crate::element::interface_gauss();
        let n = points.len();
        Self {
            points,
            lower_len: 8,
            committed: vec![CohesivePoint::default(); n],
            trial: vec![CohesivePoint::default(); n],
            out: vec![InterfacePointOut::default(); n],
        }
    }
}

/// Kind of an intra-ply crack, by the ply's fibre angle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum CrackKind {
    /// In a 90° ply (fibres across the load).
    Transverse,
    /// In a 0° ply (fibres along the load).
    Splitting,
    /// Any other angle.
    OffAxis,
}

/// End of a crack instance: the last cut element, the edge the crack leaves it through and the
/// exit point; `neighbour` is the element across that edge (None on a free or symmetry boundary).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CrackTip {
    /// Quad index of the end element.
    pub quad: usize,
    /// Local edge index (edge k joins nodes k, k+1).
    pub edge: usize,
    /// Exit point (mm).
    pub point: [f64; 2],
    /// Quad across the edge, if any.
    pub neighbour: Option<usize>,
}

/// A crack instance (an entity): a straight chain of cut elements of one ply along its fibres.
#[derive(Component, Clone, Debug)]
pub struct CrackInstance {
    /// Owning ply entity.
    pub ply: Entity,
    /// Ply index.
    pub ply_index: usize,
    /// Kind.
    pub kind: CrackKind,
    /// Cut ply-element entities in order from tip 0 to tip 1.
    pub elements: Vec<Entity>,
    /// Quads of `elements`.
    pub quads: Vec<usize>,
    /// The two ends.
    pub tips: [CrackTip; 2],
    /// The crack's ghost-node set entity.
    pub ghosts: Entity,
    /// Increment at which it started.
    pub born_increment: usize,
}

/// One ghost copy of a physical node for a crack.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GhostNode {
    /// Side of the physical node: −1 (Ω1) or +1 (Ω2); the ghost serves the other side's ME.
    pub side: i8,
    /// Ghost dofs (x, y), or None while tied to the physical node (on a tip edge).
    pub dofs: Option<[usize; 2]>,
}

/// The ghost-node set of a crack instance (an entity): physical node → ghost.
#[derive(Component, Clone, Debug, Default)]
pub struct GhostNodeSet {
    /// The crack it belongs to.
    pub crack: Option<Entity>,
    /// Ghost per mesh node.
    pub nodes: std::collections::BTreeMap<usize, GhostNode>,
}

/// Marks a cut ply element: its crack, node sides, the segment and the split of its
/// integration points between ME1 (first `split` points, Ω1) and ME2 (the rest, Ω2).
#[derive(Component, Clone, Debug)]
pub struct CutElement {
    /// Crack instance entity.
    pub crack: Entity,
    /// Cohesive segment entity.
    pub segment: Entity,
    /// Node sides (−1 Ω1, +1 Ω2).
    pub side: [i8; 4],
    /// Number of ME1 integration points.
    pub split: usize,
    /// Sub-domain polygons Ω1, Ω2 (mm).
    pub poly: [Vec<[f64; 2]>; 2],
    /// Local edges (k joins nodes k, k+1) holding the segment's end points.
    pub edges: [usize; 2],
}

/// A cohesive segment (an entity): the crack inside one cut element.
#[derive(Component, Clone, Debug)]
pub struct CohesiveSegment {
    /// Cut ply element entity.
    pub element: Entity,
    /// Crack instance entity.
    pub crack: Entity,
    /// Ply index.
    pub ply_index: usize,
    /// End points (mm).
    pub a: [f64; 2],
    /// End point (mm).
    pub b: [f64; 2],
    /// Unit normal n (from Ω1 to Ω2).
    pub normal: [f64; 2],
    /// Unit tangent s (fibre direction).
    pub tangent: [f64; 2],
    /// Ply thickness (mm).
    pub thickness: f64,
}

/// Integration points of a cohesive segment and their states.
#[derive(Component, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SegmentPoints {
    /// (ξ, η, weight·length) in the cut element's parent domain.
    pub points: Vec<[f64; 3]>,
    /// Committed states.
    pub committed: Vec<CohesivePoint>,
    /// Trial states.
    pub trial: Vec<CohesivePoint>,
    /// Outputs of the last evaluation.
    pub out: Vec<SegmentPointOut>,
}

/// Fibre rupture state of a ply element (DESIGN.md 3.5).
#[derive(Component, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct FibreRupture {
    /// Fibres ruptured (permanent once the increment is committed).
    pub ruptured: bool,
    /// Elastic energy released at rupture, booked as dissipation (mJ).
    pub dissipated_mj: f64,
    /// Fibre strain ε11 that triggered the rupture (-): the element average, or its line average
    /// over the fibre-line window when `fibre_rupture.averaging_length` > 0.
    pub strain: f64,
}
