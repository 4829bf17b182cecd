//! A-FEM cut element at the element level (no ECS): DESIGN.md 3.3 and verification case 7.3
//! ("an element cut at 30° with zero cohesive stiffness behaves as two separate bodies; sub-domain
//! areas sum to the element area").
//!
//! One ply quadrilateral (E-glass/913, fibres at 30°, t = 0.127 mm) is cut along its fibres
//! through its centroid with `afem::cut::cut_quad`; the sub-domain points come from
//! `polygon_points`, the crack points from `segment_points` + `inverse_map` (as systems/crack.rs
//! builds them); stiffnesses from `afem::element::quad4_ply` and `crack_segment`.
//!
//! References and tolerances:
//! * (a) exact geometry and quadrature: the sub-domain areas (shoelace and Σ w·det J) sum to the
//!   element area, and K(Ω1) + K(Ω2) = K(uncut, 2×2 Gauss) when d1 = d2. On a parallelogram
//!   BᵀDB is a quadratic polynomial, integrated exactly by both rules: 1e-10 relative (Frobenius).
//!   On a distorted (non-affine) quad the integrand is rational and neither rule is exact; the
//!   difference is only reported and bounded loosely (1e-2).
//! * (b) zero cohesive stiffness (a `crack_segment` with an exactly zero elastic law): the 16×16
//!   system is [K11 0; 0 K22]; rigid motions of ME2 alone give zero force on ME1 and ME2 and zero
//!   strain energy (1e-12 relative to the force of a unit-size deformation), a deformation of ME2
//!   alone loads ME1 with nothing, and the null space is 6-dimensional (two bodies × 3 rigid
//!   modes; the uncut element has 3). Eigenvalue threshold 1e-10 of the largest.
//! * (c) stiff elastic crack (elastic law, and the Yang–Cox law on its rising branch, which is the
//!   same): with d1 = d2 the assembled [K11+Kc, −Kc; −Kc, K22+Kc] reproduces the uncut element's
//!   stiffness exactly (1e-10 relative). Static condensation of the ghost dofs onto the physical
//!   dofs: derived limit for Kc → ∞ is NOT the uncut K0 but K∞ = K0 − G H⁻¹ Gᵀ, the element with a
//!   perfectly bonded crack, because a jump N(d2 − d1) that vanishes at the segment's Gauss points
//!   can still be non-zero off the crack line: with 3 points per component the bilinear jump
//!   restricted to the line (a quadratic) is pinned, leaving one free jump field per component,
//!   c·s(x) with s the signed distance to the crack (a kink mode, continuous across the crack).
//!   The test asserts ‖K_cond(Kc) − K∞‖ → 0 like 1/Kc (error × Kc constant within 10 % for
//!   Kc = 1e7 … 1e11; ≤ 1e-4 of ‖K0‖ at Kc = 1e9), that ‖K_cond − K0‖ tends to ‖K∞ − K0‖ (1e-5),
//!   that K0 − K∞ is positive semi-definite of rank ≤ 2 (the bonded-crack element is softer, never
//!   stiffer), and that the physical rigid modes stay zero-energy. Measured on this parallelogram
//!   (1.05 mm², 30° cut): ‖K∞ − K0‖/‖K0‖ = 7.55e-2; ‖K_cond − K∞‖/‖K0‖ = 5.6e-3 at Kc = 1e7,
//!   5.7e-5 at 1e9 (Kc·err → 5.69e4); at Kc = 1e5 (not yet asymptotic) 0.25. So the uncut
//!   stiffness is reproduced exactly by the d1 = d2 condensation, but NOT by eliminating the
//!   ghosts of an isolated cut element, however stiff the crack: the bonded crack adds two kink
//!   modes (in a mesh, ghosts shared along the crack keep one such mode per ghost chain).
//! * (d) `crack_segment` tangent against central differences of its internal force on the
//!   softening branch (both modes, mixed signs, a committed history at some points): 1e-5 relative
//!   to the largest tangent entry (the law is piecewise linear, so the difference is exact up to
//!   round-off away from kinks).

