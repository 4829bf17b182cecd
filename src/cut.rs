//! Geometry of the augmented finite element method (A-FEM), DESIGN.md §3.3.
//!
//! A 4-node bilinear quadrilateral (nodes counter-clockwise, convex; edge `k` joins nodes `k` and
//! `(k+1) % 4`) is cut by a straight crack line through a point `P` with unit direction `d` (the
//! fibre direction). With the crack normal `n = (−d_y, d_x)` the signed distance of node `a` is
//!
//! ```text
//! s_a = (x_a − P) · n,        Ω1 = { s < 0 },   Ω2 = { s > 0 },
//! ```
//!
//! so the opening `(u2 − u1) · n` is positive when the two sides separate.
//!
//! Shape functions of the bilinear map on the parent square `[−1, 1]²`:
//!
//! ```text
//! N0 = ¼(1−ξ)(1−η),  N1 = ¼(1+ξ)(1−η),  N2 = ¼(1+ξ)(1+η),  N3 = ¼(1−ξ)(1+η),
//! x(ξ, η) = Σ_a N_a(ξ, η) x_a.
//! ```
//!
//! # Snapping (no slivers)
//!
//! Let `h` be the shortest edge of the element and `τ` the snap tolerance. Every node gets a side
//! `σ_a ∈ {−1, +1}`: the forced side if one is given (a neighbouring element already put the node on
//! a side), else `sign(s_a)` with `sign(0) = +1`. The snapped distance is
//!
//! ```text
//! s'_a = σ_a · max(|s_a|, τh),
//! ```
//!
//! which is an error ([`CutError::ForcedSideConflict`]) if a forced side contradicts a node that lies
//! clearly (`|s_a| ≥ τh`) on the other side. An edge `a → b` with `σ_a ≠ σ_b` is cut at
//! `t = s'_a / (s'_a − s'_b)`. The crack segment is the chord between the two cut points; it splits
//! the convex quad into two convex polygons.
//!
//! **Bound on the sub-domains.** Every sub-domain contains a node `a` whose two neighbouring polygon
//! vertices lie on the two quad edges at `a`, each at a distance
//!
//! ```text
//! ≥ t·L ≥ τh·L / (L + 2τh) ≥ ℓ := τh / (1 + 2τ)
//! ```
//!
//! from `a` (`L ≥ h` the edge length; `|s'_a| ≥ τh` and `|s'_a| + |s'_b| ≤ L + 2τh`). By convexity the
//! sub-domain contains that triangle, so
//!
//! ```text
//! area(Ω_i) ≥ ½ ℓ² sin θ_min,      every polygon edge ≥ ℓ · min(1, √(2(1 − cos θ_min))),
//! ```
//!
//! with `θ_min` the smallest interior angle of the quad. The bound scales with `τ²h²`, and that is
//! sharp: a line at a distance `δ ≥ τh` from a corner of a square cuts off a well-shaped right
//! triangle of area `δ²`. What snapping rules out is the *thin* sub-domain (sliver strip, near-zero
//! angle, vanishing edge); strips along an edge always have a width `≥ ~τh`.
//!
//! All functions are allocation-free apart from growing the caller's buffers (and the two polygon
//! vectors owned by [`QuadCut`]; reuse them with [`cut_quad_into`]).

use std::fmt;

/// A point or vector in the plane.
type P2 = [f64; 2];

#[inline]
fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline]
fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

#[inline]
fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[inline]
fn lerp(a: P2, b: P2, t: f64) -> P2 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

#[inline]
fn norm(a: P2) -> f64 {
    a[0].hypot(a[1])
}

/// `a > b`, false if either is NaN.
#[inline]
fn gt(a: f64, b: f64) -> bool {
    a > b
}

#[inline]
fn finite2(a: P2) -> bool {
    a[0].is_finite() && a[1].is_finite()
}

/// Result of cutting a quad.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QuadCut {
    /// Side of each node: −1 (Ω1, `s < 0`) or +1 (Ω2, `s > 0`).
    pub side: [i8; 4],
    /// Snapped signed distances `s'_a = σ_a · max(|s_a|, τh)`.
    pub dist: [f64; 4],
    /// Crack segment start point on the element boundary (ordered so that `(b − a)·d ≥ 0`).
    pub a: [f64; 2],
    /// Crack segment end point on the element boundary (ordered so that `(b − a)·d ≥ 0`).
    pub b: [f64; 2],
    /// Edge index (0..4) holding `a`.
    pub edge_a: usize,
    /// Edge index (0..4) holding `b`.
    pub edge_b: usize,
    /// Sub-domain polygons Ω1 (`poly[0]`) and Ω2 (`poly[1]`), counter-clockwise: the nodes of that
    /// side plus the two cut points, in the boundary order of the quad.
    pub poly: [Vec<[f64; 2]>; 2],
    /// Their areas (`area[0] + area[1]` = quad area up to round-off).
    pub area: [f64; 2],
}

/// Why a quad could not be cut.
#[derive(Clone, Debug, PartialEq)]
pub enum CutError {
    /// After snapping, all four nodes are on one side: the line misses the element.
    Miss,
    /// A forced side contradicts a node clearly (`|s_a| ≥ τh`) on the other side.
    ForcedSideConflict {
        /// Local node index (0..4).
        node: usize,
        /// Its geometric signed distance `s_a = (x_a − P)·n`.
        distance: f64,
    },
    /// Invalid input: non-finite data, zero direction, zero-length edge, a non-convex or clockwise
    /// quad, a negative snap tolerance, a forced side of 0, a cut point falling on a node (only
    /// possible with `τ = 0`), or a cut that does not split the boundary into exactly two runs of
    /// nodes.
    Degenerate,
}

impl fmt::Display for CutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CutError::Miss => write!(f, "crack line misses the element (all nodes on one side)"),
            CutError::ForcedSideConflict { node, distance } => write!(
                f,
                "forced side of node {node} conflicts with its signed distance {distance:e}"
            ),
            CutError::Degenerate => write!(f, "degenerate element or crack line"),
        }
    }
}

impl std::error::Error for CutError {}

/// Bilinear shape functions at `(ξ, η)`:
/// `N0 = ¼(1−ξ)(1−η)`, `N1 = ¼(1+ξ)(1−η)`, `N2 = ¼(1+ξ)(1+η)`, `N3 = ¼(1−ξ)(1+η)`.
pub fn shape_functions(xi: f64, eta: f64) -> [f64; 4] {
    [
        0.25 * (1.0 - xi) * (1.0 - eta),
        0.25 * (1.0 + xi) * (1.0 - eta),
        0.25 * (1.0 + xi) * (1.0 + eta),
        0.25 * (1.0 - xi) * (1.0 + eta),
    ]
}

/// Forward bilinear map `x(ξ, η) = Σ_a N_a(ξ, η) x_a`.
pub fn map_point(xy: &[[f64; 2]; 4], xi: f64, eta: f64) -> [f64; 2] {
    let n = shape_functions(xi, eta);
    let mut x = [0.0; 2];
    for a in 0..4 {
        x[0] += n[a] * xy[a][0];
        x[1] += n[a] * xy[a][1];
    }
    x
}

