//! Restart files: `checkpoint.bin` holds the committed state of a run after a converged increment
//! (every entity's integration-point states, the crack network, the dof vectors, the ledgers and
//! the load stepper's state), and [`restore`] puts it back into a freshly built world.
//!
//! What is saved is what the next attempt reads. The static entities (plies, ply elements,
//! interface elements) are rebuilt from the case by [`crate::model::build_world`] and addressed by
//! (ply, quad) and (interface, quad); the entities augmentation spawned (crack instances,
//! ghost-node sets, cohesive segments) are saved in their creation order and spawned again in it,
//! so that every `Entity`-ordered loop (the ghost dofs of the cracks a round touched are numbered
//! in that order) visits them as before. What is rebuilt rather than saved: the sparsity pattern,
//! the symbolic analysis and the factor (the next attempt factorizes at its first iterate
//! anyway), the stable assembly order (keyed by physical indices), the mesh and its lookup tables.
//!
//! A resumed run continues bit for bit what the interrupted one would have computed (measured:
//! `tests/checkpoint_resume.rs`, and the main job killed at increment 36 and resumed), with one
//! condition. A rolled-back attempt frees the entities it spawned, and bevy 0.20 hands freed
//! slots out again once 128 have gathered in its local free list; a restored world starts with
//! an empty list and cannot reproduce which later crack gets which slot. Past 128 freed entities
//! ([`Checkpoint::freed_entities`]) a resumed run continues the same state of the same model, and
//! where a damage round then numbers its new ghost dofs in another order its later increments
//! may differ in the last digits (the path noise of the crack-insertion order).
//!
//! The format is a header (`AFEMCKPT`, [`FORMAT`]) and the bincode of [`Checkpoint`]; it is
//! written to a temporary file and renamed, so a run killed while writing leaves the previous
//! checkpoint.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::components::*;
use crate::pipeline::{PathFollowingStats, RelaxationSteps, RuptureSteps, Stepper};
use crate::resources::*;
use crate::systems::crack::{AugmentUndo, CrackLog};
use crate::systems::damage::PendingDamage;
use crate::systems::solve::*;

/// Version of the checkpoint layout; a file of another version is refused. Bumped with every
/// change of the saved types (bincode is not self-describing): 1 = commit 142c7eb; 2 = the count
/// of freed entities appended (a format-1 file is read as format 2 with a count of 0); 3 = the
/// stepper's [`Stepper::resumed_under_dissipation`] appended (false in files of formats 1 and 2).
pub const FORMAT: u32 = 3;

/// File name of the checkpoint in the output folder.
pub const FILE: &str = "checkpoint.bin";

/// The case tables a resumed run may override (`afem resume --set`): the Newton and stepping
/// settings and the load schedule, not the model.
pub const RESUME_OVERRIDABLE: [&str; 2] = ["solver.", "load."];

/// Errors of reading or restoring a checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file cannot be read.
    #[error("cannot read {path}: {message}")]
    Read {
        /// Path.
        path: PathBuf,
        /// OS or decoder message.
        message: String,
    },
    /// The file is of another format version or another build of the model.
    #[error("{path}: {message}")]
    Incompatible {
        /// Path.
        path: PathBuf,
        /// What does not match.
        message: String,
    },
}

/// An entity of the saved world, by what it is rather than by its number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum EntityRef {
    /// Ply `i` of the stack.
    Ply(usize),
    /// Ply element (ply, quad).
    PlyElement(usize, usize),
    /// Interface element (interface, quad).
    Interface(usize, usize),
    /// The k-th entity spawned by augmentation (in creation order).
    Dynamic(usize),
    /// An entity that no longer exists (a link left in a log).
    Gone,
}

/// State of a ply element.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct PlyElementState<'a> {
    dofs: Cow<'a, ElementDofs>,
    integration: Cow<'a, PlyIntegration>,
    average: ElementAverage,
    index: InitiationIndex,
    energy: EnergyState,
    rupture: FibreRupture,
    cut: Option<CutState<'a>>,
}

/// [`CutElement`] with its links as [`EntityRef`]s.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct CutState<'a> {
    crack: EntityRef,
    segment: EntityRef,
    side: [i8; 4],
    split: usize,
    poly: Cow<'a, [Vec<[f64; 2]>; 2]>,
    edges: [usize; 2],
}

