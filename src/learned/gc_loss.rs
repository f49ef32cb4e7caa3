//! The Gröbner-basis Corrector's residuals in tch tensors (paper section 3.4, eqs. 16-25),
//! batched and differentiable with respect to the cameras, for training: the same quantities
//! as [`crate::gc`] computes in f64 (checked against it to 1e-6 relative in the tests).
//!
//! Conventions, as in [`crate::gc`]: normalized cameras `P̃ = N P` and points `m̃ = N m`
//! ([`crate::gc::view`]); `F` with `x2ᵀ F x1 = 0` from the 4x4 minors of eq. 7; `T_i^{qr}` of
//! eq. 17; `Q^{pqrs} = det[a_p; b_q; c_r; d_s]` (H&Z's sign, see
//! [`crate::geometry::quadrifocal`]). Every tensor of cameras is `[B, C, 3, 4]`, every tensor
//! of points `[B, C, N, 3]` (`N` joints, frames flattened into joints), every mask `[B, C, N]`
//! with 1 where camera `c` saw joint `n` and 0 elsewhere. A joint term of a subset counts with
//! the product of its cameras' masks (the f64 code's "seen by every camera of the subset").
//!
//! Degenerate subsets (a vanishing `F`, `T` or `Q`) are skipped by the f64 code; here their
//! norms are floored at [`NORM_FLOOR`] so that the loss stays finite, which changes nothing
//! for a non-degenerate subset.
//!
//! # Example
//!
//! On exact projections every term of `L_GC` vanishes, and the tensors agree with the f64
//! geometry of the crate:
//!
//! ```
//! use gcpose::gc::view::{ImageNormalization, NormalizedCamera};
//! use gcpose::learned::gc_loss::{
//!     GcParts, GcTerms, NORM_FLOOR, cross_matrix, every_subset, fundamental, gb2_residuals, gb3_residuals, gb4_residuals,
//!     gc_loss, normalization, normalized_points, projection, quadrifocal, sampson_squared, tensor_from_matrix, trifocal,
//! };
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//! use tch::Tensor;
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let points: Vec<Vector3<f64>> = (0..5).map(|j| Vector3::new(0.2 * (j as f64).sin(), 0.1 * j as f64, 0.4 + 0.3 * j as f64)).collect();
//! // Normalized cameras [1, 4, 3, 4] and points [1, 4, 5, 3].
//! let cams: Vec<Tensor> = rig.cameras.iter().map(|c| tensor_from_matrix(&NormalizedCamera::from_camera(c).unwrap().p)).collect();
//! let p = Tensor::stack(&cams, 0).unsqueeze(0);
//! let px: Vec<f64> = rig.cameras.iter().flat_map(|c| points.iter().flat_map(|x| { let u = c.project(x); [u.x, u.y] })).collect();
//! let sizes = Tensor::from_slice(&[1000.0f64; 8]).view([1, 4, 2]);
//! let n = normalization(&sizes); // [1, 4, 3, 3]
//! let nm = tensor_from_matrix(&ImageNormalization::from_image_size([1000.0, 1000.0])?.matrix());
//! assert!((n.get(0).get(2) - &nm).abs().max().double_value(&[]) < 1e-15);
//! let m = normalized_points(&n, &Tensor::from_slice(&px).view([1, 4, 5, 2]));
//! let mask = Tensor::ones([1, 4, 5], (tch::Kind::Double, tch::Device::Cpu));
//!
//! let parts: GcParts = gc_loss(&p, &m, &mask, &GcTerms { sampson: 1.0, ..GcTerms::default() }, 0);
//! assert!(parts.total.double_value(&[0]) < 1e-20 && parts.gb4.double_value(&[0]) < 1e-20);
//! // One pixel 5 px off: every family sees it.
//! let mut off = px.clone();
//! off[(1 * 5 + 3) * 2] += 5.0; // camera 1, joint 3, 5 px in x
//! let m_off = normalized_points(&n, &Tensor::from_slice(&off).view([1, 4, 5, 2]));
//! let parts_off = gc_loss(&p, &m_off, &mask, &GcTerms::default(), 0);
//! assert!(parts_off.gb2.double_value(&[0]) > 1e-12 && parts_off.gb3.double_value(&[0]) > 1e-12);
//! assert_eq!(gc_loss(&p, &m_off, &mask, &GcTerms::none(), 0).total.double_value(&[0]), 0.0);
//!
//! // The families one subset at a time ([B, 3, 4] cameras, [B, N, 3] points).
//! let (pc, mc) = (|i: i64| p.select(1, i), |i: i64| m.select(1, i));
//! let (r, det) = gb2_residuals(&pc(0), &pc(1), &mc(0), &mc(1));
//! assert!(r.abs().max().double_value(&[]) < 1e-12 && det.abs().double_value(&[0]) < 1e-12);
//! assert!(sampson_squared(&pc(0), &pc(1), &mc(0), &mc(1)).max().double_value(&[]) < 1e-20);
//! assert!(gb3_residuals([&pc(0), &pc(1), &pc(2)], [&mc(0), &mc(1), &mc(2)]).abs().max().double_value(&[]) < 1e-12);
//! assert!(gb4_residuals([&pc(0), &pc(1), &pc(2), &pc(3)], [&mc(0), &mc(1), &mc(2), &mc(3)]).abs().max().double_value(&[]) < 1e-12);
//! // F, T and Q as the f64 code builds them (each divided by a norm of at least NORM_FLOOR).
//! let pm: Vec<_> = rig.cameras.iter().map(|c| NormalizedCamera::from_camera(c).unwrap().p).collect();
//! let f64_f = gcpose::geometry::fundamental::from_projections(&pm[0], &pm[1]);
//! assert!((fundamental(&pc(0), &pc(1)).get(0) - tensor_from_matrix(&f64_f)).abs().max().double_value(&[]) < 1e-12);
//! let t = gcpose::geometry::trifocal::from_projections(&pm[0], &pm[1], &pm[2]);
//! assert!((trifocal(&pc(0), &pc(1), &pc(2)).get(0).get(1) - tensor_from_matrix(&t[1])).abs().max().double_value(&[]) < 1e-12);
//! let q = gcpose::geometry::quadrifocal::from_projections([&pm[0], &pm[1], &pm[2], &pm[3]]);
//! let qt = quadrifocal([&pc(0), &pc(1), &pc(2), &pc(3)]);
//! assert!((qt.square().sum(tch::Kind::Double).double_value(&[]).sqrt() - q.norm()).abs() < 1e-12 * q.norm().max(NORM_FLOOR));
//! // K [R | t], and [m]x v = m x v.
//! let c = &rig.cameras[2];
//! let k = tensor_from_matrix(&c.intrinsics.matrix()).view([1, 1, 3, 3]);
//! let (rr, tt) = (tensor_from_matrix(&c.pose.r).view([1, 1, 3, 3]), Tensor::from_slice(c.pose.t.as_slice()).view([1, 1, 3]));
//! assert!((projection(&k, &rr, &tt).view([3, 4]) - tensor_from_matrix(&c.projection_matrix())).abs().max().double_value(&[]) < 1e-9);
//! let a = Vector3::new(0.3, -1.0, 2.0);
//! let kv = cross_matrix(&Tensor::from_slice(a.as_slice())).matmul(&Tensor::from_slice(&[1.0, 2.0, 3.0]));
//! let want = a.cross(&Vector3::new(1.0, 2.0, 3.0));
//! assert!((0..3).all(|i| (kv.double_value(&[i as i64]) - want[i]).abs() < 1e-12));
//! assert_eq!((every_subset(4, 2).len(), every_subset(4, 3).len(), every_subset(4, 4).len()), (6, 4, 1));
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::gc::corrector::{all_subsets, camera_subsets};
use tch::{Kind, Tensor};