/// Cut a quad by the line through `p` along `d` (see the module documentation for the snapping
/// rule). `forced[a]` fixes the side of node `a` (`> 0` → +1, `< 0` → −1); `snap` is the tolerance
/// `τ` relative to the shortest edge `h` (e.g. 0.02).
///
/// Errors: [`CutError::Miss`] if all nodes end on one side, [`CutError::ForcedSideConflict`] if a
/// forced side contradicts a node with `|s_a| ≥ τh`, [`CutError::Degenerate`] for invalid input.
pub fn cut_quad(
    xy: &[[f64; 2]; 4],
    p: [f64; 2],
    d: [f64; 2],
    forced: [Option<i8>; 4],
    snap: f64,
) -> Result<QuadCut, CutError> {
    let mut out = QuadCut::default();
    cut_quad_into(xy, p, d, forced, snap, &mut out)?;
    Ok(out)
}

/// [`cut_quad`] writing into an existing [`QuadCut`], reusing its polygon buffers (no allocation
/// once they have grown to 5 vertices). On error the contents of `out` are unspecified.
pub fn cut_quad_into(
    xy: &[[f64; 2]; 4],
    p: [f64; 2],
    d: [f64; 2],
    forced: [Option<i8>; 4],
    snap: f64,
    out: &mut QuadCut,
) -> Result<(), CutError> {
    if !xy.iter().all(|&x| finite2(x)) || !finite2(p) || !finite2(d) {
        return Err(CutError::Degenerate);
    }
    if !(snap.is_finite() && snap >= 0.0) {
        return Err(CutError::Degenerate);
    }
    let dl = norm(d);
    if !(dl.is_finite() && dl > 0.0) {
        return Err(CutError::Degenerate);
    }
    let d = [d[0] / dl, d[1] / dl];
    let n = [-d[1], d[0]];

    // Shortest edge and convexity / orientation.
    let mut h = f64::INFINITY;
    for k in 0..4 {
        let e0 = sub(xy[(k + 1) % 4], xy[k]);
        let e1 = sub(xy[(k + 2) % 4], xy[(k + 1) % 4]);
        h = h.min(norm(e0));
        if !gt(cross(e0, e1), 0.0) {
            return Err(CutError::Degenerate);
        }
    }
    if !(h.is_finite() && h > 0.0) {
        return Err(CutError::Degenerate);
    }
    let tol = snap * h;

    // Sides and snapped distances.
    let mut side = [0i8; 4];
    let mut dist = [0.0; 4];
    for a in 0..4 {
        let s = dot(sub(xy[a], p), n);
        let sigma: i8 = match forced[a] {
            None => {
                if s >= 0.0 {
                    1
                } else {
                    -1
                }
            }
            Some(v) if v > 0 => 1,
            Some(v) if v < 0 => -1,
            Some(_) => return Err(CutError::Degenerate),
        };
        if s * f64::from(sigma) < 0.0 && s.abs() >= tol {
            return Err(CutError::ForcedSideConflict { node: a, distance: s });
        }
        side[a] = sigma;
        dist[a] = f64::from(sigma) * s.abs().max(tol);
    }
    let n_neg = side.iter().filter(|&&s| s < 0).count();
    if n_neg == 0 || n_neg == 4 {
        return Err(CutError::Miss);
    }

    // Cut points on the edges whose nodes have different sides.
    let mut cuts = [(0usize, [0.0; 2]); 2];
    let mut nc = 0;
    for k in 0..4 {
        let j = (k + 1) % 4;
        if side[k] != side[j] {
            if nc == 2 {
                return Err(CutError::Degenerate);
            }
            let den = dist[k] - dist[j];
            let t = dist[k] / den;
            if !(t > 0.0 && t < 1.0) {
                return Err(CutError::Degenerate);
            }
            cuts[nc] = (k, lerp(xy[k], xy[j], t));
            nc += 1;
        }
    }
    if nc != 2 {
        return Err(CutError::Degenerate);
    }

    // Sub-domain polygons in boundary (CCW) order.
    out.poly[0].clear();
    out.poly[1].clear();
    let mut ci = 0;
    for k in 0..4 {
        let idx = usize::from(side[k] > 0);
        out.poly[idx].push(xy[k]);
        if ci < 2 && cuts[ci].0 == k {
            out.poly[0].push(cuts[ci].1);
            out.poly[1].push(cuts[ci].1);
            ci += 1;
        }
    }
    let a0 = polygon_area(&out.poly[0]);
    let a1 = polygon_area(&out.poly[1]);
    if !(a0 > 0.0 && a1 > 0.0) {
        return Err(CutError::Degenerate);
    }

    let (mut ea, mut pa) = cuts[0];
    let (mut eb, mut pb) = cuts[1];
    if dot(sub(pb, pa), d) < 0.0 {
        std::mem::swap(&mut ea, &mut eb);
        std::mem::swap(&mut pa, &mut pb);
    }
    out.side = side;
    out.dist = dist;
    out.a = pa;
    out.b = pb;
    out.edge_a = ea;
    out.edge_b = eb;
    out.area = [a0, a1];
    Ok(())
}

/// Point where the line through `p` along `d` leaves the quad, moving in the direction `+d` (pass
/// `−d` for the other direction): the intersection `p + t d` with an edge of largest `t ≥ 0`
/// (`t` down to a round-off tolerance below 0, so a point already on the boundary and heading out
/// returns itself). Used to continue a crack into the neighbour across the returned edge.
/// Returns `(edge, point)`, the point clamped onto the edge; `None` if the ray misses the quad or
/// `d` is zero.
pub fn exit_point(xy: &[[f64; 2]; 4], p: [f64; 2], d: [f64; 2]) -> Option<(usize, [f64; 2])> {
    let dl = norm(d);
    if !(dl.is_finite() && dl > 0.0 && finite2(p)) {
        return None;
    }
    let d = [d[0] / dl, d[1] / dl];
    let mut size: f64 = 0.0;
    for k in 0..4 {
        size = size.max(norm(sub(xy[(k + 1) % 4], xy[k])));
    }
    let mut best: Option<(usize, f64, P2)> = None;
    for k in 0..4 {
        // p + t d = x_k + u e  ⇒  t = (x_k − p)×e / (d×e),  u = (x_k − p)×d / (d×e).
        let xk = xy[k];
        let e = sub(xy[(k + 1) % 4], xk);
        let el = norm(e);
        let den = cross(d, e);
        if !gt(den.abs(), 1e-14 * el) {
            continue;
        }
        let r = sub(xk, p);
        let t = cross(r, e) / den;
        let u = cross(r, d) / den;
        if !(-1e-12..=1.0 + 1e-12).contains(&u) || t < -1e-12 * size {
            continue;
        }
        if best.is_none_or(|(_, tb, _)| t > tb) {
            best = Some((k, t, lerp(xk, xy[(k + 1) % 4], u.clamp(0.0, 1.0))));
        }
    }
    best.map(|(k, _, x)| (k, x))
}