use afem::cohesive::{CohesiveLaw, CohesivePoint, CohesiveResponse, ModeLaw, YangCoxLaw};
use afem::cut::{cut_quad, inverse_map, jacobian_det, polygon_area, polygon_centroid, polygon_points, segment_points};
use afem::element::{crack_segment, quad4_ply, SegmentPointOut, GAUSS_2X2};
use afem::material::{PlyLaw, PlyPoint};
use nalgebra::DMatrix;

const T: f64 = 0.127;
/// Parallelogram: x0 + x2 = x1 + x3.
const PARA: [[f64; 2]; 4] = [[0.0, 0.0], [1.2, 0.1], [1.5, 1.0], [0.3, 0.9]];
/// Distorted (non-affine) convex quad.
const DIST: [[f64; 2]; 4] = [[0.0, 0.0], [1.3, 0.2], [1.1, 1.4], [-0.2, 0.9]];

fn ply_law() -> PlyLaw {
    PlyLaw {
        e1: 43900.0,
        e2: 15400.0,
        nu12: 0.3,
        g12: 4340.0,
        angle: 30f64.to_radians(),
        shear: None,
        rupture_strain: None,
    }
}

fn dir() -> [f64; 2] {
    let a = 30f64.to_radians();
    [a.cos(), a.sin()]
}

/// Linear elastic crack "law" (modes I and II stiffness k), no damage: stands for a zero or an
/// uncracked (stiff) cohesive crack.
struct Elastic(f64);

impl CohesiveLaw for Elastic {
    fn evaluate(&self, committed: &CohesivePoint, sep: [f64; 3]) -> CohesiveResponse {
        CohesiveResponse {
            traction: [self.0 * sep[0], self.0 * sep[1], self.0 * sep[2]],
            tangent: [self.0; 3],
            state: *committed,
            damage_index: 0.0,
        }
    }
    fn damage_index(&self, _: &CohesivePoint) -> f64 {
        0.0
    }
    fn stored_energy(&self, _: &CohesivePoint, sep: [f64; 3]) -> f64 {
        0.5 * self.0 * (sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2])
    }
    fn dissipated_energy(&self, _: &CohesivePoint) -> f64 {
        0.0
    }
}

/// The cut and its integration points.
struct Cut {
    side: [i8; 4],
    pts: [Vec<[f64; 3]>; 2],
    seg: Vec<[f64; 3]>,
    normal: [f64; 2],
    tangent: [f64; 2],
    area: [f64; 2],
    poly: [Vec<[f64; 2]>; 2],
}

fn cut(xy: &[[f64; 2]; 4], n_seg: usize) -> Cut {
    let c = polygon_centroid(xy);
    let d = dir();
    let qc = cut_quad(xy, c, d, [None; 4], 0.02).expect("cut");
    let mut p1 = Vec::new();
    let mut p2 = Vec::new();
    polygon_points(xy, &qc.poly[0], &mut p1);
    polygon_points(xy, &qc.poly[1], &mut p2);
    let mut sp = Vec::new();
    segment_points(qc.a, qc.b, n_seg, &mut sp);
    let seg = sp
        .iter()
        .map(|(p, w)| {
            let z = inverse_map(xy, *p).expect("inverse map");
            [z[0], z[1], *w]
        })
        .collect();
    Cut {
        side: qc.side,
        pts: [p1, p2],
        seg,
        normal: [-d[1], d[0]],
        tangent: d,
        area: qc.area,
        poly: qc.poly.clone(),
    }
}

/// 8×8 stiffness of `quad4_ply` at `pts` (linear law: independent of u).
fn ply_k(xy: &[[f64; 2]; 4], pts: &[[f64; 3]], u: &[f64; 8]) -> (DMatrix<f64>, [f64; 8], f64) {
    let law = ply_law();
    let c = vec![PlyPoint::default(); pts.len()];
    let mut t = c.clone();
    let mut k = afem::element::Matrix8::zeros();
    let mut f = [0.0; 8];
    let e = quad4_ply(xy, u, T, &law, pts, &c, &mut t, Some(&mut k), &mut f);
    (DMatrix::from_iterator(8, 8, k.iter().copied()), f, e.stored)
}