/// State of an interface element.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct InterfaceState<'a> {
    dofs: Cow<'a, ElementDofs>,
    points: Cow<'a, InterfacePoints>,
    energy: EnergyState,
}

/// [`CrackInstance`] with its links as [`EntityRef`]s.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct CrackState<'a> {
    ply: EntityRef,
    ply_index: usize,
    kind: CrackKind,
    elements: Vec<EntityRef>,
    quads: Cow<'a, [usize]>,
    tips: [CrackTip; 2],
    ghosts: EntityRef,
    born_increment: usize,
}

/// [`GhostNodeSet`] with its link as an [`EntityRef`].
#[derive(Clone, Debug, Serialize, Deserialize)]
struct GhostState<'a> {
    crack: Option<EntityRef>,
    nodes: Cow<'a, BTreeMap<usize, GhostNode>>,
}

/// A cohesive segment entity: [`CohesiveSegment`] (links as [`EntityRef`]s), its points, dofs and
/// energies.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct SegmentState<'a> {
    element: EntityRef,
    crack: EntityRef,
    ply_index: usize,
    a: [f64; 2],
    b: [f64; 2],
    normal: [f64; 2],
    tangent: [f64; 2],
    thickness: f64,
    points: Cow<'a, SegmentPoints>,
    dofs: Cow<'a, ElementDofs>,
    energy: EnergyState,
}

/// An entity spawned by augmentation, with whichever of its components exist (none for a crack
/// merged into another).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct DynamicState<'a> {
    crack: Option<CrackState<'a>>,
    ghosts: Option<GhostState<'a>>,
    segment: Option<SegmentState<'a>>,
}

/// [`CrackLog`] with its crack links as [`EntityRef`]s.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct CrackLogState {
    insertions: Vec<(usize, usize, usize, EntityRef, f64)>,
    rounds: usize,
    time_s: f64,
}

/// Run-level counters and ledgers (resources).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Ledgers<'a> {
    load: LoadState,
    equilibrium: Cow<'a, Equilibrium>,
    timers: StageTimers,
    measures: Cow<'a, Measures>,
    history: Cow<'a, History>,
    /// The fields of [`Measures`] its serialization skips (prescribed forces, conjugate load),
    /// for `measures` and then each history row.
    skipped: Vec<(Cow<'a, [(usize, f64)]>, f64)>,
    crack_log: Option<CrackLogState>,
    pending_ruptured: Vec<EntityRef>,
    pending_committed: Vec<EntityRef>,
    damage_changed: DamageChanged,
    /// The Newton phases' ledgers (serialized inline: the fields of [`SolveLedgers`] in order).
    solve: SolveLedgers,
    relaxations: RelaxationSteps,
    ruptures: RuptureSteps,
    path: PathFollowingStats,
    tangent_mode: crate::element::CohesiveMode,
    /// The global system's counters (inline: the fields of [`SystemCounters`] in order).
    system: SystemCounters,
}

/// The contents of `checkpoint.bin`: borrowed from the world when written ([`capture_ref`], so
/// that a checkpoint of a large model does not hold a second copy of its state), owned when read
/// ([`read`], `Checkpoint<'static>`). Both serialize the same bytes.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint<'a> {
    /// [`FORMAT`].
    pub format: u32,
    /// The afem version that wrote it.
    pub version: String,
    /// The case as run ([`crate::config::CaseConfig::effective_toml`]).
    pub case_toml: String,
    /// The case file it was read from.
    pub case_source: PathBuf,
    /// Converged increments at the checkpoint.
    pub increments: usize,
    /// Wall time of the run up to the checkpoint (s).
    pub elapsed_s: f64,
    /// The load stepper's state.
    pub stepper: Stepper,
    /// Byte lengths of the line-oriented output files at the checkpoint (name, length): a
    /// resumed run cuts them back to these and appends.
    pub files: Vec<(String, u64)>,
    /// Shape of the model: plies, quads, interfaces (checked on restore).
    shape: [usize; 3],
    dofs: Cow<'a, Dofs>,
    ply_elements: Vec<PlyElementState<'a>>,
    interfaces: Vec<InterfaceState<'a>>,
    dynamic: Vec<DynamicState<'a>>,
    ledgers: Ledgers<'a>,
    /// [`CrackLog::freed_entities`] at the checkpoint (last, so that a format-1 file, which
    /// lacks it, reads as format 2 with 0 appended).
    freed_entities: usize,
    /// [`Stepper::resumed_under_dissipation`] (last, so that files of formats 1 and 2 read as
    /// format 3 with `false` appended).
    resumed_under_dissipation: bool,
}