/// Newton iteration for the inverse bilinear map, in coordinates relative to the node average
/// (so the step tolerance is independent of where the element sits). Returns the last iterate and
/// whether it converged.
fn newton_inverse(xy: &[[f64; 2]; 4], x: [f64; 2]) -> ([f64; 2], bool) {
    let c = [
        0.25 * (xy[0][0] + xy[1][0] + xy[2][0] + xy[3][0]),
        0.25 * (xy[0][1] + xy[1][1] + xy[2][1] + xy[3][1]),
    ];
    let q = [sub(xy[0], c), sub(xy[1], c), sub(xy[2], c), sub(xy[3], c)];
    let y = sub(x, c);
    // x(ξ, η) = c0 + c1 ξ + c2 η + c3 ξη.
    let mut c0 = [0.0; 2];
    let mut c1 = [0.0; 2];
    let mut c2 = [0.0; 2];
    let mut c3 = [0.0; 2];
    for i in 0..2 {
        c0[i] = 0.25 * (q[0][i] + q[1][i] + q[2][i] + q[3][i]);
        c1[i] = 0.25 * (-q[0][i] + q[1][i] + q[2][i] - q[3][i]);
        c2[i] = 0.25 * (-q[0][i] - q[1][i] + q[2][i] + q[3][i]);
        c3[i] = 0.25 * (q[0][i] - q[1][i] + q[2][i] - q[3][i]);
    }
    let scale = q.iter().fold(0.0f64, |m, v| m.max(norm(*v)));
    let noise = 64.0 * f64::EPSILON * scale.max(norm(y));
    let resid = |z: P2| -> P2 {
        [
            c0[0] + c1[0] * z[0] + c2[0] * z[1] + c3[0] * z[0] * z[1] - y[0],
            c0[1] + c1[1] * z[0] + c2[1] * z[1] + c3[1] * z[0] * z[1] - y[1],
        ]
    };
    let mut z = [0.0; 2];
    let mut r = resid(z);
    for _ in 0..30 {
        let j11 = c1[0] + c3[0] * z[1];
        let j12 = c2[0] + c3[0] * z[0];
        let j21 = c1[1] + c3[1] * z[1];
        let j22 = c2[1] + c3[1] * z[0];
        let det = j11 * j22 - j12 * j21;
        if !(det.is_finite() && det != 0.0) {
            return (z, false);
        }
        let dz = [(j22 * r[0] - j12 * r[1]) / det, (-j21 * r[0] + j11 * r[1]) / det];
        if !finite2(dz) {
            return (z, false);
        }
        let small = dz[0].abs().max(dz[1].abs()) <= 1e-13;
        // Backtracking: accept the full step unless it increases a residual above round-off.
        let rn = norm(r);
        let mut lam = 1.0;
        let (mut zn, mut rnew);
        loop {
            zn = [z[0] - lam * dz[0], z[1] - lam * dz[1]];
            rnew = resid(zn);
            let rm = norm(rnew);
            if small || rm < rn || rm <= noise || lam < 1.0 / 64.0 {
                break;
            }
            lam *= 0.5;
        }
        z = zn;
        r = rnew;
        if small {
            return (z, true);
        }
    }
    (z, false)
}

/// Inverse bilinear map: the parent point `(ξ, η)` with `x(ξ, η) = x`, for a physical point inside
/// (or on) a convex quad. Newton's method from `(0, 0)`, `J Δ = x(ξ) − x`, damped by backtracking
/// if a step increases the residual; converged when `max |Δ| ≤ 1e-13`, at most 30 iterations.
/// `None` if it does not converge (or the Jacobian is singular). Points outside the quad may
/// converge to a root outside `[−1, 1]²`, which is returned as it is.
pub fn inverse_map(xy: &[[f64; 2]; 4], x: [f64; 2]) -> Option<[f64; 2]> {
    if !xy.iter().all(|&v| finite2(v)) || !finite2(x) {
        return None;
    }
    let (z, ok) = newton_inverse(xy, x);
    (ok && finite2(z)).then_some(z)
}

/// `det J` of the bilinear map at `(ξ, η)`, with
/// `J = [[∂x/∂ξ, ∂x/∂η], [∂y/∂ξ, ∂y/∂η]]`,
/// `∂x/∂ξ = ¼[−(1−η)x0 + (1−η)x1 + (1+η)x2 − (1+η)x3]`,
/// `∂x/∂η = ¼[−(1−ξ)x0 − (1+ξ)x1 + (1+ξ)x2 + (1−ξ)x3]` (likewise for y).
/// Positive inside a convex counter-clockwise quad.
pub fn jacobian_det(xy: &[[f64; 2]; 4], xi: f64, eta: f64) -> f64 {
    let dn_dxi = [
        -0.25 * (1.0 - eta),
        0.25 * (1.0 - eta),
        0.25 * (1.0 + eta),
        -0.25 * (1.0 + eta),
    ];
    let dn_deta = [
        -0.25 * (1.0 - xi),
        -0.25 * (1.0 + xi),
        0.25 * (1.0 + xi),
        0.25 * (1.0 - xi),
    ];
    // Relative to node 0: the derivative weights sum to zero, so this only improves round-off.
    let mut j = [[0.0; 2]; 2];
    for a in 1..4 {
        let r = sub(xy[a], xy[0]);
        j[0][0] += dn_dxi[a] * r[0];
        j[0][1] += dn_deta[a] * r[0];
        j[1][0] += dn_dxi[a] * r[1];
        j[1][1] += dn_deta[a] * r[1];
    }
    j[0][0] * j[1][1] - j[0][1] * j[1][0]
}

/// Integration points of a convex polygon lying inside the quad, as parent points `(ξ, η, w)` with
///
/// ```text
/// Σ w · det J(ξ, η) · g(x(ξ, η)) = ∫_poly g dA      for every quadratic g(x, y).
/// ```
///
/// The polygon is fan-triangulated from vertex 0; on each triangle `(v0, v1, v2)` of area `A` the
/// symmetric 3-point rule with the interior points `⅔ v_i + ⅙ v_j + ⅙ v_k` and physical weights
/// `A/3` (exact for quadratics) is used; each physical point is mapped to the parent domain with
/// the Newton inverse map, and `w = (A/3) / det J(ξ, η)`. The polygon may be either orientation
/// (triangle areas are taken as absolute values); zero-area triangles are skipped. Appends
/// `3·(len − 2)` points to `out` (does not clear). Should Newton fail to meet its tolerance (it
/// does not for points inside a non-degenerate convex quad), the last iterate is used.
pub fn polygon_points(xy: &[[f64; 2]; 4], poly: &[[f64; 2]], out: &mut Vec<[f64; 3]>) {
    const BARY: [[f64; 3]; 3] = [
        [2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0],
        [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0],
        [1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0],
    ];
    if poly.len() < 3 {
        return;
    }
    let v0 = poly[0];
    for i in 1..poly.len() - 1 {
        let v1 = poly[i];
        let v2 = poly[i + 1];
        let area = 0.5 * cross(sub(v1, v0), sub(v2, v0)).abs();
        if !gt(area, 0.0) {
            continue;
        }
        let wt = area / 3.0;
        for b in BARY {
            let x = [
                b[0] * v0[0] + b[1] * v1[0] + b[2] * v2[0],
                b[0] * v0[1] + b[1] * v1[1] + b[2] * v2[1],
            ];
            let (z, _) = newton_inverse(xy, x);
            let dj = jacobian_det(xy, z[0], z[1]);
            out.push([z[0], z[1], wt / dj]);
        }
    }
}