/// 16×16 segment tangent and force at u.
fn seg_k(c: &Cut, law: &dyn CohesiveLaw, u: &[f64; 16], committed: &[CohesivePoint]) -> (DMatrix<f64>, Vec<f64>) {
    let n = c.seg.len();
    let mut trial = vec![CohesivePoint::default(); n];
    let mut out = vec![SegmentPointOut::default(); n];
    let mut k = DMatrix::zeros(16, 16);
    let mut f = vec![0.0; 16];
    crack_segment(
        u,
        c.normal,
        c.tangent,
        T,
        &c.seg,
        law,
        Default::default(),
        committed,
        &mut trial,
        &mut out,
        Some(&mut k),
        &mut f,
    );
    (k, f)
}

fn block_diag(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(16, 16);
    m.view_mut((0, 0), (8, 8)).copy_from(a);
    m.view_mut((8, 8), (8, 8)).copy_from(b);
    m
}

/// Condensation matrix T (16×8): d1 = d2 = p.
fn tie() -> DMatrix<f64> {
    let mut t = DMatrix::zeros(16, 8);
    for i in 0..8 {
        t[(i, i)] = 1.0;
        t[(8 + i, i)] = 1.0;
    }
    t
}

fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// Physical (node-ordered, 8) and ghost (8) indices into the 16 ME dofs: node a on side −1 is
/// physical in ME1 (dofs 2a, 2a+1), its ghost in ME2 (8+2a, 8+2a+1); side +1 the converse.
fn phys_ghost(side: &[i8; 4]) -> (Vec<usize>, Vec<usize>) {
    let (mut p, mut g) = (Vec::new(), Vec::new());
    for (a, &s) in side.iter().enumerate() {
        for c in 0..2 {
            let (me1, me2) = (2 * a + c, 8 + 2 * a + c);
            if s < 0 {
                p.push(me1);
                g.push(me2);
            } else {
                p.push(me2);
                g.push(me1);
            }
        }
    }
    (p, g)
}

fn sub(m: &DMatrix<f64>, r: &[usize], c: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(r.len(), c.len(), |i, j| m[(r[i], c[j])])
}

/// Static condensation of the ghost dofs: Kpp − Kpg Kgg⁻¹ Kgp.
fn condense(k: &DMatrix<f64>, side: &[i8; 4]) -> DMatrix<f64> {
    let (p, g) = phys_ghost(side);
    let kgg = sub(k, &g, &g);
    let kgp = sub(k, &g, &p);
    let x = kgg.lu().solve(&kgp).expect("Kgg regular");
    sub(k, &p, &p) - sub(k, &p, &g) * x
}

fn rigid(xy: &[[f64; 2]; 4], tx: f64, ty: f64, rot: f64) -> [f64; 8] {
    let mut u = [0.0; 8];
    for a in 0..4 {
        u[2 * a] = tx - rot * xy[a][1];
        u[2 * a + 1] = ty + rot * xy[a][0];
    }
    u
}

#[test]
fn subdomain_areas_and_stiffness_sum() {
    for (name, xy, exact) in [("parallelogram", PARA, true), ("distorted", DIST, false)] {
        let c = cut(&xy, 3);
        let a_el = polygon_area(&xy);
        // Areas: shoelace of the polygons, and the quadrature weights.
        assert!((c.area[0] + c.area[1] - a_el).abs() <= 1e-12 * a_el, "{name}");
        for i in 0..2 {
            assert!((polygon_area(&c.poly[i]) - c.area[i]).abs() <= 1e-12 * a_el);
            let w: f64 = c.pts[i].iter().map(|p| p[2] * jacobian_det(&xy, p[0], p[1])).sum();
            assert!(
                (w - c.area[i]).abs() <= 1e-12 * a_el,
                "{name} Ω{}: {w} vs {}",
                i + 1,
                c.area[i]
            );
            assert!(c.area[i] > 0.1 * a_el, "centroidal cut: both parts substantial");
        }
        let z = [0.0; 8];
        let (k1, _, _) = ply_k(&xy, &c.pts[0], &z);
        let (k2, _, _) = ply_k(&xy, &c.pts[1], &z);
        let (k0, _, _) = ply_k(&xy, &GAUSS_2X2, &z);
        let e = rel(&(&k1 + &k2), &k0);
        eprintln!(
            "{name}: areas {:.6} + {:.6} = {:.6} (element {:.6}); |K1+K2-K0|/|K0| = {e:.3e}",
            c.area[0],
            c.area[1],
            c.area[0] + c.area[1],
            a_el
        );
        if exact {
            assert!(e <= 1e-10, "{name}: {e:e}");
        } else {
            assert!(e <= 1e-2, "{name}: {e:e}");
        }
        // With d1 = d2 the 16-dof block diagonal condenses to K1 + K2 (= K0 above).
        let t = tie();
        let kc = t.transpose() * block_diag(&k1, &k2) * &t;
        assert!(rel(&kc, &(&k1 + &k2)) <= 1e-14);
    }
}

