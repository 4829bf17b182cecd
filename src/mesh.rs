//! Structured quadrilateral meshes for in-plane (membrane) models.
//!
//! Two generators are provided:
//!
//! * [`strip`]: a rectangular strip `[0, length] × [0, width]` with `nx × ny`
//!   uniform elements;
//! * [`dnt_quarter`]: the quarter model of a double-notched tension (DNT)
//!   specimen, refined along the notch band and the split path and graded
//!   towards the far boundaries.
//!
//! All lengths are in mm, angles in degrees. Nodes are 2-D points; every quad
//! lists its 4 node indices counter-clockwise (positive area) and is convex,
//! so the bilinear Jacobian is positive at all four corners.
//!
//! Numbering is row-major: node `(i, j)` has index `j·(nx+1) + i`, element
//! `(i, j)` has index `j·nx + i` and nodes
//! `[n(i,j), n(i+1,j), n(i+1,j+1), n(i,j+1)]`.

use std::collections::HashMap;
use std::fmt;

/// Largest number of elements a generator will produce.
pub const MAX_ELEMENTS: usize = 5_000_000;

/// Parameters of the DNT quarter mesh (mm, degrees).
///
/// The full specimen has width `width` (along y), length `length` between
/// the loaded ends (along x) and two V-notches of depth `notch_depth` at
/// mid-length. The quarter model covers `x ∈ [0, length/2]`,
/// `y ∈ [0, width/2]`, minus the notch.
#[derive(Clone, Debug, PartialEq)]
pub struct DntMeshParams {
    /// Full specimen width W (mm), across the load (y).
    pub width: f64,
    /// Full specimen length L between the loaded ends (mm), along the load (x).
    pub length: f64,
    /// Notch depth a from each edge (mm); must be in (0, W/2).
    pub notch_depth: f64,
    /// Included notch angle θ (degrees); must be in (0, 180).
    pub notch_angle_deg: f64,
    /// Uniform element size le in the refined zones (mm).
    pub element_size: f64,
    /// Length of the uniformly refined zone along x, from x = 0 (mm);
    /// must be in [element_size, L/2].
    pub refine_length: f64,
    /// Depth of the uniformly refined band below the notch tip (mm); the
    /// band is clipped at y = 0.
    pub refine_below: f64,
    /// Geometric growth ratio of the graded zones (≥ 1, e.g. 1.15).
    pub growth: f64,
    /// Largest element size in the graded zones (mm); must be ≥ element_size.
    pub max_size: f64,
    /// Length over which the mesh columns blend from the flank to vertical
    /// (mm). `None` selects 2.5·a·tan(θ/2). Must exceed a·tan(θ/2) and be
    /// ≤ refine_length.
    pub blend_length: Option<f64>,
}

impl DntMeshParams {
    /// The baseline specimen: W = 20, L = 100, a = 5, θ = 60°, le = 0.2,
    /// refine_length = 20, refine_below = 2, growth = 1.15, max_size = 1.0,
    /// default blend length.
    pub fn baseline() -> Self {
        DntMeshParams {
            width: 20.0,
            length: 100.0,
            notch_depth: 5.0,
            notch_angle_deg: 60.0,
            element_size: 0.2,
            refine_length: 20.0,
            refine_below: 2.0,
            growth: 1.15,
            max_size: 1.0,
            blend_length: None,
        }
    }
}

/// A 2-D quadrilateral mesh with the node sets a solver needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    /// Node coordinates `[x, y]` (mm).
    pub nodes: Vec<[f64; 2]>,
    /// Element connectivity, 4 node indices counter-clockwise.
    pub quads: Vec<[usize; 4]>,
    /// Boundary node sets.
    pub sets: NodeSets,
    /// Number of elements along x.
    pub nx: usize,
    /// Number of elements along y.
    pub ny: usize,
}

/// Node sets (each sorted ascending, no duplicates).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NodeSets {
    /// Nodes on x = 0. For the DNT model only the symmetry part
    /// y ≤ y_tip (notch tip included).
    pub x_min: Vec<usize>,
    /// Nodes on the loaded end x = L/2 (strip: x = length).
    pub x_max: Vec<usize>,
    /// Nodes on y = 0.
    pub y_min: Vec<usize>,
    /// Nodes on the top edge: y = W/2 for the DNT model (right of the
    /// flank; the corner node at the top of the flank is included and is
    /// shared with `notch_flank`), y = width for the strip.
    pub y_max: Vec<usize>,
    /// DNT only: nodes on the notch flank, tip included; empty for strips.
    pub notch_flank: Vec<usize>,
    /// DNT only: the notch-tip node at (0, W/2 − a); `None` for strips.
    pub notch_tip: Option<usize>,
}

/// Errors from the mesh generators.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshError {
    /// A parameter is out of its allowed range.
    InvalidParameter {
        /// Name of the parameter (as in [`DntMeshParams`] or the function
        /// argument).
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Human-readable allowed range.
        allowed: String,
    },
    /// The mesh would have more than `limit` elements.
    TooManyElements {
        /// Number of elements requested (or a lower bound on it).
        elements: usize,
        /// The limit, [`MAX_ELEMENTS`].
        limit: usize,
    },
}

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshError::InvalidParameter { name, value, allowed } => {
                write!(f, "invalid mesh parameter `{name}` = {value}: allowed range {allowed}")
            }
            MeshError::TooManyElements { elements, limit } => write!(
                f,
                "mesh would have {elements} elements or more, more than the limit of {limit}"
            ),
        }
    }
}

impl std::error::Error for MeshError {}

fn invalid(name: &'static str, value: f64, allowed: impl Into<String>) -> MeshError {
    MeshError::InvalidParameter {
        name,
        value,
        allowed: allowed.into(),
    }
}

fn too_many(elements: usize) -> MeshError {
    MeshError::TooManyElements {
        elements,
        limit: MAX_ELEMENTS,
    }
}

fn check_positive(name: &'static str, v: f64) -> Result<(), MeshError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(name, v, "(0, ∞), finite"))
    }
}