impl Checkpoint<'_> {
    /// The case it was written for (parsed from [`Checkpoint::case_toml`]).
    pub fn case(&self) -> Result<crate::config::CaseConfig, crate::config::ConfigError> {
        crate::config::CaseConfig::from_toml_str(&self.case_toml, &self.case_source)
    }

    /// The case with `sets` (`KEY=VALUE`, as `afem run --set`) applied for the rest of the run.
    /// Only fields of how the rest is solved may change, those under [`RESUME_OVERRIDABLE`]:
    /// the saved state belongs to one model (mesh, plies, materials, mechanisms, outputs).
    pub fn case_with(&self, sets: &[String]) -> Result<crate::config::CaseConfig, crate::config::ConfigError> {
        let case = self.case()?;
        for set in sets {
            let (key, value) = set.split_once('=').unwrap_or((set.as_str(), ""));
            let key = key.trim();
            if !RESUME_OVERRIDABLE.iter().any(|p| key.starts_with(p)) {
                return Err(crate::config::ConfigError::Override {
                    file: case.source.clone(),
                    key: key.to_string(),
                    value: value.trim().to_string(),
                    message: format!(
                        "a resumed run goes on with the saved model: only fields under {} can change",
                        RESUME_OVERRIDABLE.join(", ")
                    ),
                });
            }
        }
        case.with_overrides(sets)
    }

    /// Entities freed by rolled-back augmentation before the checkpoint (see the module
    /// documentation: from 128 on, bevy reuses freed slots, and a resumed run may then differ
    /// from the uninterrupted one in the last digits).
    pub fn freed_entities(&self) -> usize {
        self.freed_entities
    }

    /// U of the committed state at the checkpoint (mm).
    pub fn committed_displacement_mm(&self) -> f64 {
        self.ledgers.load.committed
    }
}

/// Entity ↔ [`EntityRef`] maps of a world.
struct Refs {
    to_ref: BTreeMap<Entity, EntityRef>,
}

impl Refs {
    fn get(&self, e: Entity) -> EntityRef {
        self.to_ref.get(&e).copied().unwrap_or(EntityRef::Gone)
    }
}

/// Every entity spawned by augmentation that the world still links to, in creation order
/// (entity index; see the module documentation): the cracks and segments of the cut ply
/// elements, the cracks' ghost-node sets, and the cracks named in the insertion log (a crack
/// merged into another keeps its entity, without components, there).
fn dynamic_entities(world: &World, topo: &Topology) -> Vec<Entity> {
    let mut set: BTreeSet<Entity> = BTreeSet::new();
    for &e in topo.ply_elements.iter().flatten() {
        if let Some(c) = world.get::<CutElement>(e) {
            set.insert(c.crack);
            set.insert(c.segment);
        }
    }
    let cracks: Vec<Entity> = set.iter().copied().collect();
    for c in cracks {
        if let Some(ci) = world.get::<CrackInstance>(c) {
            set.insert(ci.ghosts);
        }
    }
    if let Some(log) = world.get_resource::<CrackLog>() {
        set.extend(log.insertions.iter().map(|i| i.3));
    }
    let mut v: Vec<Entity> = set.into_iter().filter(|&e| world.get_entity(e).is_ok()).collect();
    v.sort_by_key(|e| (e.index(), e.generation().to_bits()));
    v
}