/// Smallest norm of `F`, `T` or `Q` divided by (see the module documentation).
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub const NORM_FLOOR: f64 = 1e-12;

/// `[m]×` of a tensor of vectors `[..., 3]`: `[..., 3, 3]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn cross_matrix(m: &Tensor) -> Tensor {
    let x = m.select(-1, 0);
    let y = m.select(-1, 1);
    let z = m.select(-1, 2);
    let o = x.zeros_like();
    let rows = [
        Tensor::stack(&[&o, &(-&z), &y], -1),
        Tensor::stack(&[&z, &o, &(-&x)], -1),
        Tensor::stack(&[&(-&y), &x, &o], -1),
    ];
    Tensor::stack(&rows, -2)
}

/// `P = K [R | t]`: `k` `[B, C, 3, 3]`, `r` `[B, C, 3, 3]`, `t` `[B, C, 3]` to `[B, C, 3, 4]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn projection(k: &Tensor, r: &Tensor, t: &Tensor) -> Tensor {
    let rt = Tensor::cat(&[r, &t.unsqueeze(-1)], -1); // [B, C, 3, 4]
    k.matmul(&rt)
}

/// The normalization `N = [s 0 -s w/2; 0 s -s h/2; 0 0 1]`, `s = 2 / max(w, h)`, of image
/// sizes `[..., 2]` (w, h): `[..., 3, 3]` ([`crate::gc::view::ImageNormalization`]).
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn normalization(size: &Tensor) -> Tensor {
    let w = size.select(-1, 0);
    let h = size.select(-1, 1);
    let s: Tensor = 2.0 / w.maximum(&h);
    let o = s.zeros_like();
    let one = s.ones_like();
    let rows = [
        Tensor::stack(&[&s, &o, &(-&s * &w / 2.0)], -1),
        Tensor::stack(&[&o, &s, &(-&s * &h / 2.0)], -1),
        Tensor::stack(&[&o, &o, &one], -1),
    ];
    Tensor::stack(&rows, -2)
}