#[test]
fn zero_cohesive_stiffness_two_separate_bodies() {
    let xy = PARA;
    let c = cut(&xy, 3);
    let z8 = [0.0; 8];
    let (k1, _, _) = ply_k(&xy, &c.pts[0], &z8);
    let (k2, _, _) = ply_k(&xy, &c.pts[1], &z8);
    let zero = Elastic(0.0);
    let virgin = vec![CohesivePoint::default(); c.seg.len()];
    let (kseg, _) = seg_k(&c, &zero, &[0.0; 16], &virgin);
    assert!(kseg.norm() == 0.0, "a zero-stiffness crack adds nothing");
    let k = block_diag(&k1, &k2) + kseg;
    // Force scale: a unit-size non-rigid deformation of ME2 (ε ~ 1e-3).
    let mut def = [0.0; 8];
    for a in 0..4 {
        def[2 * a] = 1e-3 * xy[a][0] + 4e-4 * xy[a][1] * xy[a][1];
        def[2 * a + 1] = -3e-4 * xy[a][1] + 2e-4 * xy[a][0] * xy[a][1];
    }
    let apply = |d1: &[f64; 8], d2: &[f64; 8]| -> (Vec<f64>, f64) {
        let mut d = DMatrix::zeros(16, 1);
        for i in 0..8 {
            d[i] = d1[i];
            d[8 + i] = d2[i];
        }
        // Full kernel path, with displacements: ply forces + segment forces.
        let mut u = [0.0; 16];
        u[..8].copy_from_slice(d1);
        u[8..].copy_from_slice(d2);
        let (_, f1, e1) = ply_k(&xy, &c.pts[0], d1);
        let (_, f2, e2) = ply_k(&xy, &c.pts[1], d2);
        let (_, fs) = seg_k(&c, &zero, &u, &virgin);
        let mut f: Vec<f64> = f1.iter().chain(f2.iter()).copied().collect();
        for i in 0..16 {
            f[i] += fs[i];
        }
        // K d agrees with the kernels' force (linear).
        let kd = &k * &d;
        for i in 0..16 {
            assert!((kd[i] - f[i]).abs() <= 1e-9 * (1.0 + f[i].abs()));
        }
        (f, e1 + e2)
    };
    let (fdef, _) = apply(&z8, &def);
    let fscale = fdef.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(fscale > 1.0, "the deformation loads ME2: {fscale}");
    // A deformation of ME2 alone loads ME1 with nothing.
    assert!(fdef[..8].iter().all(|x| x.abs() <= 1e-14 * fscale), "{:?}", &fdef[..8]);
    // Rigid motions of ME2 only: zero force everywhere and zero strain energy.
    for (tx, ty, rot) in [
        (1e-3, 0.0, 0.0),
        (0.0, -2e-3, 0.0),
        (0.0, 0.0, 1e-3),
        (5e-4, 7e-4, -2e-3),
    ] {
        let r = rigid(&xy, tx, ty, rot);
        let (f, stored) = apply(&z8, &r);
        let fmax = f.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            fmax <= 1e-12 * fscale,
            "rigid ({tx}, {ty}, {rot}): force {fmax:e} vs scale {fscale:e}"
        );
        let mut d = DMatrix::zeros(16, 1);
        for i in 0..8 {
            d[8 + i] = r[i];
        }
        let energy = 0.5 * (d.transpose() * &k * &d)[0];
        let e_scale = {
            let mut dd = DMatrix::zeros(16, 1);
            for i in 0..8 {
                dd[8 + i] = def[i];
            }
            0.5 * (dd.transpose() * &k * &dd)[0]
        };
        assert!(
            energy.abs() <= 1e-12 * e_scale && stored.abs() <= 1e-12 * e_scale,
            "{energy:e} {stored:e}"
        );
        // And ME1 moving rigidly while ME2 deforms: ME1 still feels nothing.
        let (f, _) = apply(&r, &def);
        assert!(f[..8].iter().all(|x| x.abs() <= 1e-12 * fscale));
    }
    // Two bodies: 6 zero-energy modes (the uncut element: 3).
    let count_zero = |m: &DMatrix<f64>| {
        let ev = m.clone().symmetric_eigenvalues();
        let max = ev.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        (
            ev.iter().filter(|x| x.abs() <= 1e-10 * max).count(),
            ev.iter().filter(|&&x| x > 1e-6 * max).count(),
        )
    };
    let (z, p) = count_zero(&k);
    assert_eq!((z, p), (6, 10), "cut element with zero crack stiffness");
    let (k0, _, _) = ply_k(&xy, &GAUSS_2X2, &z8);
    assert_eq!(count_zero(&k0), (3, 5), "uncut element");
    // With a stiff crack the two bodies are one again: 3 zero modes.
    let (ks, _) = seg_k(&c, &Elastic(1e7), &[0.0; 16], &virgin);
    assert_eq!(count_zero(&(block_diag(&k1, &k2) + ks)).0, 3);
}