// ---------------------------------------------------------------------------
// 1-D grid construction
// ---------------------------------------------------------------------------

/// Number of uniform elements on a segment of length `len`: `len/le`
/// rounded, but at least 1 and enough that no element exceeds `max`.
fn uniform_count(len: f64, le: f64, max: f64) -> Result<usize, MeshError> {
    let n = (len / le).round().max((len / max * (1.0 - 1e-12)).ceil()).max(1.0);
    if n > MAX_ELEMENTS as f64 {
        // Saturating conversion (n may be +inf for absurdly small le).
        return Err(too_many(n.min(usize::MAX as f64) as usize));
    }
    Ok(n as usize)
}

/// Appends the points of `(a, b]` for `n` uniform elements, the last point
/// exactly `b`.
fn push_uniform(out: &mut Vec<f64>, a: f64, b: f64, n: usize) {
    for k in 1..n {
        out.push(a + (b - a) * (k as f64) / (n as f64));
    }
    out.push(b);
}

/// Sizes of a graded segment of length `len`, first element adjacent to an
/// element of size `start`, successive sizes `min(start·r^k, max)` with the
/// ratio `r ∈ [1/growth, growth]` and the count chosen so that the sizes sum
/// to `len` exactly (up to a final rescale of order 1e-12). Returns `None` if
/// no such ratio exists (segments shorter than about two elements, or
/// `growth` = 1); the caller then merges the segment into the adjacent
/// uniform zone.
fn graded_sizes(len: f64, start: f64, growth: f64, max: f64) -> Result<Option<Vec<f64>>, MeshError> {
    let sum_for = |r: f64, n: usize| -> f64 {
        let mut s = start;
        let mut t = 0.0;
        for _ in 0..n {
            s = (s * r).min(max);
            t += s;
        }
        t
    };
    // Smallest count reaching `len` at the largest allowed ratio.
    let target = len * (1.0 - 1e-12);
    let mut n = 0usize;
    let mut s = start;
    let mut total = 0.0;
    while total < target {
        s = (s * growth).min(max);
        total += s;
        n += 1;
        if n > MAX_ELEMENTS {
            return Err(too_many(n));
        }
    }
    let r_lo = 1.0 / growth;
    if !(growth > 1.0 && sum_for(r_lo, n) <= len) {
        return Ok(None);
    }
    let sizes: Vec<f64> = {
        // S(r, n) is non-decreasing in r: bisect for S(r, n) = len.
        let (mut lo, mut hi) = (r_lo, growth);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if sum_for(mid, n) < len {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-15 * hi {
                break;
            }
        }
        let r = 0.5 * (lo + hi);
        let mut v = Vec::with_capacity(n);
        let mut s = start;
        for _ in 0..n {
            s = (s * r).min(max);
            v.push(s);
        }
        v
    };
    let total: f64 = sizes.iter().sum();
    Ok(Some(sizes.into_iter().map(|s| s * len / total).collect()))
}

/// The unmapped tensor-product grid of the DNT quarter model.
#[derive(Clone, Debug)]
struct DntGrid {
    /// x-lines, ascending from 0 to L/2.
    xs: Vec<f64>,
    /// y-rows, ascending from 0 to W/2.
    ys: Vec<f64>,
    /// Row index of the notch tip (ys[j_tip] == y_tip exactly).
    j_tip: usize,
    /// W/2 − a.
    y_tip: f64,
    /// tan(θ/2).
    tan_half: f64,
    /// Effective blend length.
    blend: f64,
}

fn validate_dnt(p: &DntMeshParams) -> Result<f64, MeshError> {
    check_positive("width", p.width)?;
    check_positive("length", p.length)?;
    check_positive("notch_depth", p.notch_depth)?;
    check_positive("element_size", p.element_size)?;
    check_positive("refine_length", p.refine_length)?;
    check_positive("refine_below", p.refine_below)?;
    check_positive("max_size", p.max_size)?;
    let half_w = 0.5 * p.width;
    let half_l = 0.5 * p.length;
    if !(p.notch_angle_deg.is_finite() && p.notch_angle_deg > 0.0 && p.notch_angle_deg < 180.0) {
        return Err(invalid("notch_angle_deg", p.notch_angle_deg, "(0, 180) degrees"));
    }
    if p.notch_depth >= half_w {
        return Err(invalid(
            "notch_depth",
            p.notch_depth,
            format!("(0, {half_w}) mm, i.e. less than width/2 (width = {})", p.width),
        ));
    }
    if !(p.growth.is_finite() && p.growth >= 1.0) {
        return Err(invalid("growth", p.growth, "[1, ∞), finite"));
    }
    if p.refine_length > half_l {
        return Err(invalid(
            "refine_length",
            p.refine_length,
            format!("(0, {half_l}] mm, i.e. at most length/2"),
        ));
    }
    let zone = p.notch_depth.min(p.refine_length).min(p.refine_below);
    if p.element_size > zone {
        return Err(invalid(
            "element_size",
            p.element_size,
            format!("(0, {zone}] mm, i.e. at most min(notch_depth, refine_length, refine_below)"),
        ));
    }
    if p.max_size < p.element_size {
        return Err(invalid(
            "max_size",
            p.max_size,
            format!("[{}, ∞) mm, i.e. at least element_size", p.element_size),
        ));
    }
    let tan_half = (0.5 * p.notch_angle_deg).to_radians().tan();
    let flank_x = p.notch_depth * tan_half;
    let blend = p.blend_length.unwrap_or(2.5 * flank_x);
    if !(blend.is_finite() && blend > flank_x && blend <= p.refine_length) {
        let what = if p.blend_length.is_some() {
            ""
        } else {
            " (default 2.5·notch_depth·tan(θ/2); raise refine_length or set blend_length)"
        };
        return Err(invalid(
            "blend_length",
            blend,
            format!(
                "({flank_x}, {}] mm, i.e. above notch_depth·tan(θ/2) and at most refine_length{what}",
                p.refine_length
            ),
        ));
    }
    Ok(blend)
}