/// Normalized homogeneous points `m̃ = N (u, v, 1)`: `n` `[B, C, 3, 3]`, pixels `[B, C, N, 2]`
/// to `[B, C, N, 3]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn normalized_points(n: &Tensor, pixels: &Tensor) -> Tensor {
    let h = Tensor::cat(
        &[pixels, &pixels.select(-1, 0).ones_like().unsqueeze(-1)],
        -1,
    );
    h.matmul(&n.transpose(-1, -2))
}

/// Camera `c` of a `[B, C, ...]` tensor: `[B, ...]`.
fn cam(x: &Tensor, c: usize) -> Tensor {
    x.select(1, c as i64)
}

/// The rows of `p` `[B, 3, 4]` other than `i` for `i = 0, 1, 2`, in increasing order:
/// `[B, 3, 2, 4]`.
fn other_rows(p: &Tensor) -> Tensor {
    let idx = Tensor::from_slice(&[1i64, 2, 0, 2, 0, 1]).to_device(p.device());
    let b = p.size()[0];
    p.index_select(1, &idx).reshape([b, 3, 2, 4])
}

/// `F` of the pair (`p1`, `p2`), `[B, 3, 4]` each, from the 4x4 minors (eq. 7):
/// `F[b][a] = (-1)^(a+b) det[P1 without row a; P2 without row b]`; `[B, 3, 3]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn fundamental(p1: &Tensor, p2: &Tensor) -> Tensor {
    let b = p1.size()[0];
    let r1 = other_rows(p1).unsqueeze(2).expand([b, 3, 3, 2, 4], false);
    let r2 = other_rows(p2).unsqueeze(1).expand([b, 3, 3, 2, 4], false);
    let m = Tensor::cat(&[r1, r2], -2); // [B, 3 (a), 3 (b), 4, 4]
    let sign = Tensor::from_slice(&[1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
        .to_kind(p1.kind())
        .to_device(p1.device())
        .view([1, 3, 3]);
    (Tensor::linalg_det(&m) * sign).transpose(-1, -2)
}

/// The trifocal tensor (eq. 17) of three cameras `[B, 3, 4]`: `[B, 3 (i), 3 (q), 3 (r)]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn trifocal(p1: &Tensor, p2: &Tensor, p3: &Tensor) -> Tensor {
    let b = p1.size()[0];
    let top = other_rows(p1)
        .view([b, 3, 1, 1, 2, 4])
        .expand([b, 3, 3, 3, 2, 4], false);
    let q = p2
        .reshape([b, 1, 3, 1, 1, 4])
        .expand([b, 3, 3, 3, 1, 4], false);
    let r = p3
        .reshape([b, 1, 1, 3, 1, 4])
        .expand([b, 3, 3, 3, 1, 4], false);
    let m = Tensor::cat(&[top, q, r], -2); // [B, 3, 3, 3, 4, 4]
    let sign = Tensor::from_slice(&[1.0, -1.0, 1.0])
        .to_kind(p1.kind())
        .to_device(p1.device())
        .view([1, 3, 1, 1]);
    Tensor::linalg_det(&m) * sign
}

/// The quadrifocal tensor (eq. 21, H&Z's sign) of four cameras `[B, 3, 4]`:
/// `[B, 3, 3, 3, 3]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn quadrifocal(p: [&Tensor; 4]) -> Tensor {
    let b = p[0].size()[0];
    let full = [b, 3, 3, 3, 3, 1, 4];
    let rows: Vec<Tensor> = (0..4)
        .map(|k| {
            let mut shape = vec![b, 1, 1, 1, 1, 1, 4];
            shape[1 + k] = 3;
            p[k].reshape(shape.as_slice()).expand(full, false)
        })
        .collect();
    Tensor::linalg_det(&Tensor::cat(&rows, -2)) // [B, 3, 3, 3, 3]
}