/// Captures the committed state of `world` (call where the stepper is between attempts:
/// [`crate::pipeline::run_load_steps_from`]'s checkpoint hook).
pub fn capture_ref<'w>(
    world: &'w World,
    stepper: &Stepper,
    files: Vec<(String, u64)>,
    elapsed_s: f64,
) -> Result<Checkpoint<'w>, String> {
    let case = world.resource::<Case>().0.clone();
    let topo = world.resource::<Topology>().clone();
    let mut to_ref = BTreeMap::new();
    for (i, &p) in topo.plies.iter().enumerate() {
        to_ref.insert(p, EntityRef::Ply(i));
    }
    for (p, row) in topo.ply_elements.iter().enumerate() {
        for (q, &e) in row.iter().enumerate() {
            to_ref.insert(e, EntityRef::PlyElement(p, q));
        }
    }
    for (i, row) in topo.interfaces.iter().enumerate() {
        for (q, &e) in row.iter().enumerate() {
            to_ref.insert(e, EntityRef::Interface(i, q));
        }
    }
    let dynamic = dynamic_entities(world, &topo);
    for (k, &e) in dynamic.iter().enumerate() {
        to_ref.insert(e, EntityRef::Dynamic(k));
    }
    let refs = Refs { to_ref };
    // A component every element of its kind carries (built by `build_world`).
    fn required<'w, T: Component + Clone>(w: bevy_ecs::world::EntityRef<'w>, what: &str) -> Result<Cow<'w, T>, String> {
        w.get::<T>()
            .map(Cow::Borrowed)
            .ok_or_else(|| format!("checkpoint: {what} {:?} has no {}", w.id(), std::any::type_name::<T>()))
    }
    let missing = |what: &str, e: Entity| format!("checkpoint: {what} {e:?} has no state");
    let mut ply_elements = Vec::with_capacity(topo.ply_elements.iter().map(Vec::len).sum());
    for row in &topo.ply_elements {
        for &e in row {
            let w = world.get_entity(e).map_err(|_| missing("ply element", e))?;
            let cut = w.get::<CutElement>().map(|c| CutState {
                crack: refs.get(c.crack),
                segment: refs.get(c.segment),
                side: c.side,
                split: c.split,
                poly: Cow::Borrowed(&c.poly),
                edges: c.edges,
            });
            ply_elements.push(PlyElementState {
                dofs: required(w, "ply element")?,
                integration: required(w, "ply element")?,
                average: w.get::<ElementAverage>().copied().unwrap_or_default(),
                index: w.get::<InitiationIndex>().copied().unwrap_or_default(),
                energy: w.get::<EnergyState>().copied().unwrap_or_default(),
                rupture: w.get::<FibreRupture>().copied().unwrap_or_default(),
                cut,
            });
        }
    }
    let mut interfaces = Vec::new();
    for row in &topo.interfaces {
        for &e in row {
            let w = world.get_entity(e).map_err(|_| missing("interface element", e))?;
            interfaces.push(InterfaceState {
                dofs: required(w, "interface element")?,
                points: required(w, "interface element")?,
                energy: w.get::<EnergyState>().copied().unwrap_or_default(),
            });
        }
    }
    let mut dyn_states = Vec::with_capacity(dynamic.len());
    for &e in &dynamic {
        let w = world.get_entity(e).map_err(|_| missing("crack entity", e))?;
        let crack = w.get::<CrackInstance>().map(|c| CrackState {
            ply: refs.get(c.ply),
            ply_index: c.ply_index,
            kind: c.kind,
            elements: c.elements.iter().map(|&x| refs.get(x)).collect(),
            quads: Cow::Borrowed(&c.quads[..]),
            tips: c.tips,
            ghosts: refs.get(c.ghosts),
            born_increment: c.born_increment,
        });
        let ghosts = w.get::<GhostNodeSet>().map(|g| GhostState {
            crack: g.crack.map(|c| refs.get(c)),
            nodes: Cow::Borrowed(&g.nodes),
        });
        let segment = match (w.get::<CohesiveSegment>(), w.get::<SegmentPoints>()) {
            (Some(s), Some(p)) => Some(SegmentState {
                element: refs.get(s.element),
                crack: refs.get(s.crack),
                ply_index: s.ply_index,
                a: s.a,
                b: s.b,
                normal: s.normal,
                tangent: s.tangent,
                thickness: s.thickness,
                points: Cow::Borrowed(p),
                dofs: w
                    .get::<ElementDofs>()
                    .map_or_else(|| Cow::Owned(ElementDofs::default()), Cow::Borrowed),
                energy: w.get::<EnergyState>().copied().unwrap_or_default(),
            }),
            _ => None,
        };
        dyn_states.push(DynamicState { crack, ghosts, segment });
    }
    let sys = world.resource::<GlobalSystem>();
    let pending = world.resource::<PendingDamage>();
    let ledgers = Ledgers {
        load: *world.resource::<LoadState>(),
        equilibrium: Cow::Borrowed(world.resource::<Equilibrium>()),
        timers: *world.resource::<StageTimers>(),
        measures: Cow::Borrowed(world.resource::<Measures>()),
        history: Cow::Borrowed(world.resource::<History>()),
        skipped: std::iter::once(world.resource::<Measures>())
            .chain(world.resource::<History>().rows.iter())
            .map(|m| (Cow::Borrowed(&m.prescribed_forces[..]), m.conjugate_load_n))
            .collect(),
        crack_log: world.get_resource::<CrackLog>().map(|l| CrackLogState {
            insertions: l
                .insertions
                .iter()
                .map(|&(i, p, q, c, f)| (i, p, q, refs.get(c), f))
                .collect(),
            rounds: l.rounds,
            time_s: l.time_s,
        }),
        pending_ruptured: pending.ruptured.iter().map(|&e| refs.get(e)).collect(),
        pending_committed: pending.committed.iter().map(|&e| refs.get(e)).collect(),
        damage_changed: *world.resource::<DamageChanged>(),
        solve: SolveLedgers::capture(world),
        relaxations: *world.resource::<RelaxationSteps>(),
        ruptures: *world.resource::<RuptureSteps>(),
        path: *world.resource::<PathFollowingStats>(),
        tangent_mode: world.resource::<TangentMode>().0,
        system: SystemCounters::capture(sys),
    };
    Ok(Checkpoint {
        format: FORMAT,
        version: env!("CARGO_PKG_VERSION").to_string(),
        case_toml: case.effective_toml()?,
        case_source: case.source.clone(),
        increments: ledgers.history.rows.len(),
        elapsed_s,
        stepper: *stepper,
        files,
        shape: [
            topo.plies.len(),
            topo.ply_elements.first().map_or(0, Vec::len),
            topo.interfaces.len(),
        ],
        dofs: Cow::Borrowed(world.resource::<Dofs>()),
        ply_elements,
        interfaces,
        dynamic: dyn_states,
        freed_entities: world.get_resource::<CrackLog>().map_or(0, |l| l.freed_entities),
        resumed_under_dissipation: stepper.resumed_under_dissipation,
        ledgers,
    })
}