#[test]
fn stiff_crack_reproduces_uncut_element() {
    let xy = PARA;
    let c = cut(&xy, 3);
    let z8 = [0.0; 8];
    let (k1, _, _) = ply_k(&xy, &c.pts[0], &z8);
    let (k2, _, _) = ply_k(&xy, &c.pts[1], &z8);
    let (k0, _, _) = ply_k(&xy, &GAUSS_2X2, &z8);
    let kb = block_diag(&k1, &k2);
    let virgin = vec![CohesivePoint::default(); c.seg.len()];
    let t = tie();
    // The Yang–Cox law on its rising branch (virgin state, small opening) is the elastic law.
    let yc = YangCoxLaw::with_shear(
        ModeLaw::triangular(120.0, 0.25, 1e7),
        ModeLaw::triangular(80.0, 0.9, 1e7),
    );
    let mut u_small = [0.0; 16];
    for (i, x) in u_small.iter_mut().enumerate().skip(8) {
        *x = 1e-7 * (1.0 + 0.1 * i as f64);
    }
    let (k_yc, _) = seg_k(&c, &yc, &u_small, &virgin);
    let (k_el, _) = seg_k(&c, &Elastic(1e7), &u_small, &virgin);
    assert!(rel(&k_yc, &k_el) <= 1e-14);
    // Exact: d1 = d2 removes the crack terms.
    for kc in [1e3, 1e7, 1e12] {
        let (ks, _) = seg_k(&c, &Elastic(kc), &[0.0; 16], &virgin);
        // Structure [Kc, −Kc; −Kc, Kc].
        let a = ks.view((0, 0), (8, 8)).into_owned();
        assert!(rel(&ks.view((8, 8), (8, 8)).into_owned(), &a) <= 1e-15);
        assert!(rel(&(-ks.view((0, 8), (8, 8)).into_owned()), &a) <= 1e-15);
        let kt = t.transpose() * (&kb + &ks) * &t;
        let e = (&kt - &k0).norm() / k0.norm();
        // Round-off of the cancellation Kc − Kc − Kc + Kc grows with ‖Kc‖/‖K0‖.
        let tol = 1e-10 * (ks.norm() / k0.norm()).max(1.0);
        eprintln!("Kc = {kc:.0e}: |T'KT − K0|/|K0| = {e:.3e} (tolerance {tol:.1e})");
        assert!(e <= tol, "Kc = {kc:e}: {e:e}");
    }
    // Condensation of the ghost dofs. The limit Kc → ∞ (derived in the header): K∞ = K0 − G H⁻¹ Gᵀ.
    // Jump constraint at the segment points: A (6×8 on the jump j = d2 − d1, node-interleaved).
    let mut a = DMatrix::zeros(2 * c.seg.len(), 8);
    for (g, pt) in c.seg.iter().enumerate() {
        let n = afem::element::shape(pt[0], pt[1]);
        for node in 0..4 {
            for comp in 0..2 {
                a[(2 * g + comp, 2 * node + comp)] = n[node];
            }
        }
    }
    let svd = a.clone().svd(false, false);
    let smax = svd.singular_values.max();
    let rank = svd.singular_values.iter().filter(|&&s| s > 1e-10 * smax).count();
    assert_eq!(rank, 6, "3 points × 2 components pin the jump on the line");
    // Null space of A (full V from the SVD of Aᵀ A).
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let null: Vec<usize> = (0..8)
        .filter(|&i| eig.eigenvalues[i].abs() <= 1e-10 * smax * smax)
        .collect();
    assert_eq!(null.len(), 2);
    // The free jump fields are the signed distance to the crack line, one per component.
    let cen = polygon_centroid(&xy);
    let s_node: Vec<f64> = (0..4)
        .map(|n| (xy[n][0] - cen[0]) * c.normal[0] + (xy[n][1] - cen[1]) * c.normal[1])
        .collect();
    for comp in 0..2 {
        let mut v = DMatrix::zeros(8, 1);
        for n in 0..4 {
            v[2 * n + comp] = s_node[n];
        }
        assert!(
            (&a * &v).norm() <= 1e-12 * v.norm(),
            "kink mode in the null space of the jump"
        );
    }
    // Kink modes in ME dofs: ghosts move so that j = z, physical dofs fixed.
    let mut m = DMatrix::zeros(16, 2);
    for (col, &i) in null.iter().enumerate() {
        let z = eig.eigenvectors.column(i);
        for node in 0..4 {
            for comp in 0..2 {
                let j = z[2 * node + comp];
                if c.side[node] < 0 {
                    m[(8 + 2 * node + comp, col)] = j; // ghost in ME2: d2 = p + j
                } else {
                    m[(2 * node + comp, col)] = -j; // ghost in ME1: d1 = p − j
                }
            }
        }
    }
    let g = t.transpose() * &kb * &m;
    let h = m.transpose() * &kb * &m;
    let k_inf = &k0 - &g * h.clone().lu().try_inverse().expect("H") * g.transpose();
    let gap = (&k0 - &k_inf).norm() / k0.norm();
    let ev = (&k0 - &k_inf).symmetric_eigenvalues();
    let evmax = ev.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(ev.iter().all(|&x| x >= -1e-10 * k0.norm()), "K0 − K∞ is PSD: {ev}");
    assert!(ev.iter().filter(|&&x| x > 1e-10 * evmax.max(1e-300)).count() <= 2);
    eprintln!(
        "bonded-crack limit: |K∞ − K0|/|K0| = {gap:.4e} (eigenvalues of K0 − K∞: {:?})",
        ev.as_slice()
    );
    // Trend of the condensed stiffness: K_cond → K∞ like 1/Kc; the distance to K0 tends to the gap.
    let mut prev: Option<f64> = None;
    let mut e_at = std::collections::BTreeMap::new();
    for (i, kc) in [1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11].into_iter().enumerate() {
        let (ks, _) = seg_k(&c, &Elastic(kc), &[0.0; 16], &virgin);
        let kcond = condense(&(&kb + &ks), &c.side);
        let e_inf = (&kcond - &k_inf).norm() / k0.norm();
        let e_0 = (&kcond - &k0).norm() / k0.norm();
        eprintln!(
            "Kc = {kc:.0e}: |Kcond − K∞|/|K0| = {e_inf:.3e}, |Kcond − K0|/|K0| = {e_0:.3e}, Kc·err = {:.3e}",
            kc * e_inf
        );
        // Physical rigid modes survive the condensation.
        for (tx, ty, rot) in [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)] {
            let r = DMatrix::from_row_slice(8, 1, &rigid(&xy, tx, ty, rot));
            assert!((&kcond * &r).norm() <= 1e-8 * kcond.norm() * r.norm());
        }
        if kc >= 1e7 {
            if let Some(p) = prev {
                let ratio = (kc * e_inf) / p;
                assert!(
                    (0.9..=1.1).contains(&ratio),
                    "1/Kc convergence to K∞ at Kc = {kc:e}: ratio {ratio}"
                );
            }
        }
        if kc >= 1e7 {
            prev = Some(kc * e_inf);
        }
        e_at.insert(i, (e_inf, e_0));
    }
    assert!(e_at[&4].0 <= 1e-4, "Kc = 1e9: {:e}", e_at[&4].0);
    assert!(
        (e_at[&6].1 - gap).abs() <= 1e-5,
        "the distance to K0 tends to the derived gap"
    );
}