/// GB-2 of one pair (eq. 16): the per joint residuals `r(j) = m̃2ᵀ F m̃1 / ||F||_F`
/// `[B, N]` and `r_det = det F / ||F||_F³` `[B]`, from cameras `[B, 3, 4]` and points
/// `[B, N, 3]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn gb2_residuals(p1: &Tensor, p2: &Tensor, m1: &Tensor, m2: &Tensor) -> (Tensor, Tensor) {
    let f = fundamental(p1, p2);
    let norm = f
        .square()
        .sum_dim_intlist([-1i64, -2].as_slice(), false, None)
        .sqrt()
        .clamp_min(NORM_FLOOR);
    let fm1 = m1.matmul(&f.transpose(-1, -2)); // [B, N, 3]: (F m1)ᵀ
    let r = (fm1 * m2).sum_dim_intlist([-1i64].as_slice(), false, None) / norm.unsqueeze(-1);
    let det = Tensor::linalg_det(&f) / norm.pow_tensor_scalar(3);
    (r, det)
}

/// The squared Sampson distance of each joint to the pair's `F` in normalized coordinates,
/// `(m2ᵀ F m1)² / ((F m1)₁² + (F m1)₂² + (Fᵀ m2)₁² + (Fᵀ m2)₂²)`: `[B, N]` (the GC
/// ablation's "Sampson" row; [`crate::geometry::fundamental::sampson_squared`] in f64).
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn sampson_squared(p1: &Tensor, p2: &Tensor, m1: &Tensor, m2: &Tensor) -> Tensor {
    let f = fundamental(p1, p2);
    let fm1 = m1.matmul(&f.transpose(-1, -2)); // [B, N, 3]
    let ftm2 = m2.matmul(&f); // [B, N, 3]: (Fᵀ m2)ᵀ
    let e = (&fm1 * m2).sum_dim_intlist([-1i64].as_slice(), false, None);
    let d = fm1
        .narrow(-1, 0, 2)
        .square()
        .sum_dim_intlist([-1i64].as_slice(), false, None)
        + ftm2
            .narrow(-1, 0, 2)
            .square()
            .sum_dim_intlist([-1i64].as_slice(), false, None);
    e.square() / d.clamp_min(NORM_FLOOR)
}

/// GB-3 of one triple (eq. 20): `R3(j) = [m̃2]× (Σ_i m̃1^i T_i) [m̃3]× / (2 ||T||_F)`
/// flattened row-major (`3 s + t`, as [`crate::gc::trilinear::Gb3::residuals`]): `[B, N, 9]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn gb3_residuals(p: [&Tensor; 3], m: [&Tensor; 3]) -> Tensor {
    let t = trifocal(p[0], p[1], p[2]); // [B, 3, 3, 3]
    let (b, n) = (m[0].size()[0], m[0].size()[1]);
    let eta: Tensor = 2.0
        * t.square()
            .sum_dim_intlist([1i64, 2, 3].as_slice(), false, None)
            .sqrt()
            .clamp_min(NORM_FLOOR);
    // S(j) = Σ_i m1^i T_i: [B, N, 3, 3].
    let s = m[0].matmul(&t.reshape([b, 3, 9])).reshape([b, n, 3, 3]);
    let r = cross_matrix(m[1]).matmul(&s).matmul(&cross_matrix(m[2])); // [B, N, 3, 3]
    r.reshape([b, n, 9]) / eta.view([b, 1, 1])
}

/// GB-4 of one quadruple (eq. 24): `R4(j)_{wxyz} = Σ Q^{pqrs} [m̃1]×_{wp} [m̃2]×_{xq}
/// [m̃3]×_{yr} [m̃4]×_{zs} / (4 ||Q||_F)` at index `27 w + 9 x + 3 y + z` (as
/// [`crate::gc::quadrilinear::Gb4::residuals`]): `[B, N, 81]`.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn gb4_residuals(p: [&Tensor; 4], m: [&Tensor; 4]) -> Tensor {
    let q = quadrifocal(p); // [B, 3, 3, 3, 3]
    let (b, n) = (m[0].size()[0], m[0].size()[1]);
    let eta: Tensor = 4.0
        * q.square()
            .sum_dim_intlist([1i64, 2, 3, 4].as_slice(), false, None)
            .sqrt()
            .clamp_min(NORM_FLOOR);
    let h: Vec<Tensor> = m.iter().map(|x| cross_matrix(x)).collect();
    let r = Tensor::einsum(
        "bpqrs,bnwp,bnxq,bnyr,bnzs->bnwxyz",
        &[&q, &h[0], &h[1], &h[2], &h[3]],
        None::<&[i64]>,
    );
    r.reshape([b, n, 81]) / eta.view([b, 1, 1])
}