/// First bytes of a checkpoint file.
const MAGIC: &[u8; 8] = b"AFEMCKPT";

/// The bincode options of the file (the read also bounds every length by the file's size, so a
/// damaged file is an error, not an allocation of a garbage length).
fn options() -> impl bincode::Options {
    use bincode::Options;
    bincode::DefaultOptions::new().with_fixint_encoding()
}

/// Writes `ck` to `dir/checkpoint.bin` (through a temporary file and a rename): the magic
/// bytes, [`FORMAT`] (u32, little endian), then the bincode of `ck`.
pub fn write(dir: &Path, ck: &Checkpoint) -> std::io::Result<()> {
    use bincode::Options;
    use std::io::Write;
    let path = dir.join(FILE);
    let tmp = dir.join(format!("{FILE}.tmp"));
    {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        w.write_all(MAGIC)?;
        w.write_all(&FORMAT.to_le_bytes())?;
        options().serialize_into(&mut w, ck).map_err(std::io::Error::other)?;
        w.flush()?;
        w.get_ref().sync_all()?;
    }
    std::fs::rename(&tmp, &path)
}

/// Reads `dir/checkpoint.bin`.
pub fn read(dir: &Path) -> Result<Checkpoint<'static>, CheckpointError> {
    use bincode::Options;
    use std::io::Read;
    let path = dir.join(FILE);
    let err = |m: String| CheckpointError::Read {
        path: path.clone(),
        message: m,
    };
    let file = std::fs::File::open(&path).map_err(|e| err(e.to_string()))?;
    let len = file.metadata().map_err(|e| err(e.to_string()))?.len();
    let mut r = std::io::BufReader::new(file);
    let mut head = [0u8; 12];
    if r.read_exact(&mut head).is_err() || &head[..8] != MAGIC {
        return Err(CheckpointError::Incompatible {
            path,
            message: "not an afem checkpoint (no AFEMCKPT header)".into(),
        });
    }
    let format = u32::from_le_bytes([head[8], head[9], head[10], head[11]]);
    let ck: Checkpoint<'static> = match format {
        FORMAT => options().with_limit(len).deserialize_from(r),
        1 | 2 => {
            // Format 2 is format 3 without the trailing flag (a bool, one byte): read as false;
            // format 1 lacks the count before it as well (u64, fixed-width): read as 0.
            let mut bytes = Vec::new();
            r.read_to_end(&mut bytes).map_err(|e| err(e.to_string()))?;
            if format == 1 {
                bytes.extend_from_slice(&0u64.to_le_bytes());
            }
            bytes.push(0);
            options().with_limit(len + 9).deserialize(&bytes)
        }
        _ => {
            return Err(CheckpointError::Incompatible {
                path,
                message: format!("checkpoint format {format} (this afem reads formats 1 to {FORMAT})"),
            })
        }
    }
    .map_err(|e| err(format!("damaged checkpoint: {e}")))?;
    let mut stepper = ck.stepper;
    stepper.resumed_under_dissipation = ck.resumed_under_dissipation;
    Ok(Checkpoint {
        format: FORMAT,
        stepper,
        ..ck
    })
}