fn dnt_grid(p: &DntMeshParams) -> Result<DntGrid, MeshError> {
    let blend = validate_dnt(p)?;
    let le = p.element_size;
    let g = p.growth;
    let max = p.max_size;
    let half_w = 0.5 * p.width;
    let half_l = 0.5 * p.length;
    let y_tip = half_w - p.notch_depth;
    let tan_half = (0.5 * p.notch_angle_deg).to_radians().tan();

    // ---- x-lines: uniform on [0, refine_length], graded to L/2.
    let mut x_uni_end = p.refine_length;
    if half_l - x_uni_end < 0.5 * le {
        x_uni_end = half_l;
    }
    let mut nxu = uniform_count(x_uni_end, le, max)?;
    let mut y0 = y_tip - p.refine_below;
    if y0 < 0.5 * le {
        y0 = 0.0;
    }
    let mut nyb = uniform_count(y_tip - y0, le, max)?;
    let nya = uniform_count(half_w - y_tip, le, max)?;
    // The uniform zones alone give a lower bound on the element count:
    // fail fast before building the graded zones.
    let uniform_elems = (nxu as u128) * ((nyb + nya) as u128);
    if uniform_elems > MAX_ELEMENTS as u128 {
        return Err(too_many(uniform_elems.min(usize::MAX as u128) as usize));
    }
    let x_graded = if x_uni_end < half_l {
        graded_sizes(half_l - x_uni_end, x_uni_end / nxu as f64, g, max)?
    } else {
        None
    };
    if x_graded.is_none() && x_uni_end < half_l {
        // Grading impossible (too short, or growth = 1): uniform to L/2.
        x_uni_end = half_l;
        nxu = uniform_count(x_uni_end, le, max)?;
    }
    let mut xs = Vec::with_capacity(nxu + x_graded.as_ref().map_or(0, Vec::len) + 1);
    xs.push(0.0);
    push_uniform(&mut xs, 0.0, x_uni_end, nxu);
    if let Some(sizes) = x_graded {
        let mut x = x_uni_end;
        for s in &sizes {
            x += s;
            xs.push(x);
        }
        *xs.last_mut().expect("non-empty") = half_l;
    }

    // ---- y-rows: graded on [0, y0], uniform on [y0, y_tip] and [y_tip, W/2].
    let y_graded = if y0 > 0.0 {
        graded_sizes(y0, (y_tip - y0) / nyb as f64, g, max)?
    } else {
        None
    };
    if y_graded.is_none() && y0 > 0.0 {
        // Grading impossible (too short, or growth = 1): uniform down to 0.
        y0 = 0.0;
        nyb = uniform_count(y_tip, le, max)?;
    }
    let mut ys = Vec::with_capacity(nyb + nya + y_graded.as_ref().map_or(0, Vec::len) + 1);
    ys.push(0.0);
    if let Some(sizes) = y_graded {
        // sizes[0] is adjacent to y0; rows ascend from 0.
        let mut y = 0.0;
        for s in sizes.iter().rev() {
            y += s;
            ys.push(y);
        }
        *ys.last_mut().expect("non-empty") = y0;
    }
    push_uniform(&mut ys, y0, y_tip, nyb);
    let j_tip = ys.len() - 1;
    push_uniform(&mut ys, y_tip, half_w, nya);

    let nx = xs.len() - 1;
    let ny = ys.len() - 1;
    match nx.checked_mul(ny) {
        Some(ne) if ne <= MAX_ELEMENTS => {}
        Some(ne) => return Err(too_many(ne)),
        None => return Err(too_many(usize::MAX)),
    }
    Ok(DntGrid {
        xs,
        ys,
        j_tip,
        y_tip,
        tan_half,
        blend,
    })
}

/// Builds nodes and quads of a tensor-product grid, node (i, j) placed at
/// `map(i, j)`.
fn grid_mesh(nx: usize, ny: usize, map: impl Fn(usize, usize) -> [f64; 2]) -> (Vec<[f64; 2]>, Vec<[usize; 4]>) {
    let mut nodes = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            nodes.push(map(i, j));
        }
    }
    let n = |i: usize, j: usize| j * (nx + 1) + i;
    let mut quads = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            quads.push([n(i, j), n(i + 1, j), n(i + 1, j + 1), n(i, j + 1)]);
        }
    }
    (nodes, quads)
}

/// A rectangular strip `[0, length] × [0, width]` with `nx × ny` uniform
/// elements.
///
/// Node sets: `x_min` (x = 0), `x_max` (x = length), `y_min` (y = 0),
/// `y_max` (y = width); `notch_flank` is empty and `notch_tip` is `None`.
///
/// # Errors
/// [`MeshError::InvalidParameter`] for non-positive or non-finite
/// `length`/`width` or a zero count; [`MeshError::TooManyElements`] if
/// `nx·ny` exceeds [`MAX_ELEMENTS`].
pub fn strip(length: f64, width: f64, nx: usize, ny: usize) -> Result<Mesh, MeshError> {
    check_positive("length", length)?;
    check_positive("width", width)?;
    let range = format!("[1, {MAX_ELEMENTS}]");
    if nx == 0 {
        return Err(invalid("nx", nx as f64, range));
    }
    if ny == 0 {
        return Err(invalid("ny", ny as f64, range));
    }
    match nx.checked_mul(ny) {
        Some(ne) if ne <= MAX_ELEMENTS => {}
        Some(ne) => return Err(too_many(ne)),
        None => return Err(too_many(usize::MAX)),
    }
    let coord = |k: usize, n: usize, ext: f64| {
        if k == n {
            ext
        } else {
            ext * k as f64 / n as f64
        }
    };
    let (nodes, quads) = grid_mesh(nx, ny, |i, j| [coord(i, nx, length), coord(j, ny, width)]);
    let n = |i: usize, j: usize| j * (nx + 1) + i;
    let sets = NodeSets {
        x_min: (0..=ny).map(|j| n(0, j)).collect(),
        x_max: (0..=ny).map(|j| n(nx, j)).collect(),
        y_min: (0..=nx).map(|i| n(i, 0)).collect(),
        y_max: (0..=nx).map(|i| n(i, ny)).collect(),
        notch_flank: Vec::new(),
        notch_tip: None,
    };
    Ok(Mesh {
        nodes,
        quads,
        sets,
        nx,
        ny,
    })
}