/// Gauss–Legendre points on the segment `a → b`: `(x_i, w_i·L/2)` with `x_i = a + ½(1 + ξ_i)(b − a)`,
/// `L = |b − a|`, ordered from `a` to `b`, so that `Σ w g(x) = ∫_a^b g ds`, exact for polynomials of
/// degree `2n − 1` along the segment. `n` is clamped to `1..=4`. Writes into `out` (clears).
pub fn segment_points(a: [f64; 2], b: [f64; 2], n: usize, out: &mut Vec<([f64; 2], f64)>) {
    const G1: [(f64, f64); 1] = [(0.0, 2.0)];
    const G2: [(f64, f64); 2] = [(-0.577_350_269_189_625_8, 1.0), (0.577_350_269_189_625_8, 1.0)];
    const G3: [(f64, f64); 3] = [
        (-0.774_596_669_241_483_4, 5.0 / 9.0),
        (0.0, 8.0 / 9.0),
        (0.774_596_669_241_483_4, 5.0 / 9.0),
    ];
    const G4: [(f64, f64); 4] = [
        (-0.861_136_311_594_052_6, 0.347_854_845_137_453_87),
        (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
        (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
        (0.861_136_311_594_052_6, 0.347_854_845_137_453_87),
    ];
    out.clear();
    let rule: &[(f64, f64)] = match n.clamp(1, 4) {
        1 => &G1,
        2 => &G2,
        3 => &G3,
        _ => &G4,
    };
    let half = 0.5 * norm(sub(b, a));
    for &(xi, w) in rule {
        out.push((lerp(a, b, 0.5 * (1.0 + xi)), w * half));
    }
}

/// Intersection of two convex polygons (Sutherland–Hodgman: the subject is clipped by the
/// half-plane of each clip edge, `inside ⇔ (c_{i+1} − c_i) × (p − c_i) ≥ 0` for a CCW clip polygon;
/// a clockwise clip polygon is handled by flipping the sign). The result is counter-clockwise with
/// consecutive duplicate vertices removed; it is empty if the polygons are disjoint or the
/// intersection is degenerate (area `< 1e-14 · max(|A_subject|, |A_clip|)`). Writes into `out`
/// (clears); `out` is also the work buffer, so nothing else is allocated.
pub fn clip_convex(subject: &[[f64; 2]], clip: &[[f64; 2]], out: &mut Vec<[f64; 2]>) {
    out.clear();
    if subject.len() < 3 || clip.len() < 3 {
        return;
    }
    let a_clip = polygon_area(clip);
    let a_subj = polygon_area(subject);
    let scale = a_clip.abs().max(a_subj.abs());
    if !(scale.is_finite() && scale > 0.0) {
        return;
    }
    let orient = a_clip.signum();
    out.extend_from_slice(subject);
    let m = clip.len();
    for i in 0..m {
        let c0 = clip[i];
        let e = sub(clip[(i + 1) % m], c0);
        let n = out.len();
        if n == 0 {
            break;
        }
        for j in 0..n {
            let s = out[j];
            let t = out[(j + 1) % n];
            let ds = orient * cross(e, sub(s, c0));
            let dt = orient * cross(e, sub(t, c0));
            let s_in = ds >= 0.0;
            let t_in = dt >= 0.0;
            if t_in {
                if !s_in {
                    out.push(lerp(s, t, ds / (ds - dt)));
                }
                out.push(t);
            } else if s_in {
                out.push(lerp(s, t, ds / (ds - dt)));
            }
        }
        let len = out.len();
        out.copy_within(n..len, 0);
        out.truncate(len - n);
    }
    // Remove consecutive (and wrap-around) duplicates.
    let tol2 = (1e-12 * scale.sqrt()).powi(2);
    let mut w = 0;
    for r in 0..out.len() {
        let p = out[r];
        if w == 0 || dot(sub(p, out[w - 1]), sub(p, out[w - 1])) > tol2 {
            out[w] = p;
            w += 1;
        }
    }
    out.truncate(w);
    while out.len() > 1 {
        let l = out[out.len() - 1];
        if dot(sub(l, out[0]), sub(l, out[0])) <= tol2 {
            out.pop();
        } else {
            break;
        }
    }
    if out.len() < 3 {
        out.clear();
        return;
    }
    let area = polygon_area(out);
    if area.is_nan() || area.abs() < 1e-14 * scale {
        out.clear();
        return;
    }
    if area < 0.0 {
        out.reverse();
    }
}

/// Signed area of a polygon (counter-clockwise positive), shoelace formula relative to vertex 0:
/// `A = ½ Σ_i (v_i − v_0) × (v_{i+1} − v_0)`. Zero for fewer than 3 vertices.
pub fn polygon_area(poly: &[[f64; 2]]) -> f64 {
    if poly.len() < 3 {
        return 0.0;
    }
    let v0 = poly[0];
    let mut s = 0.0;
    for i in 1..poly.len() - 1 {
        s += cross(sub(poly[i], v0), sub(poly[i + 1], v0));
    }
    0.5 * s
}

/// Centroid of a polygon: with `r_i = v_i − v_0` and `c_i = r_i × r_{i+1}`,
/// `C = v_0 + Σ_i (r_i + r_{i+1}) c_i / (6A)`. For a polygon of zero area the mean of the vertices
/// is returned, for an empty slice `[0, 0]`.
pub fn polygon_centroid(poly: &[[f64; 2]]) -> [f64; 2] {
    if poly.is_empty() {
        return [0.0, 0.0];
    }
    let v0 = poly[0];
    let mut a2 = 0.0;
    let mut m = [0.0; 2];
    for i in 1..poly.len().saturating_sub(1) {
        let r0 = sub(poly[i], v0);
        let r1 = sub(poly[i + 1], v0);
        let c = cross(r0, r1);
        a2 += c;
        m[0] += (r0[0] + r1[0]) * c;
        m[1] += (r0[1] + r1[1]) * c;
    }
    if a2 != 0.0 && a2.is_finite() {
        [v0[0] + m[0] / (3.0 * a2), v0[1] + m[1] / (3.0 * a2)]
    } else {
        let k = poly.len() as f64;
        let s = poly.iter().fold([0.0, 0.0], |s, v| [s[0] + v[0], s[1] + v[1]]);
        [s[0] / k, s[1] / k]
    }
}

/// Tests. Reference: exact geometry (hand-computed cut points and areas, shoelace-type polygon
/// moments, exactness of the quadrature rules) and DESIGN.md §3.3 (A-FEM sub-domains) and §7.3
/// (element cut at 30°: sub-domain areas sum to the element area). Tolerances are stated per test.
#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops over several parallel arrays
mod tests {
    use super::*;

    /// Deterministic linear congruential generator (Knuth's MMIX constants).
    struct Lcg(u64);
    impl Lcg {
        fn next_f64(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.next_f64()
        }
    }

    /// Minimum of `sin θ` over the interior angles of a polygon.
    fn min_sin_angle(poly: &[[f64; 2]]) -> (f64, f64) {
        let n = poly.len();
        let mut smin = f64::INFINITY;
        let mut cmax = -1.0f64;
        for a in 0..n {
            let u = sub(poly[(a + 1) % n], poly[a]);
            let v = sub(poly[(a + n - 1) % n], poly[a]);
            let s = cross(u, v) / (norm(u) * norm(v));
            let c = dot(u, v) / (norm(u) * norm(v));
            smin = smin.min(s);
            cmax = cmax.max(c);
        }
        (smin, cmax)
    }

    /// Random convex CCW quad: a perturbed, stretched, rotated and shifted square, with every
    /// interior angle's sine ≥ 0.1 (non-convex and nearly degenerate shapes are rejected).
    fn random_quad(rng: &mut Lcg) -> [[f64; 2]; 4] {
        loop {
            let base = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
            let sx = rng.range(0.3, 3.0);
            let sy = rng.range(0.3, 3.0);
            let th = rng.range(0.0, std::f64::consts::TAU);
            let (s, c) = th.sin_cos();
            let off = [rng.range(-5.0, 5.0), rng.range(-5.0, 5.0)];
            let mut q = [[0.0; 2]; 4];
            for a in 0..4 {
                let x = (base[a][0] + rng.range(-0.6, 0.6)) * sx;
                let y = (base[a][1] + rng.range(-0.6, 0.6)) * sy;
                q[a] = [off[0] + c * x - s * y, off[1] + s * x + c * y];
            }
            if min_sin_angle(&q).0 >= 0.1 {
                return q;
            }
        }
    }

    fn shortest_edge(q: &[[f64; 2]]) -> f64 {
        let n = q.len();
        (0..n)
            .map(|k| norm(sub(q[(k + 1) % n], q[k])))
            .fold(f64::INFINITY, f64::min)
    }

    fn dist_to_segment(x: P2, a: P2, b: P2) -> f64 {
        let e = sub(b, a);
        let t = (dot(sub(x, a), e) / dot(e, e)).clamp(0.0, 1.0);
        norm(sub(x, lerp(a, b, t)))
    }

    /// Exact moments ∫1, ∫x, ∫y, ∫x², ∫xy, ∫y² of a polygon (Green's theorem, shoelace type).
    fn exact_moments(p: &[[f64; 2]]) -> [f64; 6] {
        let mut m = [0.0; 6];
        let n = p.len();
        for i in 0..n {
            let [x0, y0] = p[i];
            let [x1, y1] = p[(i + 1) % n];
            let c = x0 * y1 - x1 * y0;
            m[0] += c / 2.0;
            m[1] += (x0 + x1) * c / 6.0;
            m[2] += (y0 + y1) * c / 6.0;
            m[3] += (x0 * x0 + x0 * x1 + x1 * x1) * c / 12.0;
            m[4] += (x0 * y1 + 2.0 * x0 * y0 + 2.0 * x1 * y1 + x1 * y0) * c / 24.0;
            m[5] += (y0 * y0 + y0 * y1 + y1 * y1) * c / 12.0;
        }
        m
    }

    fn rule_moments(q: &[[f64; 2]; 4], pts: &[[f64; 3]]) -> [f64; 6] {
        let mut m = [0.0; 6];
        for &[xi, eta, w] in pts {
            let [x, y] = map_point(q, xi, eta);
            let f = w * jacobian_det(q, xi, eta);
            m[0] += f;
            m[1] += f * x;
            m[2] += f * y;
            m[3] += f * x * x;
            m[4] += f * x * y;
            m[5] += f * y * y;
        }
        m
    }

    /// Check every invariant of a cut; returns (area / bound) minimum over the two sub-domains.
    fn check_cut(q: &[[f64; 2]; 4], p: P2, d: P2, tau: f64, c: &QuadCut) -> f64 {
        let qa = polygon_area(q);
        let h = shortest_edge(q);
        let size = (0..4).map(|k| norm(sub(q[(k + 1) % 4], q[k]))).fold(0.0, f64::max);
        let dn = [d[0] / norm(d), d[1] / norm(d)];
        let nn = [-dn[1], dn[0]];
        // Areas sum to the quad area (1e-12 relative).
        assert!(
            ((c.area[0] + c.area[1]) - qa).abs() <= 1e-12 * qa,
            "area sum {} vs {}",
            c.area[0] + c.area[1],
            qa
        );
        assert_eq!(c.poly[0].len() + c.poly[1].len(), 8);
        // Sides, snapped distances.
        for a in 0..4 {
            assert!(c.side[a] == 1 || c.side[a] == -1);
            assert!(c.dist[a] * f64::from(c.side[a]) >= tau * h * (1.0 - 1e-15));
            let s = dot(sub(q[a], p), nn);
            if s.abs() >= tau * h {
                assert_eq!(s > 0.0, c.side[a] > 0);
            }
        }
        // Bounds derived in the module docs.
        let ell = tau * h / (1.0 + 2.0 * tau);
        let (smin, cmax) = min_sin_angle(q);
        let area_bound = 0.5 * ell * ell * smin;
        let edge_bound = ell * 1.0f64.min((2.0 * (1.0 - cmax)).sqrt());
        let mut ratio = f64::INFINITY;
        for i in 0..2 {
            let poly = &c.poly[i];
            assert!(poly.len() >= 3 && poly.len() <= 5);
            // CCW and convex (round-off tolerance 1e-12 · size²).
            let n = poly.len();
            for k in 0..n {
                let e0 = sub(poly[(k + 1) % n], poly[k]);
                let e1 = sub(poly[(k + 2) % n], poly[(k + 1) % n]);
                assert!(cross(e0, e1) >= -1e-12 * size * size, "not convex/CCW");
                assert!(norm(e0) >= edge_bound * (1.0 - 1e-9), "short edge");
            }
            assert!((polygon_area(poly) - c.area[i]).abs() <= 1e-14 * qa);
            assert!(c.area[i] >= area_bound * (1.0 - 1e-9), "sliver");
            ratio = ratio.min(c.area[i] / area_bound);
            // Quadrature exact for 1, x, y, x², xy, y² (1e-10 relative to A·R^k).
            let mut pts = Vec::new();
            polygon_points(q, poly, &mut pts);
            assert_eq!(pts.len(), 3 * (n - 2));
            let ex = exact_moments(poly);
            let nu = rule_moments(q, &pts);
            let r = poly.iter().fold(1e-300f64, |m, v| m.max(norm(*v)));
            let deg = [0, 1, 1, 2, 2, 2];
            for k in 0..6 {
                let s = ex[0] * r.powi(deg[k]);
                assert!((ex[k] - nu[k]).abs() <= 1e-10 * s, "moment {k}: {} vs {}", nu[k], ex[k]);
            }
            for &[xi, eta, _] in &pts {
                assert!(xi.abs() <= 1.0 + 1e-12 && eta.abs() <= 1.0 + 1e-12);
            }
        }
        // Crack end points: on their edges, on both polygons, ordered along d.
        assert_ne!(c.edge_a, c.edge_b);
        assert!(dist_to_segment(c.a, q[c.edge_a], q[(c.edge_a + 1) % 4]) <= 1e-12 * size);
        assert!(dist_to_segment(c.b, q[c.edge_b], q[(c.edge_b + 1) % 4]) <= 1e-12 * size);
        assert_ne!(c.side[c.edge_a], c.side[(c.edge_a + 1) % 4]);
        assert_ne!(c.side[c.edge_b], c.side[(c.edge_b + 1) % 4]);
        for i in 0..2 {
            assert!(c.poly[i].contains(&c.a) && c.poly[i].contains(&c.b));
        }
        assert!(dot(sub(c.b, c.a), dn) >= 0.0);
        // Each node lies in its own side's polygon.
        for a in 0..4 {
            assert!(c.poly[usize::from(c.side[a] > 0)].contains(&q[a]));
        }
        ratio
    }

    /// Property test, 4000 random cases: random convex quads, random line through a random
    /// interior point. Tolerances: areas 1e-12 relative, moments 1e-10 relative, sliver bound
    /// ½ℓ² sin θ_min with ℓ = τh/(1+2τ) (module docs).
    #[test]
    fn random_cuts_property() {
        let mut rng = Lcg(0x5eed_1234);
        let mut min_ratio = f64::INFINITY;
        let mut min_rel_area = f64::INFINITY;
        for case in 0..4000 {
            let q = random_quad(&mut rng);
            let tau = if case % 2 == 0 { 0.02 } else { rng.range(0.001, 0.1) };
            let p = map_point(&q, rng.range(-0.98, 0.98), rng.range(-0.98, 0.98));
            let th = rng.range(0.0, std::f64::consts::TAU);
            let d = [th.cos(), th.sin()];
            let c = cut_quad(&q, p, d, [None; 4], tau).unwrap_or_else(|e| panic!("case {case}: {e}"));
            min_ratio = min_ratio.min(check_cut(&q, p, d, tau, &c));
            let h = shortest_edge(&q);
            min_rel_area = min_rel_area.min(c.area[0].min(c.area[1]) / (tau * tau * h * h));
        }
        eprintln!("min area / bound = {min_ratio:.3}, min area / (τh)² = {min_rel_area:.3}");
        assert!(min_ratio >= 1.0 - 1e-9);
    }

    /// Lines through a node exactly, within 1e-9 of a node, along a diagonal and along an edge:
    /// no panic, no NaN; a cut satisfies every invariant of the property test, else it is a Miss.
    #[test]
    fn lines_through_nodes_and_diagonals() {
        let mut rng = Lcg(42);
        let tau = 0.02;
        let mut n_ok = 0;
        for case in 0..3000 {
            let q = if case < 200 {
                [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
            } else {
                random_quad(&mut rng)
            };
            let node = case % 4;
            let (p, d) = match case % 3 {
                // Through a node, random direction.
                0 => {
                    let th = rng.range(0.0, std::f64::consts::TAU);
                    (q[node], [th.cos(), th.sin()])
                }
                // Within 1e-9 of a node.
                1 => {
                    let th = rng.range(0.0, std::f64::consts::TAU);
                    let ph = rng.range(0.0, std::f64::consts::TAU);
                    (
                        [q[node][0] + 1e-9 * ph.cos(), q[node][1] + 1e-9 * ph.sin()],
                        [th.cos(), th.sin()],
                    )
                }
                // Diagonal through two opposite nodes (exactly, or off by 1e-9).
                _ => {
                    let e = if case % 2 == 0 { 0.0 } else { 1e-9 };
                    let o = (node + 2) % 4;
                    ([q[node][0] + e, q[node][1]], sub(q[o], q[node]))
                }
            };
            match cut_quad(&q, p, d, [None; 4], tau) {
                Ok(c) => {
                    assert!(c.dist.iter().all(|v| v.is_finite()));
                    assert!(c.area.iter().all(|v| v.is_finite()));
                    check_cut(&q, p, d, tau, &c);
                    n_ok += 1;
                }
                Err(CutError::Miss) => {}
                Err(e) => panic!("case {case}: unexpected {e}"),
            }
        }
        assert!(n_ok > 1000);
        // The diagonal of the unit square: node 0 and 2 snap to Ω2, node 1 is Ω1 alone.
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let c = cut_quad(&q, [0.0, 0.0], [1.0, 1.0], [None; 4], tau).unwrap();
        assert_eq!(c.side, [1, -1, 1, 1]);
        check_cut(&q, [0.0, 0.0], [1.0, 1.0], tau, &c);
        // Along an edge, exactly or 1e-9 outside: nodes 0, 1 have s ≥ 0 → Ω2 with 2, 3: Miss.
        for off in [0.0, -1e-9] {
            assert_eq!(
                cut_quad(&q, [0.5, off], [1.0, 0.0], [None; 4], tau),
                Err(CutError::Miss)
            );
        }
        // 1e-9 inside: nodes 0, 1 are (barely) in Ω1 and snap to s' = −τh: a strip of width
        // τh/(τh + 1 − 1e-9) (1e-15 absolute), not a sliver.
        let c = cut_quad(&q, [0.5, 1e-9], [1.0, 0.0], [None; 4], tau).unwrap();
        assert_eq!(c.side, [-1, -1, 1, 1]);
        assert!((c.area[0] - tau / (tau + 1.0 - 1e-9)).abs() <= 1e-15);
        check_cut(&q, [0.5, 1e-9], [1.0, 0.0], tau, &c);
        // Exactly on edge 0 but with d reversed (n = (0, −1)): nodes 2, 3 have s = −1,
        // nodes 0, 1 have s = 0 → +1: the rule sign(0) = +1 gives a strip of width τh/(1 + τ).
        let c = cut_quad(&q, [0.5, 0.0], [-1.0, 0.0], [None; 4], tau).unwrap();
        assert_eq!(c.side, [1, 1, -1, -1]);
        assert!((c.area[1] - tau / (1.0 + tau)).abs() <= 1e-15);
        // Clearly outside.
        assert_eq!(
            cut_quad(&q, [0.5, 2.0], [1.0, 0.3], [None; 4], tau),
            Err(CutError::Miss)
        );
    }

    /// DESIGN.md §7.3: a 30° cut through the centroid of the unit square. Hand values:
    /// n = (−½, √3/2), s = (−0.1830, −0.6830, 0.1830, 0.6830); cut points (1, ½ + 1/(2√3)) on
    /// edge 1 and (0, ½ − 1/(2√3)) on edge 3; both areas ½ (point symmetry). Tolerance 1e-14.
    #[test]
    fn thirty_degree_cut_unit_square() {
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let th = 30f64.to_radians();
        let c = cut_quad(&q, [0.5, 0.5], [th.cos(), th.sin()], [None; 4], 0.02).unwrap();
        let r3 = 3f64.sqrt();
        let y1 = 0.5 + 0.5 / r3;
        let y0 = 0.5 - 0.5 / r3;
        let close = |a: P2, b: P2| norm(sub(a, b)) <= 1e-14;
        assert_eq!(c.side, [-1, -1, 1, 1]);
        let s_exact = [0.25 - r3 / 4.0, -0.25 - r3 / 4.0, -0.25 + r3 / 4.0, 0.25 + r3 / 4.0];
        for a in 0..4 {
            assert!((c.dist[a] - s_exact[a]).abs() <= 1e-14);
        }
        assert!(close(c.a, [0.0, y0]) && close(c.b, [1.0, y1]));
        assert_eq!((c.edge_a, c.edge_b), (3, 1));
        let p0 = [[0.0, 0.0], [1.0, 0.0], [1.0, y1], [0.0, y0]];
        let p1 = [[1.0, y1], [1.0, 1.0], [0.0, 1.0], [0.0, y0]];
        assert_eq!(c.poly[0].len(), 4);
        assert_eq!(c.poly[1].len(), 4);
        for k in 0..4 {
            assert!(close(c.poly[0][k], p0[k]), "{:?}", c.poly[0]);
            assert!(close(c.poly[1][k], p1[k]), "{:?}", c.poly[1]);
        }
        assert!((c.area[0] - 0.5).abs() <= 1e-14 && (c.area[1] - 0.5).abs() <= 1e-14);
        check_cut(&q, [0.5, 0.5], [th.cos(), th.sin()], 0.02, &c);
        // Centroids of the trapezoids (hand: x̄ = (y0 + 2y1)/(3(y0 + y1)) for Ω1).
        let cx = (y0 + 2.0 * y1) / (3.0 * (y0 + y1));
        let g = polygon_centroid(&c.poly[0]);
        assert!((g[0] - cx).abs() <= 1e-14);
    }

    /// The sliver bound is of order τ²h² and that order is attained: a 45° line at a distance δ
    /// from corner 2 of the unit square cuts off a right triangle with legs
    /// s'_2 / (s'_2 + 1/√2 − δ) (= √2δ unsnapped, area δ²; s'_2 = max(δ, τh)), 1e-14 absolute.
    #[test]
    fn corner_cut_scales_with_tau_squared() {
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let tau = 0.02;
        let d = [1.0, -1.0];
        for delta in [0.05, 0.03, 0.01, 1e-12, 0.0] {
            // Line x + y = 2 − √2 δ: distance δ from (1, 1), node 2 on Ω2 (n = (1, 1)/√2).
            let p = [1.0 - delta / 2f64.sqrt(), 1.0 - delta / 2f64.sqrt()];
            let c = cut_quad(&q, p, d, [None; 4], tau).unwrap();
            assert_eq!(c.side, [-1, -1, 1, -1]);
            assert_eq!(c.poly[1].len(), 3);
            let s2 = f64::max(delta, tau);
            let leg = s2 / (s2 + 0.5f64.sqrt() - delta);
            assert!((c.area[1] - 0.5 * leg * leg).abs() <= 1e-14, "{delta}");
            if delta >= tau {
                assert!((c.area[1] - delta * delta).abs() <= 1e-14);
            }
            check_cut(&q, p, d, tau, &c);
        }
    }

    /// Forced sides: forcing the sides the cut chose reproduces it exactly; forcing a node within
    /// τh of the line onto the other side moves it there; a clearly-other-side node conflicts.
    #[test]
    fn forced_sides() {
        let mut rng = Lcg(7);
        let tau = 0.02;
        for case in 0..500 {
            let q = random_quad(&mut rng);
            let p = map_point(&q, rng.range(-0.9, 0.9), rng.range(-0.9, 0.9));
            let th = rng.range(0.0, std::f64::consts::TAU);
            let d = [th.cos(), th.sin()];
            let free = cut_quad(&q, p, d, [None; 4], tau).unwrap();
            let all = free.side.map(Some);
            assert_eq!(cut_quad(&q, p, d, all, tau), Ok(free.clone()));
            let mut some = [None; 4];
            some[case % 4] = Some(free.side[case % 4]);
            some[(case + 1) % 4] = Some(free.side[(case + 1) % 4] * 3); // any magnitude
            assert_eq!(cut_quad(&q, p, d, some, tau), Ok(free.clone()));
            // Conflict on a node clearly on the other side.
            let n = [-d[1], d[0]];
            let h = shortest_edge(&q);
            for a in 0..4 {
                let s = dot(sub(q[a], p), n);
                let mut f = [None; 4];
                f[a] = Some(-free.side[a]);
                let r = cut_quad(&q, p, d, f, tau);
                if s.abs() >= tau * h * (1.0 + 1e-12) {
                    match r {
                        Err(CutError::ForcedSideConflict { node, distance }) => {
                            assert_eq!(node, a);
                            assert!((distance - s).abs() <= 1e-14 * h.max(s.abs()));
                        }
                        r => panic!("{r:?}"),
                    }
                }
            }
        }
        // Line exactly through node 0 of the unit square, direction into the element.
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let d = [1.0, 0.4];
        let free = cut_quad(&q, [0.0, 0.0], d, [None; 4], tau).unwrap();
        assert_eq!(free.side, [1, -1, 1, 1]);
        let f = cut_quad(&q, [0.0, 0.0], d, [Some(-1), None, None, None], tau).unwrap();
        assert_eq!(f.side, [-1, -1, 1, 1]);
        assert!((f.dist[0] + tau).abs() <= 1e-15);
        check_cut(&q, [0.0, 0.0], d, tau, &f);
        // Within τh but geometrically positive, forced negative: allowed.
        let f = cut_quad(&q, [0.0, 0.005], d, [Some(-1), None, None, None], tau).unwrap();
        assert_eq!(f.side[0], -1);
        // Node 3 (s ≈ 0.93) forced negative: conflict.
        match cut_quad(&q, [0.0, 0.0], d, [None, None, None, Some(-1)], tau) {
            Err(CutError::ForcedSideConflict { node: 3, distance }) => assert!(distance > 0.9),
            r => panic!("{r:?}"),
        }
        // Forced sides that make everything one side: Miss; invalid forced value: Degenerate.
        assert_eq!(
            cut_quad(&q, [0.0, 0.0], [1.0, 0.0], [None, Some(1), None, None], tau),
            Err(CutError::Miss)
        );
        assert_eq!(
            cut_quad(&q, [0.5, 0.5], [1.0, 0.0], [Some(0), None, None, None], tau),
            Err(CutError::Degenerate)
        );
        assert!(!format!("{}", CutError::Miss).is_empty());
    }

    /// Invalid input yields `Degenerate`, never a panic or NaN.
    #[test]
    fn degenerate_inputs() {
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let cw = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
        let bow = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        let coll = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let nan = [f64::NAN, 0.5];
        let e = Err(CutError::Degenerate);
        let f = [None; 4];
        assert_eq!(cut_quad(&q, [0.5, 0.5], [0.0, 0.0], f, 0.02), e);
        assert_eq!(cut_quad(&q, nan, [1.0, 0.0], f, 0.02), e);
        assert_eq!(cut_quad(&q, [0.5, 0.5], [1.0, 0.0], f, -0.1), e);
        assert_eq!(cut_quad(&cw, [0.5, 0.5], [1.0, 0.0], f, 0.02), e);
        assert_eq!(cut_quad(&bow, [0.5, 0.5], [1.0, 0.0], f, 0.02), e);
        assert_eq!(cut_quad(&coll, [0.5, 0.5], [1.0, 0.0], f, 0.02), e);
        // τ = 0 is allowed, except where a cut point falls on a node.
        assert!(cut_quad(&q, [0.5, 0.5], [1.0, 0.2], f, 0.0).is_ok());
        let forced = [None, None, Some(-1), None];
        assert_eq!(cut_quad(&q, [0.0, 0.0], [1.0, 1.0], forced, 0.0), e);
        assert_eq!(cut_quad(&q, [0.0, 0.0], [1.0, 0.5], f, 0.0), e);
    }

    /// Inverse map round trip on random distorted quads: |(ξ, η) − inverse(x(ξ, η))| ≤ 1e-12
    /// (4000 points, parent points in [−1, 1]², including the boundary).
    #[test]
    fn inverse_map_round_trip() {
        let mut rng = Lcg(99);
        for case in 0..4000 {
            let q = random_quad(&mut rng);
            let mut z = [rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)];
            if case % 10 == 0 {
                z[case % 2] = if case % 20 == 0 { 1.0 } else { -1.0 };
            }
            let x = map_point(&q, z[0], z[1]);
            let w = inverse_map(&q, x).unwrap_or_else(|| panic!("case {case}"));
            assert!(
                (w[0] - z[0]).abs() <= 1e-12 && (w[1] - z[1]).abs() <= 1e-12,
                "{z:?} {w:?}"
            );
            assert!(jacobian_det(&q, z[0], z[1]) > 0.0);
        }
        // Strongly distorted (nearly triangular) trapezoid; the nodes themselves.
        let q = [[0.0, 0.0], [4.0, 0.0], [2.1, 1.0], [1.9, 1.0]];
        for (a, z) in [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]].iter().enumerate() {
            let w = inverse_map(&q, q[a]).unwrap();
            assert!((w[0] - z[0]).abs() <= 1e-12 && (w[1] - z[1]).abs() <= 1e-12);
        }
        // Parallelogram: det J = A/4 everywhere (1e-14).
        let q = [[0.0, 0.0], [2.0, 0.0], [3.0, 1.5], [1.0, 1.5]];
        assert!((jacobian_det(&q, 0.3, -0.7) - polygon_area(&q) / 4.0).abs() <= 1e-14);
        assert!(inverse_map(&q, [f64::NAN, 0.0]).is_none());
    }

    /// Clipping: [0,2]² ∩ [1,3]² = [1,2]²; disjoint → empty; identical → same area; touching
    /// along an edge → empty; containment → the inner polygon. Tolerance 1e-14.
    #[test]
    fn clip_convex_cases() {
        let sq = |x0: f64, y0: f64, s: f64| [[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]];
        let mut out = Vec::new();
        clip_convex(&sq(0.0, 0.0, 2.0), &sq(1.0, 1.0, 2.0), &mut out);
        assert_eq!(out.len(), 4);
        assert!((polygon_area(&out) - 1.0).abs() <= 1e-14);
        for v in sq(1.0, 1.0, 1.0) {
            assert!(out.iter().any(|w| norm(sub(*w, v)) <= 1e-14), "{out:?}");
        }
        clip_convex(&sq(0.0, 0.0, 1.0), &sq(3.0, 0.0, 1.0), &mut out);
        assert!(out.is_empty());
        clip_convex(&sq(0.0, 0.0, 1.0), &sq(1.0, 0.0, 1.0), &mut out);
        assert!(out.is_empty(), "{out:?}");
        let q = [[0.1, -0.2], [1.3, 0.1], [1.0, 1.2], [-0.1, 0.9]];
        clip_convex(&q, &q, &mut out);
        assert!((polygon_area(&out) - polygon_area(&q)).abs() <= 1e-14);
        assert_eq!(out.len(), 4);
        clip_convex(&sq(0.0, 0.0, 4.0), &sq(1.0, 1.0, 1.0), &mut out);
        assert!((polygon_area(&out) - 1.0).abs() <= 1e-14);
        // Clockwise clip polygon, and a triangle clipped by a square.
        let mut cw = sq(1.0, 1.0, 2.0);
        cw.reverse();
        clip_convex(&sq(0.0, 0.0, 2.0), &cw, &mut out);
        assert!((polygon_area(&out) - 1.0).abs() <= 1e-14);
        clip_convex(&[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]], &sq(0.0, 0.0, 1.0), &mut out);
        assert!((polygon_area(&out) - 1.0).abs() <= 1e-14);
        // The two halves of a cut element, clipped against the element, recover their areas.
        let e = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let c = cut_quad(&e, [0.5, 0.5], [1.0, 0.4], [None; 4], 0.02).unwrap();
        clip_convex(&c.poly[0], &e, &mut out);
        assert!((polygon_area(&out) - c.area[0]).abs() <= 1e-14);
        clip_convex(&c.poly[0], &c.poly[1], &mut out);
        assert!(out.is_empty());
    }

    /// Gauss–Legendre on a segment: n points integrate s^k (k ≤ 2n−1) and a physical polynomial
    /// (1 + 2x − y)^k exactly (1e-13 relative), and s^(2n) not exactly.
    #[test]
    fn segment_points_exactness() {
        let a = [0.3, -1.2];
        let b = [2.1, 0.7];
        let l = norm(sub(b, a));
        let u = [(b[0] - a[0]) / l, (b[1] - a[1]) / l];
        let mut out = Vec::new();
        for n in 1..=4 {
            segment_points(a, b, n, &mut out);
            assert_eq!(out.len(), n);
            for k in 0..=2 * n {
                let num: f64 = out.iter().map(|&(x, w)| w * dot(sub(x, a), u).powi(k as i32)).sum();
                let ex = l.powi(k as i32 + 1) / (k as f64 + 1.0);
                if k < 2 * n {
                    assert!((num - ex).abs() <= 1e-13 * ex, "n={n} k={k}");
                } else {
                    assert!((num - ex).abs() > 1e-6 * ex, "n={n} k={k}");
                }
                // g = 1 + 2x − y = α + β s along the segment.
                let alpha = 1.0 + 2.0 * a[0] - a[1];
                let beta = 2.0 * u[0] - u[1];
                if k < 2 * n {
                    let num: f64 = out
                        .iter()
                        .map(|&(x, w)| w * (1.0 + 2.0 * x[0] - x[1]).powi(k as i32))
                        .sum();
                    let kk = k as i32 + 1;
                    let ex = ((alpha + beta * l).powi(kk) - alpha.powi(kk)) / (beta * kk as f64);
                    assert!((num - ex).abs() <= 1e-13 * ex.abs().max(1.0), "n={n} k={k}");
                }
            }
        }
        segment_points(a, b, 9, &mut out);
        assert_eq!(out.len(), 4);
    }

    /// exit_point on the unit square, polygon area and centroid helpers (1e-14).
    #[test]
    fn exit_point_and_polygon_helpers() {
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let th = 30f64.to_radians();
        let d = [th.cos(), th.sin()];
        let (e, x) = exit_point(&q, [0.5, 0.5], d).unwrap();
        assert_eq!(e, 1);
        assert!(norm(sub(x, [1.0, 0.5 + 0.5 / 3f64.sqrt()])) <= 1e-14);
        let (e, x) = exit_point(&q, [0.5, 0.5], [-d[0], -d[1]]).unwrap();
        assert_eq!(e, 3);
        assert!(norm(sub(x, [0.0, 0.5 - 0.5 / 3f64.sqrt()])) <= 1e-14);
        // From an entry point on the boundary, the exit is on the far edge.
        let (e, _) = exit_point(&q, [0.0, 0.3], [1.0, 0.0]).unwrap();
        assert_eq!(e, 1);
        // Missing ray.
        assert!(exit_point(&q, [2.0, 2.0], [1.0, 0.0]).is_none());
        assert!(exit_point(&q, [0.5, 0.5], [0.0, 0.0]).is_none());
        // Continuation matches the cut end point.
        let c = cut_quad(&q, [0.5, 0.5], d, [None; 4], 0.02).unwrap();
        let (e, x) = exit_point(&q, c.a, d).unwrap();
        assert_eq!(e, c.edge_b);
        assert!(norm(sub(x, c.b)) <= 1e-14);

        let tri = [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]];
        assert!((polygon_area(&tri) - 4.5).abs() <= 1e-14);
        let g = polygon_centroid(&tri);
        assert!(norm(sub(g, [1.0, 1.0])) <= 1e-14);
        let mut rev = tri;
        rev.reverse();
        assert!((polygon_area(&rev) + 4.5).abs() <= 1e-14);
        assert!(norm(sub(polygon_centroid(&rev), [1.0, 1.0])) <= 1e-14);
        assert_eq!(polygon_area(&tri[..2]), 0.0);
        assert_eq!(polygon_centroid(&tri[..2]), [1.5, 0.0]);
        assert_eq!(polygon_centroid(&[]), [0.0, 0.0]);
        let mut pts = Vec::new();
        polygon_points(&q, &tri[..2], &mut pts);
        assert!(pts.is_empty());
    }
}