/// The world of a checkpoint, to inspect (the cracks, their ghost-node sets, the integration
/// points of a stopped run) without running anything: the model built from the saved case and the
/// saved state restored into it. The outputs are not opened.
pub fn world_from(ck: &Checkpoint, threads: usize) -> Result<World, String> {
    let case = ck.case().map_err(|e| e.to_string())?;
    let (mut world, _) = crate::model::build_world(&case, threads).map_err(|e| e.to_string())?;
    restore(&mut world, ck)?;
    Ok(world)
}

/// Puts the saved state into `world`, freshly built from the same case by
/// [`crate::model::build_world`] (and with nothing run on it yet).
pub fn restore(world: &mut World, ck: &Checkpoint) -> Result<(), String> {
    let topo = world.resource::<Topology>().clone();
    let shape = [
        topo.plies.len(),
        topo.ply_elements.first().map_or(0, Vec::len),
        topo.interfaces.len(),
    ];
    if shape != ck.shape {
        return Err(format!(
            "the model built from the case has {} plies, {} quads and {} interfaces; the checkpoint {}, {} and {}",
            shape[0], shape[1], shape[2], ck.shape[0], ck.shape[1], ck.shape[2]
        ));
    }
    // The resources augmentation creates on first use exist before the entities are spawned.
    world.insert_resource(AugmentUndo::default());
    // Spawn the dynamic entities in creation order, then resolve every link.
    let spawned: Vec<Entity> = (0..ck.dynamic.len()).map(|_| world.spawn_empty().id()).collect();
    let resolve = |r: EntityRef| -> Result<Entity, String> {
        match r {
            EntityRef::Ply(i) => topo.plies.get(i).copied(),
            EntityRef::PlyElement(p, q) => topo.ply_elements.get(p).and_then(|v| v.get(q)).copied(),
            EntityRef::Interface(i, q) => topo.interfaces.get(i).and_then(|v| v.get(q)).copied(),
            EntityRef::Dynamic(k) => spawned.get(k).copied(),
            EntityRef::Gone => Some(Entity::PLACEHOLDER),
        }
        .ok_or_else(|| format!("checkpoint: link to {r:?} outside the model"))
    };
    for (k, d) in ck.dynamic.iter().enumerate() {
        let e = spawned[k];
        if let Some(c) = &d.crack {
            let ci = CrackInstance {
                ply: resolve(c.ply)?,
                ply_index: c.ply_index,
                kind: c.kind,
                elements: c.elements.iter().map(|&x| resolve(x)).collect::<Result<_, _>>()?,
                quads: c.quads.to_vec(),
                tips: c.tips,
                ghosts: resolve(c.ghosts)?,
                born_increment: c.born_increment,
            };
            world.entity_mut(e).insert(ci);
        }
        if let Some(g) = &d.ghosts {
            let gs = GhostNodeSet {
                crack: g.crack.map(resolve).transpose()?,
                nodes: g.nodes.clone().into_owned(),
            };
            world.entity_mut(e).insert(gs);
        }
        if let Some(s) = &d.segment {
            let n = s.dofs.0.len();
            let seg = CohesiveSegment {
                element: resolve(s.element)?,
                crack: resolve(s.crack)?,
                ply_index: s.ply_index,
                a: s.a,
                b: s.b,
                normal: s.normal,
                tangent: s.tangent,
                thickness: s.thickness,
            };
            world.entity_mut(e).insert((
                seg,
                s.points.clone().into_owned(),
                s.dofs.clone().into_owned(),
                ScatterSlots::default(),
                LocalSystem::zeros(n),
                s.energy,
            ));
        }
    }
    let mut k = 0;
    for row in &topo.ply_elements {
        for &e in row {
            let s = &ck.ply_elements[k];
            k += 1;
            let n = s.dofs.0.len();
            let mut em = world.entity_mut(e);
            em.insert((
                s.dofs.clone().into_owned(),
                s.integration.clone().into_owned(),
                s.average,
                s.index,
                s.energy,
                s.rupture,
                LocalSystem::zeros(n),
            ));
            if let Some(c) = &s.cut {
                let cut = CutElement {
                    crack: resolve(c.crack)?,
                    segment: resolve(c.segment)?,
                    side: c.side,
                    split: c.split,
                    poly: c.poly.clone().into_owned(),
                    edges: c.edges,
                };
                world.entity_mut(e).insert(cut);
            }
        }
    }
    let mut k = 0;
    for row in &topo.interfaces {
        for &e in row {
            let s = &ck.interfaces[k];
            k += 1;
            let n = s.dofs.0.len();
            world.entity_mut(e).insert((
                s.dofs.clone().into_owned(),
                s.points.clone().into_owned(),
                s.energy,
                LocalSystem::zeros(n),
            ));
        }
    }
    let l = &ck.ledgers;
    world.insert_resource(ck.dofs.clone().into_owned());
    world.insert_resource(l.load);
    world.insert_resource(l.equilibrium.clone().into_owned());
    world.insert_resource(l.timers);
    let mut measures = l.measures.clone().into_owned();
    let mut history = l.history.clone().into_owned();
    if l.skipped.len() != history.rows.len() + 1 {
        return Err("checkpoint: the skipped measure fields do not match the history".into());
    }
    for (m, (forces, p)) in std::iter::once(&mut measures)
        .chain(history.rows.iter_mut())
        .zip(&l.skipped)
    {
        m.prescribed_forces = forces.to_vec();
        m.conjugate_load_n = *p;
    }
    world.insert_resource(measures);
    world.insert_resource(history);
    if let Some(log) = &l.crack_log {
        let insertions = log
            .insertions
            .iter()
            .map(|&(i, p, q, c, f)| resolve(c).map(|c| (i, p, q, c, f)))
            .collect::<Result<_, _>>()?;
        world.insert_resource(CrackLog {
            insertions,
            rounds: log.rounds,
            time_s: log.time_s,
            freed_entities: ck.freed_entities,
        });
    }
    world.insert_resource(PendingDamage {
        ruptured: l
            .pending_ruptured
            .iter()
            .map(|&r| resolve(r))
            .collect::<Result<_, _>>()?,
        committed: l
            .pending_committed
            .iter()
            .map(|&r| resolve(r))
            .collect::<Result<_, _>>()?,
    });
    world.insert_resource(l.damage_changed);
    l.solve.clone().restore(world);
    world.insert_resource(l.relaxations);
    world.insert_resource(l.ruptures);
    world.insert_resource(l.path);
    world.insert_resource(TangentMode(l.tangent_mode));
    l.system.restore(&mut world.resource_mut::<GlobalSystem>());
    Ok(())
}