/// The DNT quarter-model mesh: `x ∈ [0, L/2]`, `y ∈ [0, W/2]` minus the
/// notch, whose tip is the node at `(0, W/2 − a)` and whose flank runs
/// straight to `(a·tan(θ/2), W/2)`.
///
/// The grid is uniform (size `element_size`, stretched slightly so that
/// zones end exactly on their bounds) on `x ∈ [0, refine_length]` and
/// `y ∈ [y_tip − refine_below, W/2]`, and geometrically graded (ratio at most
/// `growth`, sizes at most `max_size`) outside. The notch-tip row is a grid
/// row. Node (i, j) is mapped to `(x_i + x_left(y_j)·max(0, 1 − x_i/blend),
/// y_j)` so the first column follows the flank and columns are vertical for
/// `x ≥ blend`.
///
/// # Errors
/// [`MeshError::InvalidParameter`] for non-positive or non-finite sizes, a
/// notch at least as deep as W/2, an angle outside (0°, 180°), `growth < 1`,
/// `element_size` larger than `notch_depth`, `refine_length` or
/// `refine_below`, `max_size < element_size`, `refine_length > L/2` or a
/// blend length outside `(a·tan(θ/2), refine_length]`;
/// [`MeshError::TooManyElements`] above [`MAX_ELEMENTS`] elements.
pub fn dnt_quarter(p: &DntMeshParams) -> Result<Mesh, MeshError> {
    let grid = dnt_grid(p)?;
    let nx = grid.xs.len() - 1;
    let ny = grid.ys.len() - 1;
    let x_left = |y: f64| {
        if y > grid.y_tip {
            (y - grid.y_tip) * grid.tan_half
        } else {
            0.0
        }
    };
    let (nodes, quads) = grid_mesh(nx, ny, |i, j| {
        let x = grid.xs[i];
        let y = grid.ys[j];
        let w = (1.0 - x / grid.blend).max(0.0);
        [x + x_left(y) * w, y]
    });
    let n = |i: usize, j: usize| j * (nx + 1) + i;
    let sets = NodeSets {
        x_min: (0..=grid.j_tip).map(|j| n(0, j)).collect(),
        x_max: (0..=ny).map(|j| n(nx, j)).collect(),
        y_min: (0..=nx).map(|i| n(i, 0)).collect(),
        y_max: (0..=nx).map(|i| n(i, ny)).collect(),
        notch_flank: (grid.j_tip..=ny).map(|j| n(0, j)).collect(),
        notch_tip: Some(n(0, grid.j_tip)),
    };
    Ok(Mesh {
        nodes,
        quads,
        sets,
        nx,
        ny,
    })
}

impl Mesh {
    fn corners(&self, e: usize) -> [[f64; 2]; 4] {
        let q = self.quads[e];
        [self.nodes[q[0]], self.nodes[q[1]], self.nodes[q[2]], self.nodes[q[3]]]
    }

    /// Removes the quads with `keep[q] == false` (nodes stay; a removed quad's nodes must still
    /// belong to a kept quad, or their dofs are left without stiffness). Quad indices shift down.
    pub fn retain_quads(&mut self, keep: &[bool]) {
        let mut k = keep.iter();
        self.quads.retain(|_| *k.next().unwrap_or(&true));
    }

    /// Signed area of element `e` (shoelace formula; positive for
    /// counter-clockwise nodes).
    pub fn quad_area(&self, e: usize) -> f64 {
        let p = self.corners(e);
        let mut a = 0.0;
        for k in 0..4 {
            let (u, v) = (p[k], p[(k + 1) % 4]);
            a += u[0] * v[1] - v[0] * u[1];
        }
        0.5 * a
    }

    /// Sum of all element areas.
    pub fn total_area(&self) -> f64 {
        (0..self.quads.len()).map(|e| self.quad_area(e)).sum()
    }

    /// Area centroid of element `e` (vertex average if the area vanishes).
    pub fn centroid(&self, e: usize) -> [f64; 2] {
        let p = self.corners(e);
        // Relative to the first corner for accuracy.
        let o = p[0];
        let mut a = 0.0;
        let mut cx = 0.0;
        let mut cy = 0.0;
        for k in 0..4 {
            let u = [p[k][0] - o[0], p[k][1] - o[1]];
            let v = [p[(k + 1) % 4][0] - o[0], p[(k + 1) % 4][1] - o[1]];
            let c = u[0] * v[1] - v[0] * u[1];
            a += c;
            cx += (u[0] + v[0]) * c;
            cy += (u[1] + v[1]) * c;
        }
        let scale = p
            .iter()
            .map(|q| (q[0] - o[0]).abs() + (q[1] - o[1]).abs())
            .fold(0.0, f64::max);
        if a.abs() <= 1e-14 * scale * scale {
            let sx: f64 = p.iter().map(|q| q[0]).sum();
            let sy: f64 = p.iter().map(|q| q[1]).sum();
            return [0.25 * sx, 0.25 * sy];
        }
        [o[0] + cx / (3.0 * a), o[1] + cy / (3.0 * a)]
    }

    /// Index of the node nearest to a point (ties: lowest index).
    ///
    /// # Panics
    /// If the mesh has no nodes.
    pub fn nearest_node(&self, p: [f64; 2]) -> usize {
        assert!(!self.nodes.is_empty(), "nearest_node on a mesh without nodes");
        let mut best = 0;
        let mut best_d = f64::INFINITY;
        for (k, q) in self.nodes.iter().enumerate() {
            let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
            if d < best_d {
                best_d = d;
                best = k;
            }
        }
        best
    }