/// Which terms enter the training loss `L_GC` (eq. 25), with their weights: the settings of
/// the paper's GC ablation (rows a-i: pose only, Sampson, GB-2, GB-3, GB-4 and their sums).
///
/// Example: [the module's](crate::learned::gc_loss#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GcTerms {
    /// Weight of GB-2 over pairs (eq. 16). Default 1.
    pub gb2: f64,
    /// Weight of GB-3 over triples (eq. 20). Default 1.
    pub gb3: f64,
    /// Weight of GB-4 over quadruples (eq. 24). Default 1.
    pub gb4: f64,
    /// Weight of the squared Sampson distance over pairs (the classical baseline). Default 0.
    pub sampson: f64,
    /// The stabilizing `ε` of eq. 16, added once per pair. Default 0.
    pub epsilon: f64,
    /// Rigs with at most this many cameras use every subset; larger ones a seeded sample of
    /// [`GcTerms::sample_size`] subsets per family ([`camera_subsets`]). Default 6.
    pub exhaustive_up_to: usize,
    /// Subsets per family on larger rigs. Default 32.
    pub sample_size: usize,
}

impl Default for GcTerms {
    fn default() -> Self {
        Self {
            gb2: 1.0,
            gb3: 1.0,
            gb4: 1.0,
            sampson: 0.0,
            epsilon: 0.0,
            exhaustive_up_to: 6,
            sample_size: 32,
        }
    }
}

impl GcTerms {
    /// No geometric term: the "pose only" row.
    ///
    /// Example: [the module's](crate::learned::gc_loss#example).
    pub fn none() -> Self {
        Self {
            gb2: 0.0,
            gb3: 0.0,
            gb4: 0.0,
            ..Self::default()
        }
    }
}

/// The parts of `L_GC` for a batch, each `[B]`: unweighted sums over subsets and joints.
///
/// Example: [the module's](crate::learned::gc_loss#example).
#[derive(Debug)]
pub struct GcParts {
    /// `Σ_pairs (Σ_j r(j)² + r_det² + ε)` (the pair term only for pairs with a seen joint).
    pub gb2: Tensor,
    /// `Σ_triples Σ_j ||R3(j)||²`.
    pub gb3: Tensor,
    /// `Σ_quadruples Σ_j ||R4(j)||²`.
    pub gb4: Tensor,
    /// `Σ_pairs Σ_j sampson²`.
    pub sampson: Tensor,
    /// `L_GC = Σ_k w_k part_k` over the parts with a non-zero weight.
    pub total: Tensor,
}

/// `L_GC` (eq. 25) of a batch: normalized cameras `p` `[B, C, 3, 4]`, normalized points `m`
/// `[B, C, N, 3]`, mask `[B, C, N]`. The subsets are every pair, triple and quadruple for
/// `C <= terms.exhaustive_up_to`, else `terms.sample_size` of each drawn with `seed`. Parts
/// whose weight is 0 are not computed (their entry is 0).
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn gc_loss(p: &Tensor, m: &Tensor, mask: &Tensor, terms: &GcTerms, seed: u64) -> GcParts {
    let (b, c) = (p.size()[0], p.size()[1] as usize);
    let zero = Tensor::zeros([b], (p.kind(), p.device()));
    let subsets = |k: usize| -> Vec<Vec<usize>> {
        let e = terms.exhaustive_up_to;
        let n = terms.sample_size;
        match k {
            2 => camera_subsets::<2>(c, e, n, seed)
                .iter()
                .map(|s| s.to_vec())
                .collect(),
            3 => camera_subsets::<3>(c, e, n, seed)
                .iter()
                .map(|s| s.to_vec())
                .collect(),
            _ => camera_subsets::<4>(c, e, n, seed)
                .iter()
                .map(|s| s.to_vec())
                .collect(),
        }
    };
    let seen = |s: &[usize]| {
        s.iter()
            .map(|&i| cam(mask, i))
            .reduce(|a, b| a * b)
            .expect("non-empty subset")
    };
    let sum_n = |x: Tensor| x.sum_dim_intlist([-1i64].as_slice(), false, None);
    let mut gb2 = zero.copy();
    let mut sampson = zero.copy();
    if terms.gb2 != 0.0 || terms.sampson != 0.0 {
        for s in subsets(2) {
            let w = seen(&s); // [B, N]
            let (p1, p2, m1, m2) = (cam(p, s[0]), cam(p, s[1]), cam(m, s[0]), cam(m, s[1]));
            if terms.gb2 != 0.0 {
                let (r, det) = gb2_residuals(&p1, &p2, &m1, &m2);
                let any = w.amax([-1i64].as_slice(), false);
                gb2 += sum_n(r.square() * &w) + any * (det.square() + terms.epsilon);
            }
            if terms.sampson != 0.0 {
                sampson += sum_n(sampson_squared(&p1, &p2, &m1, &m2) * &w);
            }
        }
    }
    let mut gb3 = zero.copy();
    if terms.gb3 != 0.0 && c >= 3 {
        for s in subsets(3) {
            let w = seen(&s);
            let ps = [cam(p, s[0]), cam(p, s[1]), cam(p, s[2])];
            let ms = [cam(m, s[0]), cam(m, s[1]), cam(m, s[2])];
            let r = gb3_residuals([&ps[0], &ps[1], &ps[2]], [&ms[0], &ms[1], &ms[2]]);
            gb3 += sum_n(sum_n(r.square()) * &w);
        }
    }
    let mut gb4 = zero.copy();
    if terms.gb4 != 0.0 && c >= 4 {
        for s in subsets(4) {
            let w = seen(&s);
            let ps: Vec<Tensor> = s.iter().map(|&i| cam(p, i)).collect();
            let ms: Vec<Tensor> = s.iter().map(|&i| cam(m, i)).collect();
            let r = gb4_residuals(
                [&ps[0], &ps[1], &ps[2], &ps[3]],
                [&ms[0], &ms[1], &ms[2], &ms[3]],
            );
            gb4 += sum_n(sum_n(r.square()) * &w);
        }
    }
    let total = &gb2 * terms.gb2 + &gb3 * terms.gb3 + &gb4 * terms.gb4 + &sampson * terms.sampson;
    GcParts {
        gb2,
        gb3,
        gb4,
        sampson,
        total,
    }
}