#[test]
fn crack_segment_tangent_softening_fd() {
    let xy = PARA;
    let c = cut(&xy, 3);
    let law = YangCoxLaw::with_shear(
        ModeLaw::triangular(120.0, 0.25, 1e6),
        ModeLaw::triangular(80.0, 0.9, 1e6),
    );
    let (d1n, d3n) = (law.modes[0].delta1(), law.modes[0].delta3());
    let (d1s, d3s) = (law.modes[1].delta1(), law.modes[1].delta3());
    // ME1 fixed at a rigid motion, ME2 displaced so that the jump at the three points is on the
    // softening branch in both modes, varying along the segment, with negative sliding.
    let mut u = [0.0; 16];
    let r1 = rigid(&xy, 2e-4, -1e-4, 1e-4);
    u[..8].copy_from_slice(&r1);
    for node in 0..4 {
        let sn = 1.0e-3 + 2e-4 * node as f64; // opening
        let ss = -2.0e-3 - 5e-4 * node as f64; // sliding (negative)
        for i in 0..2 {
            u[8 + 2 * node + i] = r1[2 * node + i] + sn * c.normal[i] + ss * c.tangent[i];
        }
    }
    // Committed: virgin at points 0 and 2, a smaller history at point 1 (still loading).
    let mut committed = vec![CohesivePoint::default(); c.seg.len()];
    committed[1].max_separation = [0.5e-3, 1.0e-3, 0.0];
    // Check the branch at every point.
    let n = c.seg.len();
    let mut trial = vec![CohesivePoint::default(); n];
    let mut out = vec![SegmentPointOut::default(); n];
    let mut k = DMatrix::zeros(16, 16);
    let mut f = vec![0.0; 16];
    crack_segment(
        &u,
        c.normal,
        c.tangent,
        T,
        &c.seg,
        &law,
        Default::default(),
        &committed,
        &mut trial,
        &mut out,
        Some(&mut k),
        &mut f,
    );
    for o in &out {
        let (dn, ds) = (o.separation[0], o.separation[1].abs());
        assert!(dn > 2.0 * d1n && dn < 0.8 * d3n, "mode I softening: {dn}");
        assert!(ds > 2.0 * d1s && ds < 0.8 * d3s, "mode II softening: {ds}");
        assert!(o.separation[1] < 0.0 && o.damage < 0.9, "{o:?}");
    }
    let kmax = k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let h = 1e-9;
    let mut worst = 0.0f64;
    for j in 0..16 {
        let mut up = u;
        let mut dn = u;
        up[j] += h;
        dn[j] -= h;
        let (_, fp) = seg_k(&c, &law, &up, &committed);
        let (_, fm) = seg_k(&c, &law, &dn, &committed);
        for i in 0..16 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            worst = worst.max((fd - k[(i, j)]).abs() / kmax);
        }
    }
    eprintln!("segment tangent vs FD on softening: worst {worst:.3e} of max |K| = {kmax:.3e}");
    assert!(worst <= 1e-5, "{worst:e}");
    // Negative entries on the diagonal: the tangent really is the softening one.
    assert!((0..16).any(|i| k[(i, i)] < 0.0));
}