    /// For each element, the element indices that share at least one node
    /// with it (sorted, excluding itself). Built in O(n) via a node-to-element
    /// table.
    pub fn node_neighbours(&self) -> Vec<Vec<usize>> {
        let nn = self.nodes.len();
        let mut start = vec![0usize; nn + 1];
        for q in &self.quads {
            for &n in q {
                start[n + 1] += 1;
            }
        }
        for k in 0..nn {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut elems = vec![0usize; start[nn]];
        for (e, q) in self.quads.iter().enumerate() {
            for &n in q {
                elems[fill[n]] = e;
                fill[n] += 1;
            }
        }
        self.quads
            .iter()
            .enumerate()
            .map(|(e, q)| {
                let mut v = Vec::with_capacity(8);
                for &n in q {
                    v.extend(elems[start[n]..start[n + 1]].iter().copied().filter(|&f| f != e));
                }
                v.sort_unstable();
                v.dedup();
                v
            })
            .collect()
    }

    /// For each element and each of its 4 edges (edge k joins nodes k and
    /// k+1), the element on the other side, if any.
    pub fn edge_neighbours(&self) -> Vec<[Option<usize>; 4]> {
        let mut out = vec![[None; 4]; self.quads.len()];
        let mut open: HashMap<(usize, usize), (usize, usize)> = HashMap::with_capacity(2 * self.quads.len() + 8);
        for (e, q) in self.quads.iter().enumerate() {
            for k in 0..4 {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                let key = (a.min(b), a.max(b));
                if let Some((f, l)) = open.remove(&key) {
                    out[e][k] = Some(f);
                    out[f][l] = Some(e);
                } else {
                    open.insert(key, (e, k));
                }
            }
        }
        out
    }

    /// Largest and smallest element edge lengths, `(max, min)`, over the
    /// elements whose centroid lies in the box `[x0, x1] × [y0, y1]`
    /// (inclusive). Returns `(0.0, 0.0)` if no centroid lies in the box.
    pub fn size_range_in(&self, x0: f64, x1: f64, y0: f64, y1: f64) -> (f64, f64) {
        let mut hi = f64::NEG_INFINITY;
        let mut lo = f64::INFINITY;
        for e in 0..self.quads.len() {
            let c = self.centroid(e);
            if c[0] < x0 || c[0] > x1 || c[1] < y0 || c[1] > y1 {
                continue;
            }
            let p = self.corners(e);
            for k in 0..4 {
                let (u, v) = (p[k], p[(k + 1) % 4]);
                let l = (v[0] - u[0]).hypot(v[1] - u[1]);
                hi = hi.max(l);
                lo = lo.min(l);
            }
        }
        if hi < lo {
            (0.0, 0.0)
        } else {
            (hi, lo)
        }
    }
}

/// Tests.
///
/// * `strip_area_and_sets`: strip area = L·W to 1e-9 relative; node sets on
///   the exact boundary coordinates; counts.
/// * `dnt_area_matches_analytic`: DNT area = W/2·L/2 − ½·a·(a·tan(θ/2)) to
///   1e-9 relative, for the baseline, le = 0.1 and several other geometries.
/// * `all_quads_convex`: cross product of the two edges at every corner > 0
///   (positive Jacobian, convex) for strips and DNT meshes.
/// * `notch_tip_exact`: the tip node is at (0, W/2 − a), compared with `==`.
/// * `flank_nodes_on_flank`: flank nodes satisfy x = (y − y_tip)·tan(θ/2) to
///   1e-12·W; they run from the tip to the top corner.
/// * `uniform_in_refined_zone`: unmapped x/y sizes in the refined zones equal
///   each other to 1e-6 relative and le to within the rounding stretch
///   (0.5/n); for the baseline (le = 0.2 and 0.1) they are le to 1e-6
///   relative, and mapped edge lengths with centroid in
///   [blend + le, refine_length] × [y_tip − refine_below, W/2] are le to
///   1e-6 relative; inside the blend region widths stay ≥ 0.6·le and slanted
///   edges ≤ le/cos(θ/2) (to 1e-9 relative).
/// * `grading_bounded`: successive unmapped sizes never jump by more than
///   `growth`·(1 + 1e-9) (where two uniform zones meet at y_tip, by more than
///   their rounding stretch 1 + 0.5·le/a) and never exceed
///   `max_size`·(1 + 1e-9); the grid is strictly increasing, ends exactly on
///   0, L/2, W/2 and has y_tip as a row (exact compares).
/// * `graded_sizes_land_exactly`: graded segments sum to their length to
///   1e-12 relative and are infeasible only for short segments or growth 1.
/// * `nearest_node_ties_lowest`: exact indices, ties going to the lowest.
/// * `dnt_node_sets`: x_min at x = 0 and y ≤ y_tip; x_max at x = L/2; y_min at
///   y = 0; y_max at y = W/2; sets sorted without duplicates (exact compares).
/// * `edge_neighbours_symmetric`: if e sees f across an edge, f sees e across
///   the same (reversed) edge; boundary edge count matches the perimeter.
/// * `node_neighbours_small_strip`: exact lists on a 3 × 2 strip, and
///   consistency with a brute-force search on a DNT mesh.
/// * `errors_*`: notch deeper than W/2 (message names `notch_depth`, its
///   value and (0, 10)), negative size, and the other validation rules.
/// * `baseline_counts_and_speed`: prints counts for le = 0.2 and 0.1 and
///   asserts each build takes < 1 s.
#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    fn analytic_area(p: &DntMeshParams) -> f64 {
        let t = (0.5 * p.notch_angle_deg).to_radians().tan();
        0.5 * p.width * 0.5 * p.length - 0.5 * p.notch_depth * (p.notch_depth * t)
    }

    fn variants() -> Vec<DntMeshParams> {
        let b = DntMeshParams::baseline();
        vec![
            b.clone(),
            DntMeshParams {
                element_size: 0.1,
                ..b.clone()
            },
            DntMeshParams {
                notch_angle_deg: 90.0,
                notch_depth: 3.0,
                element_size: 0.17,
                refine_below: 2.3,
                growth: 1.2,
                ..b.clone()
            },
            DntMeshParams {
                notch_angle_deg: 30.0,
                notch_depth: 9.0,
                refine_below: 5.0, // clipped at y = 0
                blend_length: Some(10.0),
                ..b.clone()
            },
            DntMeshParams {
                width: 25.4,
                length: 60.0,
                notch_depth: 4.3,
                element_size: 0.23,
                refine_length: 30.0, // whole half-length uniform
                refine_below: 1.1,
                growth: 1.05,
                max_size: 0.5,
                ..b.clone()
            },
            DntMeshParams {
                growth: 1.0,
                max_size: 0.2,
                ..b.clone()
            },
            // Graded zone below the band only 1.25·le long: merged into the
            // uniform band.
            DntMeshParams {
                refine_below: 4.75,
                refine_length: 49.75,
                ..b.clone()
            },
        ]
    }

    fn assert_convex(m: &Mesh) {
        for (e, q) in m.quads.iter().enumerate() {
            for k in 0..4 {
                let p = m.nodes[q[k]];
                let a = m.nodes[q[(k + 1) % 4]];
                let b = m.nodes[q[(k + 3) % 4]];
                let c = (a[0] - p[0]) * (b[1] - p[1]) - (a[1] - p[1]) * (b[0] - p[0]);
                assert!(c > 0.0, "element {e} corner {k}: jacobian {c}");
            }
        }
    }

    fn assert_sorted_unique(v: &[usize]) {
        assert!(v.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn strip_area_and_sets() {
        let m = strip(7.5, 2.5, 6, 4).unwrap();
        assert_eq!(m.nodes.len(), 35);
        assert_eq!(m.quads.len(), 24);
        assert!(rel(m.total_area(), 7.5 * 2.5) < 1e-9);
        assert_convex(&m);
        for &n in &m.sets.x_min {
            assert_eq!(m.nodes[n][0], 0.0);
        }
        for &n in &m.sets.x_max {
            assert_eq!(m.nodes[n][0], 7.5);
        }
        for &n in &m.sets.y_min {
            assert_eq!(m.nodes[n][1], 0.0);
        }
        for &n in &m.sets.y_max {
            assert_eq!(m.nodes[n][1], 2.5);
        }
        assert_eq!(m.sets.x_min.len(), 5);
        assert_eq!(m.sets.y_max.len(), 7);
        assert!(m.sets.notch_flank.is_empty());
        assert_eq!(m.sets.notch_tip, None);
        assert!(rel(m.quad_area(0), 1.25 * 0.625) < 1e-12);
        let c = m.centroid(0);
        assert!((c[0] - 0.625).abs() < 1e-12 && (c[1] - 0.3125).abs() < 1e-12);
        let (hi, lo) = m.size_range_in(0.0, 7.5, 0.0, 2.5);
        assert!(rel(hi, 1.25) < 1e-12 && rel(lo, 0.625) < 1e-12);
        assert_eq!(m.size_range_in(100.0, 101.0, 0.0, 1.0), (0.0, 0.0));
    }

    #[test]
    fn nearest_node_ties_lowest() {
        let m = strip(2.0, 1.0, 2, 1).unwrap();
        // (0.5, 0.5) is equidistant from nodes 0, 1, 3, 4.
        assert_eq!(m.nearest_node([0.5, 0.5]), 0);
        assert_eq!(m.nearest_node([1.9, 0.9]), 5);
        assert_eq!(m.nearest_node([1.0, 0.1]), 1);
    }

    #[test]
    fn dnt_area_matches_analytic() {
        for p in variants() {
            let m = dnt_quarter(&p).unwrap();
            let a = analytic_area(&p);
            assert!(rel(m.total_area(), a) < 1e-9, "{p:?}: {} vs {a}", m.total_area());
            assert_eq!(m.nodes.len(), (m.nx + 1) * (m.ny + 1));
            assert_eq!(m.quads.len(), m.nx * m.ny);
        }
    }

    #[test]
    fn all_quads_convex() {
        for p in variants() {
            assert_convex(&dnt_quarter(&p).unwrap());
        }
        assert_convex(&strip(1.0, 3.0, 1, 7).unwrap());
    }

    #[test]
    fn notch_tip_exact() {
        for p in variants() {
            let m = dnt_quarter(&p).unwrap();
            let tip = m.sets.notch_tip.unwrap();
            assert_eq!(m.nodes[tip], [0.0, 0.5 * p.width - p.notch_depth]);
            assert_eq!(m.nearest_node([0.0, 0.5 * p.width - p.notch_depth]), tip);
        }
    }

    #[test]
    fn flank_nodes_on_flank() {
        for p in variants() {
            let m = dnt_quarter(&p).unwrap();
            let y_tip = 0.5 * p.width - p.notch_depth;
            let t = (0.5 * p.notch_angle_deg).to_radians().tan();
            let fl = &m.sets.notch_flank;
            assert_sorted_unique(fl);
            assert_eq!(fl[0], m.sets.notch_tip.unwrap());
            for &n in fl {
                let [x, y] = m.nodes[n];
                assert!(y >= y_tip);
                assert!((x - (y - y_tip) * t).abs() < 1e-12 * p.width, "{x} {y}");
            }
            let top = m.nodes[*fl.last().unwrap()];
            assert_eq!(top[1], 0.5 * p.width);
            assert!((top[0] - p.notch_depth * t).abs() < 1e-12 * p.width);
        }
    }

    #[test]
    fn uniform_in_refined_zone() {
        for p in variants() {
            let g = dnt_grid(&p).unwrap();
            let y0 = (g.y_tip - p.refine_below).max(0.0);
            let sizes_in = |v: &[f64], a: f64, b: f64| -> Vec<f64> {
                v.windows(2)
                    .filter(|w| w[0] >= a - 1e-12 && w[1] <= b + 1e-12)
                    .map(|w| w[1] - w[0])
                    .collect()
            };
            let xs = sizes_in(&g.xs, 0.0, p.refine_length);
            let above = sizes_in(&g.ys, g.y_tip, 0.5 * p.width);
            let below = sizes_in(&g.ys, y0 + 0.5 * p.element_size, g.y_tip);
            for set in [&xs, &above, &below] {
                assert!(!set.is_empty());
                for &s in set.iter() {
                    assert!(rel(s, set[0]) < 1e-6, "{s} vs {}", set[0]);
                    // Stretch from rounding is at most half an element.
                    assert!(rel(s, p.element_size) <= 0.5 / set.len() as f64 + 1e-9);
                }
            }
        }
        // Baseline: exactly le, before and after mapping (away from blend).
        for le in [0.2, 0.1] {
            let p = DntMeshParams {
                element_size: le,
                ..DntMeshParams::baseline()
            };
            let g = dnt_grid(&p).unwrap();
            for w in g.xs.windows(2).filter(|w| w[1] <= 20.0 + 1e-12) {
                assert!(rel(w[1] - w[0], le) < 1e-6);
            }
            for w in g.ys.windows(2).filter(|w| w[0] >= 3.0 - 1e-12) {
                assert!(rel(w[1] - w[0], le) < 1e-6);
            }
            let m = dnt_quarter(&p).unwrap();
            let (hi, lo) = m.size_range_in(g.blend + le, 20.0, 3.0, 10.0);
            assert!(rel(hi, le) < 1e-6 && rel(lo, le) < 1e-6, "{hi} {lo}");
            // Near the flank (default blend = 2.5·a·tan(θ/2)) widths shrink to
            // at most (1 − 1/2.5) = 0.6·le and slanted edges grow to at most
            // le / cos(θ/2).
            let (hi, lo) = m.size_range_in(0.0, g.blend, 5.0, 10.0);
            let cos = 30f64.to_radians().cos();
            assert!(hi <= le / cos * (1.0 + 1e-9), "{hi}");
            assert!(lo >= 0.6 * le * (1.0 - 1e-9), "{lo}");
        }
    }

    #[test]
    fn grading_bounded() {
        for p in variants() {
            let g = dnt_grid(&p).unwrap();
            assert_eq!(g.xs[0], 0.0);
            assert_eq!(*g.xs.last().unwrap(), 0.5 * p.length);
            assert_eq!(g.ys[0], 0.0);
            assert_eq!(*g.ys.last().unwrap(), 0.5 * p.width);
            assert_eq!(g.ys[g.j_tip], g.y_tip);
            for v in [&g.xs, &g.ys] {
                let s: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
                assert!(s.iter().all(|&h| h > 0.0));
                for &h in &s {
                    assert!(h <= p.max_size * (1.0 + 1e-9), "{h} > max {}", p.max_size);
                }
                for w in s.windows(2) {
                    let r = (w[1] / w[0]).max(w[0] / w[1]);
                    // Uniform zones of different stretch meet at y_tip and
                    // y0: allow the rounding stretch there (growth 1 case).
                    // Two uniform zones (stretched differently by rounding)
                    // meet at y_tip: allow that stretch there.
                    let tol = 1e-9 + 0.5 * p.element_size / p.notch_depth;
                    assert!(r <= p.growth.max(1.0 + tol) * (1.0 + 1e-9), "ratio {r}");
                }
            }
        }
        // Baseline grading reaches max_size along x.
        let g = dnt_grid(&DntMeshParams::baseline()).unwrap();
        let last = g.xs[g.xs.len() - 1] - g.xs[g.xs.len() - 2];
        assert!(rel(last, 1.0) < 1e-6);
    }

    #[test]
    fn graded_sizes_land_exactly() {
        for (len, start, gr, max) in [
            (3.0, 0.2, 1.15, 1.0),
            (30.0, 0.2, 1.15, 1.0),
            (1.3, 1.0, 1.15, 1.0),
            (0.05, 0.2, 1.15, 1.0),
            (7.77, 0.1, 1.01, 0.3),
            (2.0, 0.3, 1.0, 0.3),
        ] {
            let Some(s) = graded_sizes(len, start, gr, max).unwrap() else {
                // Infeasible only for short segments or growth = 1.
                assert!(len < 2.0 * start || gr == 1.0, "{len} {start} {gr}");
                continue;
            };
            let sum: f64 = s.iter().sum();
            assert!(rel(sum, len) < 1e-12);
            assert!(s.iter().all(|&h| h > 0.0 && h <= max * (1.0 + 1e-9)));
        }
    }

    #[test]
    fn dnt_node_sets() {
        for p in variants() {
            let m = dnt_quarter(&p).unwrap();
            let y_tip = 0.5 * p.width - p.notch_depth;
            let s = &m.sets;
            for v in [&s.x_min, &s.x_max, &s.y_min, &s.y_max, &s.notch_flank] {
                assert_sorted_unique(v);
            }
            assert!(s.x_min.contains(&s.notch_tip.unwrap()));
            for &n in &s.x_min {
                assert_eq!(m.nodes[n][0], 0.0);
                assert!(m.nodes[n][1] <= y_tip);
            }
            // Every node at x = 0, y <= y_tip is in x_min.
            let all: Vec<usize> = (0..m.nodes.len())
                .filter(|&n| m.nodes[n][0] == 0.0 && m.nodes[n][1] <= y_tip)
                .collect();
            assert_eq!(all, s.x_min);
            for &n in &s.x_max {
                assert_eq!(m.nodes[n][0], 0.5 * p.length);
            }
            assert_eq!(s.x_max.len(), m.ny + 1);
            for &n in &s.y_min {
                assert_eq!(m.nodes[n][1], 0.0);
            }
            assert_eq!(s.y_min.len(), m.nx + 1);
            for &n in &s.y_max {
                assert_eq!(m.nodes[n][1], 0.5 * p.width);
            }
            assert_eq!(s.y_max.len(), m.nx + 1);
        }
    }

    #[test]
    fn edge_neighbours_symmetric() {
        let mut meshes = vec![strip(3.0, 2.0, 3, 2).unwrap()];
        meshes.push(dnt_quarter(&DntMeshParams::baseline()).unwrap());
        for m in meshes {
            let en = m.edge_neighbours();
            let mut boundary = 0;
            for (e, nb) in en.iter().enumerate() {
                for (k, side) in nb.iter().enumerate() {
                    match *side {
                        Some(f) => {
                            let l = en[f].iter().position(|&x| x == Some(e)).unwrap();
                            let (a, b) = (m.quads[e][k], m.quads[e][(k + 1) % 4]);
                            let (c, d) = (m.quads[f][l], m.quads[f][(l + 1) % 4]);
                            assert_eq!((a, b), (d, c));
                        }
                        None => boundary += 1,
                    }
                }
            }
            assert_eq!(boundary, 2 * (m.nx + m.ny));
        }
    }

    #[test]
    fn node_neighbours_small_strip() {
        // Elements of a 3 × 2 strip:  3 4 5
        //                             0 1 2
        let m = strip(3.0, 2.0, 3, 2).unwrap();
        let nb = m.node_neighbours();
        let expect: Vec<Vec<usize>> = vec![
            vec![1, 3, 4],
            vec![0, 2, 3, 4, 5],
            vec![1, 4, 5],
            vec![0, 1, 4],
            vec![0, 1, 2, 3, 5],
            vec![1, 2, 4],
        ];
        assert_eq!(nb, expect);
        // Brute force on a real mesh.
        let p = DntMeshParams {
            element_size: 0.5,
            refine_below: 1.0,
            ..DntMeshParams::baseline()
        };
        let m = dnt_quarter(&p).unwrap();
        let nb = m.node_neighbours();
        for e in (0..m.quads.len()).step_by(37) {
            let brute: Vec<usize> = (0..m.quads.len())
                .filter(|&f| f != e && m.quads[f].iter().any(|n| m.quads[e].contains(n)))
                .collect();
            assert_eq!(nb[e], brute);
        }
    }

    fn err_name(r: Result<Mesh, MeshError>) -> &'static str {
        match r {
            Err(MeshError::InvalidParameter { name, .. }) => name,
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
    }

    #[test]
    fn errors_notch_too_deep() {
        for a in [10.0, 12.0] {
            let p = DntMeshParams {
                notch_depth: a,
                ..DntMeshParams::baseline()
            };
            let e = dnt_quarter(&p).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("notch_depth"), "{msg}");
            assert!(msg.contains(&format!("{a}")), "{msg}");
            assert!(msg.contains("(0, 10)"), "{msg}");
            assert_eq!(err_name(Err(e)), "notch_depth");
        }
    }

    #[test]
    fn errors_negative_size() {
        let b = DntMeshParams::baseline();
        let e = dnt_quarter(&DntMeshParams {
            element_size: -0.2,
            ..b.clone()
        })
        .unwrap_err();
        assert!(e.to_string().contains("element_size") && e.to_string().contains("-0.2"));
        assert_eq!(
            err_name(dnt_quarter(&DntMeshParams {
                width: f64::NAN,
                ..b.clone()
            })),
            "width"
        );
        assert_eq!(err_name(strip(-1.0, 1.0, 2, 2)), "length");
        assert_eq!(err_name(strip(1.0, f64::INFINITY, 2, 2)), "width");
        assert_eq!(err_name(strip(1.0, 1.0, 0, 2)), "nx");
    }

    #[test]
    fn errors_other_rules() {
        let b = DntMeshParams::baseline();
        let case = |p: DntMeshParams| err_name(dnt_quarter(&p));
        assert_eq!(
            case(DntMeshParams {
                notch_angle_deg: 180.0,
                ..b.clone()
            }),
            "notch_angle_deg"
        );
        assert_eq!(
            case(DntMeshParams {
                notch_angle_deg: 0.0,
                ..b.clone()
            }),
            "notch_angle_deg"
        );
        assert_eq!(
            case(DntMeshParams {
                growth: 0.9,
                ..b.clone()
            }),
            "growth"
        );
        assert_eq!(
            case(DntMeshParams {
                max_size: 0.1,
                ..b.clone()
            }),
            "max_size"
        );
        assert_eq!(
            case(DntMeshParams {
                element_size: 3.0,
                ..b.clone()
            }),
            "element_size"
        );
        assert_eq!(
            case(DntMeshParams {
                refine_length: 60.0,
                ..b.clone()
            }),
            "refine_length"
        );
        assert_eq!(
            case(DntMeshParams {
                blend_length: Some(2.0),
                ..b.clone()
            }),
            "blend_length"
        );
        assert_eq!(
            case(DntMeshParams {
                blend_length: Some(25.0),
                ..b.clone()
            }),
            "blend_length"
        );
        assert_eq!(
            case(DntMeshParams {
                refine_length: 5.0,
                ..b.clone()
            }),
            "blend_length"
        );
        let e = dnt_quarter(&DntMeshParams {
            element_size: 0.001,
            refine_below: 2.0,
            ..b.clone()
        })
        .unwrap_err();
        assert!(matches!(e, MeshError::TooManyElements { .. }), "{e}");
        assert!(matches!(
            strip(1.0, 1.0, 5000, 5000),
            Err(MeshError::TooManyElements { .. })
        ));
        assert!(matches!(
            strip(1.0, 1.0, usize::MAX, 2),
            Err(MeshError::TooManyElements { .. })
        ));
    }

    #[test]
    fn baseline_counts_and_speed() {
        for le in [0.2, 0.1] {
            let p = DntMeshParams {
                element_size: le,
                ..DntMeshParams::baseline()
            };
            let t = Instant::now();
            let m = dnt_quarter(&p).unwrap();
            let dt = t.elapsed();
            println!(
                "DNT baseline le = {le}: {} elements ({} x {}), {} nodes, built in {:.3} ms",
                m.quads.len(),
                m.nx,
                m.ny,
                m.nodes.len(),
                dt.as_secs_f64() * 1e3
            );
            assert!(dt.as_secs_f64() < 1.0);
        }
    }
}