/// Every subset of `k` of `n` cameras (re-exported for callers that evaluate all of them).
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn every_subset(n: usize, k: usize) -> Vec<Vec<usize>> {
    match k {
        2 => all_subsets::<2>(n).iter().map(|s| s.to_vec()).collect(),
        3 => all_subsets::<3>(n).iter().map(|s| s.to_vec()).collect(),
        4 => all_subsets::<4>(n).iter().map(|s| s.to_vec()).collect(),
        _ => Vec::new(),
    }
}

/// A `[rows, cols]` f64 tensor from a nalgebra matrix (row-major), for tests and callers.
///
/// Example: [the module's](crate::learned::gc_loss#example).
pub fn tensor_from_matrix<R: nalgebra::Dim, C: nalgebra::Dim, S>(
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> Tensor
where
    S: nalgebra::RawStorage<f64, R, C>,
{
    let (r, c) = m.shape();
    let v: Vec<f64> = (0..r)
        .flat_map(|i| (0..c).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)])
        .collect();
    Tensor::from_slice(&v)
        .view([r as i64, c as i64])
        .to_kind(Kind::Double)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gc::bilinear::Gb2;
    use crate::gc::corrector::{CorrectorOptions, NormalizedViews, gc_loss as gc_loss_f64};
    use crate::gc::quadrilinear::Gb4;
    use crate::gc::testing::{random_generic_cameras, realistic_rig};
    use crate::gc::trilinear::Gb3;
    use crate::geometry::fundamental;
    use nalgebra::{Matrix3x4, Vector2, Vector3};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    fn stack_cams(p: &[Matrix3x4<f64>]) -> Tensor {
        Tensor::stack(&p.iter().map(tensor_from_matrix).collect::<Vec<_>>(), 0).unsqueeze(0)
    }

    fn point_tensor(m: &[Vector3<f64>]) -> Tensor {
        let v: Vec<f64> = m.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
        Tensor::from_slice(&v).view([1, m.len() as i64, 3])
    }

    fn values(t: &Tensor) -> Vec<f64> {
        Vec::<f64>::try_from(t.flatten(0, -1)).unwrap()
    }

    /// Random generic cameras and random points (a random scene), or a realistic rig and the
    /// exact normalized projections of a person (an exact scene).
    type Scene = (Vec<Matrix3x4<f64>>, Vec<Vec<Vector3<f64>>>);

    fn scenes(seed: u64) -> Vec<Scene> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let random: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
        let pts: Vec<Vec<Vector3<f64>>> = (0..4)
            .map(|_| {
                (0..7)
                    .map(|_| {
                        Vector3::new(
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                            1.0,
                        )
                    })
                    .collect()
            })
            .collect();
        let rig = realistic_rig(4, seed);
        let cloud = crate::gc::testing::person_cloud(7, seed);
        let views: Vec<crate::gc::view::NormalizedCamera> = rig
            .iter()
            .map(|c| crate::gc::view::NormalizedCamera::from_camera(c).unwrap())
            .collect();
        let exact_p: Vec<Matrix3x4<f64>> = views.iter().map(|v| v.p).collect();
        let exact_m: Vec<Vec<Vector3<f64>>> = rig
            .iter()
            .zip(&views)
            .map(|(c, v)| {
                cloud
                    .iter()
                    .map(|x| v.normalization.point(&c.project(x)))
                    .collect()
            })
            .collect();
        vec![(random.to_vec(), pts), (exact_p, exact_m)]
    }

    #[test]
    fn gb2_gb3_gb4_match_the_f64_residuals() {
        for (k, (p, m)) in scenes(0x7c1).into_iter().enumerate() {
            let pt: Vec<Tensor> = p
                .iter()
                .map(|x| tensor_from_matrix(x).unsqueeze(0))
                .collect();
            let mt: Vec<Tensor> = m.iter().map(|x| point_tensor(x)).collect();
            // GB-2 and the Sampson distance.
            let g = Gb2::new(&p[0], &p[1]).unwrap();
            let (r, det) = gb2_residuals(&pt[0], &pt[1], &mt[0], &mt[1]);
            let r = values(&r);
            let f = fundamental::from_projections(&p[0], &p[1]);
            let sam = values(&sampson_squared(&pt[0], &pt[1], &mt[0], &mt[1]));
            for j in 0..7 {
                let want = g.residual(&m[0][j], &m[1][j]);
                assert!(
                    rel(r[j], want) < 1e-6 || (k == 1 && (r[j] - want).abs() < 1e-12),
                    "gb2 {j}: {} vs {want}",
                    r[j]
                );
                if k == 0 {
                    assert!(want.abs() > 1e-3);
                    let s = fundamental::sampson_squared(&f, &m[0][j].xy(), &m[1][j].xy());
                    assert!(rel(sam[j], s) < 1e-6, "sampson {j}: {} vs {s}", sam[j]);
                }
            }
            let d = det.double_value(&[0]);
            assert!(
                (d - g.det_residual()).abs() < 1e-12,
                "{d} vs {}",
                g.det_residual()
            );
            // GB-3.
            let g3 = Gb3::new([&p[0], &p[1], &p[2]]).unwrap();
            let r3 = values(&gb3_residuals(
                [&pt[0], &pt[1], &pt[2]],
                [&mt[0], &mt[1], &mt[2]],
            ));
            // GB-4.
            let g4 = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).unwrap();
            let r4 = values(&gb4_residuals(
                [&pt[0], &pt[1], &pt[2], &pt[3]],
                [&mt[0], &mt[1], &mt[2], &mt[3]],
            ));
            for j in 0..7 {
                let want3 = g3.residuals([&m[0][j], &m[1][j], &m[2][j]]);
                let want4 = g4.residuals([&m[0][j], &m[1][j], &m[2][j], &m[3][j]]);
                for (i, w) in want3.iter().enumerate() {
                    let got = r3[9 * j + i];
                    if k == 0 {
                        assert!(
                            rel(got, *w) < 1e-6 || w.abs() < 1e-14,
                            "gb3 {j},{i}: {got} vs {w}"
                        );
                    } else {
                        // Exact scene: both vanish to rounding.
                        assert!(got.abs() < 1e-12 && w.abs() < 1e-12, "gb3 {got} {w}");
                    }
                }
                for (i, w) in want4.iter().enumerate() {
                    let got = r4[81 * j + i];
                    if k == 0 {
                        assert!(
                            rel(got, *w) < 1e-6 || w.abs() < 1e-14,
                            "gb4 {j},{i}: {got} vs {w}"
                        );
                    } else {
                        assert!(got.abs() < 1e-12 && w.abs() < 1e-12, "gb4 {got} {w}");
                    }
                }
                if k == 0 {
                    assert!(want3.amax() > 1e-3 && want4.amax() > 1e-4);
                }
            }
        }
    }

    #[test]
    fn l_gc_matches_the_f64_corrector_with_missing_joints() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7c2);
        let rig = realistic_rig(5, 3);
        let cloud = crate::gc::testing::person_cloud(9, 3);
        // Noisy pixels, some missing.
        let pixels: Vec<Vec<Option<Vector2<f64>>>> = rig
            .iter()
            .map(|c| {
                cloud
                    .iter()
                    .map(|x| {
                        (rng.random::<f64>() > 0.2).then(|| {
                            c.project(x)
                                + Vector2::new(
                                    rng.random_range(-3.0..3.0),
                                    rng.random_range(-3.0..3.0),
                                )
                        })
                    })
                    .collect()
            })
            .collect();
        let pm: Vec<Matrix3x4<f64>> = rig.iter().map(|c| c.projection_matrix()).collect();
        let sizes: Vec<[f64; 2]> = rig.iter().map(|c| c.image_size).collect();
        let views = NormalizedViews::new(&pm, &sizes, &pixels).unwrap();
        let opts = CorrectorOptions {
            epsilon: 1e-9,
            ..CorrectorOptions::default()
        };
        let want = gc_loss_f64(&views, &opts).unwrap();
        // The same through the tensor path, from pixel cameras and pixels.
        let p = stack_cams(&pm);
        let size = Tensor::from_slice(&sizes.iter().flatten().copied().collect::<Vec<_>>())
            .view([1, 5, 2]);
        let n = normalization(&size);
        let pn = n.matmul(&p);
        let px: Vec<f64> = pixels
            .iter()
            .flatten()
            .flat_map(|x| x.map_or([0.0, 0.0], |v| [v.x, v.y]))
            .collect();
        let mask: Vec<f64> = pixels
            .iter()
            .flatten()
            .map(|x| x.is_some() as u8 as f64)
            .collect();
        let m = normalized_points(&n, &Tensor::from_slice(&px).view([1, 5, 9, 2]));
        let mask = Tensor::from_slice(&mask).view([1, 5, 9]);
        let terms = GcTerms {
            epsilon: 1e-9,
            ..GcTerms::default()
        };
        let got = gc_loss(&pn, &m, &mask, &terms, 0);
        for (name, g, w) in [
            ("gb2", &got.gb2, want.pairs.loss()),
            ("gb3", &got.gb3, want.triples.loss()),
            ("gb4", &got.gb4, want.quadruples.loss()),
            ("total", &got.total, want.total),
        ] {
            let g = g.double_value(&[0]);
            assert!(rel(g, w) < 1e-6, "{name}: {g} vs {w}");
            assert!(w > 0.0);
        }
    }

    #[test]
    fn l_gc_gradient_matches_central_differences() {
        // d L_GC / d (K, R, t) through P = K [R | t], on a noisy realistic scene.
        let rig = realistic_rig(4, 9);
        let cloud = crate::gc::testing::person_cloud(6, 9);
        let mut rng = ChaCha8Rng::seed_from_u64(0x7c3);
        let px: Vec<f64> = rig
            .iter()
            .flat_map(|c| {
                cloud
                    .iter()
                    .map(|x| {
                        c.project(x)
                            + Vector2::new(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0))
                    })
                    .collect::<Vec<_>>()
            })
            .flat_map(|v| [v.x, v.y])
            .collect();
        let sizes: Vec<f64> = rig.iter().flat_map(|c| c.image_size).collect();
        let n = normalization(&Tensor::from_slice(&sizes).view([1, 4, 2]));
        let m = normalized_points(&n, &Tensor::from_slice(&px).view([1, 4, 6, 2]));
        let mask = Tensor::ones([1, 4, 6], (Kind::Double, tch::Device::Cpu));
        let k0 = Tensor::stack(
            &rig.iter()
                .map(|c| tensor_from_matrix(&c.intrinsics.matrix()))
                .collect::<Vec<_>>(),
            0,
        )
        .unsqueeze(0);
        let r0 = Tensor::stack(
            &rig.iter()
                .map(|c| tensor_from_matrix(&c.pose.r))
                .collect::<Vec<_>>(),
            0,
        )
        .unsqueeze(0);
        let t0 = Tensor::stack(
            &rig.iter()
                .map(|c| tensor_from_matrix(&c.pose.t))
                .collect::<Vec<_>>(),
            0,
        )
        .view([1, 4, 3]);
        let terms = GcTerms {
            sampson: 0.5,
            ..GcTerms::default()
        };
        let loss = |k: &Tensor, r: &Tensor, t: &Tensor| {
            let p = n.matmul(&projection(k, r, t));
            gc_loss(&p, &m, &mask, &terms, 0).total.sum(Kind::Double)
        };
        for (which, x0) in [("K", &k0), ("R", &r0), ("t", &t0)] {
            let x = x0.detach().copy().set_requires_grad(true);
            let l = match which {
                "K" => loss(&x, &r0, &t0),
                "R" => loss(&k0, &x, &t0),
                _ => loss(&k0, &r0, &x),
            };
            l.backward();
            let g = values(&x.grad());
            let flat = values(x0);
            let mut worst: f64 = 0.0;
            let scale = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!(scale > 0.0);
            for i in 0..flat.len() {
                let h = 1e-6 * flat[i].abs().max(1.0);
                let eval = |d: f64| {
                    let mut v = flat.clone();
                    v[i] += d;
                    let xt = Tensor::from_slice(&v).view(x0.size().as_slice());
                    let l = match which {
                        "K" => loss(&xt, &r0, &t0),
                        "R" => loss(&k0, &xt, &t0),
                        _ => loss(&k0, &r0, &xt),
                    };
                    l.double_value(&[])
                };
                let fd = (eval(h) - eval(-h)) / (2.0 * h);
                worst = worst.max((fd - g[i]).abs() / scale);
            }
            assert!(
                worst < 1e-5,
                "{which}: worst relative gradient error {worst}"
            );
        }
    }

    #[test]
    fn subsets_are_exhaustive_for_small_rigs() {
        assert_eq!(every_subset(5, 3).len(), 10);
        assert_eq!(every_subset(4, 4), vec![vec![0, 1, 2, 3]]);
    }
}
