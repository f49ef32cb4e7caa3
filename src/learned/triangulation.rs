//! Iskakov's confidence-weighted algebraic triangulation in tch tensors, batched and
//! differentiable (Iskakov et al., "Learnable Triangulation of Human Pose", ICCV 2019, sec.
//! 3.1): the tensor twin of [`crate::triangulation::algebraic`].
//!
//! Per joint and view the two DLT rows `u p3 - p1`, `v p3 - p2` are scaled to unit norm (as
//! [`crate::triangulation::dlt`] does, for invariance to the scale of each `P`) and multiplied
//! by the view's weight; `X` is the eigenvector `h₀` of the smallest eigenvalue `λ₀` of `M =
//! AᵀA` (the right singular vector of `A` of its smallest singular value). A weight of 0
//! removes a view.
//!
//! # The gradient, guarded
//! The eigenvector's derivative is `dh₀ = Σ_{k≥1} v_k (v_kᵀ dM h₀) / (λ₀ - λ_k)`, which
//! libtorch's `linalg_eigh` backward evaluates as written: where the two smallest eigenvalues
//! meet (a joint seen by one weighted view, two views whose rays are parallel, the cameras of
//! an untrained model) it is infinite or NaN, and one such joint makes the whole step's
//! gradient non-finite. Here the eigen-decomposition is taken of `M` detached and the
//! derivative is supplied by the surrogate `h = h₀ + Σ_{k≥1} v_k (v_kᵀ (M - M̄) h₀) / (λ₀ -
//! λ_k)`, `M̄ = M` detached: its value is `h₀` exactly (so the forward pass is the algebraic
//! triangulation, bit for bit) and its derivative is the formula above with each gap `λ_k -
//! λ₀` floored at [`GAP_FLOOR`] times `tr M`. Below that floor the direction of `h₀` is set by
//! f32 round-off anyway (`ε_f32 tr M / gap`), so the floor only removes a derivative that
//! means nothing. Where every gap is above the floor the gradient is the exact one (tested
//! against central differences, as is its finiteness at a degenerate joint).
//!
//! # Example
//!
//! The tensor triangulation gives the f64 one's point, and a view of weight 0 drops out:
//!
//! ```
//! use gcpose::learned::gc_loss::tensor_from_matrix;
//! use gcpose::learned::triangulation::{GAP_FLOOR, triangulate};
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//! use tch::Tensor;
//!
//! let rig = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?;
//! let x = Vector3::new(0.1, -0.2, 1.1);
//! let p = Tensor::stack(&rig.cameras.iter().map(|c| tensor_from_matrix(&c.projection_matrix())).collect::<Vec<_>>(), 0).unsqueeze(0); // [1, 3, 3, 4]
//! let mut px: Vec<f64> = rig.cameras.iter().flat_map(|c| { let u = c.project(&x); [u.x, u.y] }).collect();
//! px[4] += 50.0; // camera 2 off by 50 px
//! let pixels = Tensor::from_slice(&px).view([1, 3, 1, 2]);
//! let weights = Tensor::from_slice(&[1.0, 1.0, 0.0]).view([1, 3, 1]);
//! let got = triangulate(&p, &pixels, &weights); // [1, 1, 3]
//! assert!((0..3).all(|k| (got.double_value(&[0, 0, k as i64]) - x[k]).abs() < 1e-6));
//! // The f64 twin, with the same weights.
//! let cams: Vec<_> = rig.cameras.iter().collect();
//! let px2: Vec<_> = (0..3).map(|c| gcpose::nalgebra::Vector2::new(px[2 * c], px[2 * c + 1])).collect();
//! let want = gcpose::triangulation::algebraic::triangulate_weighted(&cams, &px2, &[1.0, 1.0, 0.0], 0.0)?;
//! assert!((0..3).all(|k| (got.double_value(&[0, 0, k as i64]) - want[k]).abs() < 1e-6));
//! // The gradient stays finite where the two smallest eigenvalues meet (one weighted view):
//! // each gap is floored at GAP_FLOOR times tr M.
//! let w = Tensor::from_slice(&[1.0, 0.0, 0.0]).view([1, 3, 1]).detach().set_requires_grad(true);
//! let y = triangulate(&p, &pixels, &w).sum(tch::Kind::Double);
//! y.backward();
//! assert_eq!(w.grad().isfinite().all().int64_value(&[]), 1);
//! # Ok::<(), gcpose::Error>(())
//! ```

use tch::Tensor;

/// Floor of a DLT row's norm (a row of zeros stays zero instead of becoming NaN).
const ROW_FLOOR: f64 = 1e-12;

/// Triangulated points `[B, N, 3]` from cameras `p` `[B, C, 3, 4]`, pixels `[B, C, N, 2]`
/// (in the coordinates `p` maps to) and weights `[B, C, N]` (Iskakov's confidences; 0 for a
/// missing detection). Joints with fewer than two weighted views get an arbitrary point: mask
/// them out downstream.
///
/// Example: [the module's](crate::learned::triangulation#example).
pub fn triangulate(p: &Tensor, pixels: &Tensor, weights: &Tensor) -> Tensor {
    let s = p.size();
    let (b, c) = (s[0], s[1]);
    let n = pixels.size()[2];
    let p = p.unsqueeze(2); // [B, C, 1, 3, 4]
    let p3 = p.select(-2, 2); // [B, C, 1, 4]
    let rows: Vec<Tensor> = (0..2)
        .map(|r| pixels.select(-1, r).unsqueeze(-1) * &p3 - p.select(-2, r)) // [B, C, N, 4]
        .collect();
    let a = Tensor::stack(&rows, 3); // [B, C, N, 2, 4]
    let norm = a
        .square()
        .sum_dim_intlist([-1i64].as_slice(), true, None)
        .sqrt()
        .clamp_min(ROW_FLOOR);
    let a = a / norm * weights.unsqueeze(-1).unsqueeze(-1);
    let a = a.permute([0, 2, 1, 3, 4]).reshape([b, n, 2 * c, 4]); // [B, N, 2C, 4]
    // Non-finite entries (from cameras a diverging model predicts) become zero rows rather
    // than failing the eigensolver.
    let a = a.nan_to_num(0.0, 0.0, 0.0);
    let ata = a.transpose(-1, -2).matmul(&a); // [B, N, 4, 4]
    let h = smallest_eigenvector(&ata); // [B, N, 4]
    // A point at infinity (w ~ 0) is kept finite, far away on its side: the loss then sees
    // a large but finite error instead of a NaN.
    let w = h.narrow(-1, 3, 1);
    let side = w.ge(0.0).to_kind(w.kind()) * 2.0 - 1.0;
    let w = w.abs().clamp_min(W_FLOOR) * side;
    h.narrow(-1, 0, 3) / w
}

/// The eigenvector of the smallest eigenvalue of the symmetric `m` `[..., 4, 4]`, with the
/// gap-guarded derivative of the module documentation.
fn smallest_eigenvector(m: &Tensor) -> Tensor {
    let m0 = m.detach();
    if !m.requires_grad() {
        return smallest_eigenvector_f64(&m0);
    }
    let (vals, vecs) = m0.linalg_eigh("L"); // ascending eigenvalues, vectors in columns
    let h0 = vecs.select(-1, 0); // [..., 4]
    let trace = m0
        .diagonal(0, -2, -1)
        .sum_dim_intlist([-1i64].as_slice(), true, None); // [..., 1]
    // (A joint no view weights has M = 0: its floor stays positive in f32.)
    let floor = (trace * GAP_FLOOR).clamp_min(1e-20);
    let gap = (&vals - vals.narrow(-1, 0, 1)).maximum(&floor); // [..., 4]
    // 1 / (λ₀ - λ_k) for k >= 1, 0 for k = 0 (the normalization |h| = 1 has no h₀ part).
    let keep = Tensor::from_slice(&[0.0f32, 1.0, 1.0, 1.0]).to_kind(m.kind());
    let inv = -(keep / gap); // [..., 4]
    let dm = m - &m0; // zero, with M's gradient
    let c = vecs
        .transpose(-1, -2)
        .matmul(&dm.matmul(&h0.unsqueeze(-1)))
        .squeeze_dim(-1); // v_kᵀ (M - M̄) h₀, [..., 4]
    &h0 + vecs.matmul(&(c * inv).unsqueeze(-1)).squeeze_dim(-1)
}

/// Floor of an eigenvalue gap `λ_k - λ₀` in the derivative, relative to `tr M` (see the
/// module documentation).
///
/// Example: [the module's](crate::learned::triangulation#example).
pub const GAP_FLOOR: f64 = 1e-5;

/// Smallest `|w|` of the homogeneous solution divided by (a point at `1 / W_FLOOR` of the
/// unit of `X` or nearer).
const W_FLOOR: f64 = 1e-6;

/// Inverse iteration in [`smallest_eigenvector_f64`] stops when the unit vector moves less
/// than this, and hands over to the eigensolver after [`INVERSE_STEPS`] steps.
const INVERSE_TOL: f64 = 1e-12;
/// See [`INVERSE_TOL`].
const INVERSE_STEPS: usize = 8;

/// [`smallest_eigenvector`]'s value without a derivative (inference), in f64 on the CPU: per
/// matrix, inverse iteration on `M` by its [`adjugate`] `det(M) M⁻¹` (the start is its largest
/// column, the one step that needs no start), which converges at the ratio of the two smallest
/// eigenvalues, about the squared reprojection error over the squared triangulation angle;
/// where it does not converge or `M` is singular (a joint fewer than two views weight), the
/// symmetric eigensolver. The batched f32 `eigh` it replaces was half the forward pass of the
/// TTR (4 cameras x 17 joints x 100 frames: 1700 matrices); this is the same vector, to f32
/// rounding (tested), up to sign (which [`triangulate`] does not see).
fn smallest_eigenvector_f64(m: &Tensor) -> Tensor {
    use nalgebra::{Matrix4, Vector4};
    let shape = m.size();
    let batch: i64 = shape[..shape.len() - 2].iter().product();
    let flat = m
        .to_device(tch::Device::Cpu)
        .to_kind(tch::Kind::Double)
        .contiguous()
        .view([batch * 16]);
    let entries = Vec::<f64>::try_from(&flat).unwrap_or_default();
    let mut out: Vec<f64> = Vec::with_capacity(4 * batch as usize);
    for chunk in entries.chunks_exact(16) {
        let mm = Matrix4::from_row_slice(chunk);
        let by_eigensolver = || {
            let e = mm.symmetric_eigen();
            let k = e.eigenvalues.imin();
            Vector4::from(e.eigenvectors.column(k))
        };
        // The adjugate `det(M) M⁻¹` instead of the inverse: the same directions, no
        // factorization, no division (it is 0 where `M` has rank 2 or less).
        let h = Some(adjugate(&mm))
            .filter(|adj| adj.iter().all(|v| v.is_finite()))
            .and_then(|inv| {
                let k = (0..4).max_by(|&a, &b| {
                    inv.column(a)
                        .norm_squared()
                        .total_cmp(&inv.column(b).norm_squared())
                })?;
                let start = inv.column(k);
                // (Finite: the adjugate's entries are.)
                if start.norm() == 0.0 {
                    return None;
                }
                crate::triangulation::dlt::inverse_iteration(
                    start.normalize(),
                    |v| Some(inv * v),
                    INVERSE_TOL,
                    INVERSE_STEPS,
                )
            })
            .unwrap_or_else(by_eigensolver);
        out.extend(h.iter());
    }
    let mut dims = shape[..shape.len() - 2].to_vec();
    dims.push(4);
    Tensor::from_slice(&out)
        .view(dims.as_slice())
        .to_kind(m.kind())
        .to_device(m.device())
}

/// The adjugate `adj(M) = det(M) M⁻¹` of a 4×4 matrix, by Laplace expansion along
/// complementary 2×2 minors: `adj(M)ᵢⱼ = (-1)^(i+j) det(M without row j and column i)`, each
/// 3×3 determinant expanded along its row from the other half of `M` (rows 0 and 1 against
/// the minors of rows 2 and 3, and the reverse), so that twelve 2×2 determinants serve all
/// sixteen entries.
fn adjugate(m: &nalgebra::Matrix4<f64>) -> nalgebra::Matrix4<f64> {
    // The six column pairs of a 2×2 minor; a pair's place among them; the columns but one.
    const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
    const PLACE: [[usize; 4]; 4] = [[0, 0, 1, 2], [0, 0, 3, 4], [1, 3, 0, 5], [2, 4, 5, 0]];
    const OTHERS: [[usize; 3]; 4] = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];
    let minor =
        |r: usize, (i, j): (usize, usize)| m[(r, i)] * m[(r + 1, j)] - m[(r + 1, i)] * m[(r, j)];
    let upper = PAIRS.map(|p| minor(0, p));
    let lower = PAIRS.map(|p| minor(2, p));
    nalgebra::Matrix4::from_fn(|i, j| {
        // Without row j the 3×3 minor keeps one row `r` of j's half and the other half whole.
        let (r, minors) = if j < 2 {
            (1 - j, &lower)
        } else {
            (5 - j, &upper)
        };
        let [k0, k1, k2] = OTHERS[i];
        let det = m[(r, k0)] * minors[PLACE[k1][k2]] - m[(r, k1)] * minors[PLACE[k0][k2]]
            + m[(r, k2)] * minors[PLACE[k0][k1]];
        if (i + j) % 2 == 0 { det } else { -det }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics, Pose};
    use crate::learned::gc_loss::tensor_from_matrix;
    use crate::triangulation::algebraic;
    use nalgebra::{Vector2, Vector3};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use tch::Kind;

    fn rig() -> Vec<Camera> {
        (0..4)
            .map(|i| {
                let a = 0.4 + i as f64 * 1.3;
                let eye = Vector3::new(4.5 * a.cos(), 4.5 * a.sin(), 1.6);
                let pose =
                    Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z()).unwrap();
                Camera::new(
                    format!("c{i}"),
                    Intrinsics::new(1100.0 + 40.0 * i as f64, 520.0, 480.0),
                    pose,
                    [1000.0, 1000.0],
                )
            })
            .collect()
    }

    type Observations = (Vec<Vector3<f64>>, Vec<Vec<Vector2<f64>>>, Vec<Vec<f64>>);

    /// Noisy pixels and confidences of `n` joints; view `c` misses joint `j` when `j % 5 == c`.
    fn observations(cams: &[Camera], n: usize, seed: u64) -> Observations {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts: Vec<Vector3<f64>> = (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.4..0.4),
                    rng.random_range(-0.4..0.4),
                    rng.random_range(0.1..1.9),
                )
            })
            .collect();
        let mut px = Vec::new();
        let mut w = Vec::new();
        for (c, cam) in cams.iter().enumerate() {
            px.push(
                pts.iter()
                    .map(|x| {
                        cam.project(x)
                            + Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))
                    })
                    .collect(),
            );
            w.push(
                (0..n)
                    .map(|j| {
                        if j % 5 == c {
                            0.0
                        } else {
                            rng.random_range(0.2..1.0)
                        }
                    })
                    .collect(),
            );
        }
        (pts, px, w)
    }

    fn tensors(
        cams: &[Camera],
        px: &[Vec<Vector2<f64>>],
        w: &[Vec<f64>],
    ) -> (Tensor, Tensor, Tensor) {
        let c = cams.len() as i64;
        let n = px[0].len() as i64;
        let p = Tensor::stack(
            &cams
                .iter()
                .map(|c| tensor_from_matrix(&c.projection_matrix()))
                .collect::<Vec<_>>(),
            0,
        )
        .unsqueeze(0);
        let flat: Vec<f64> = px.iter().flatten().flat_map(|v| [v.x, v.y]).collect();
        let ws: Vec<f64> = w.iter().flatten().copied().collect();
        (
            p,
            Tensor::from_slice(&flat).view([1, c, n, 2]),
            Tensor::from_slice(&ws).view([1, c, n]),
        )
    }

    #[test]
    fn matches_the_f64_algebraic_triangulation() {
        let cams = rig();
        let (truth, px, w) = observations(&cams, 12, 0x7a1);
        let (p, x, wt) = tensors(&cams, &px, &w);
        let got = Vec::<f64>::try_from(triangulate(&p, &x, &wt).flatten(0, -1)).unwrap();
        let refs: Vec<&Camera> = cams.iter().collect();
        for j in 0..12 {
            let pix: Vec<Vector2<f64>> = px.iter().map(|v| v[j]).collect();
            let conf: Vec<f64> = w.iter().map(|v| v[j]).collect();
            let want = algebraic::triangulate_weighted(&refs, &pix, &conf, 0.0).unwrap();
            let g = Vector3::new(got[3 * j], got[3 * j + 1], got[3 * j + 2]);
            assert!((g - want).norm() < 1e-6 * want.norm(), "{j}: {g} vs {want}");
            // Noise of 3 px moves the point by millimetres, not metres.
            assert!((g - truth[j]).norm() < 0.05);
        }
        // The weights matter: uniform weights give another point.
        let ones = Tensor::ones_like(&wt);
        let plain = Vec::<f64>::try_from(triangulate(&p, &x, &ones).flatten(0, -1)).unwrap();
        assert!((plain[0] - got[0]).abs() + (plain[1] - got[1]).abs() > 1e-7);
    }

    #[test]
    fn gradient_matches_central_differences() {
        let cams = rig();
        let (_, px, w) = observations(&cams, 4, 0x7a2);
        let (p, x, wt) = tensors(&cams, &px, &w);
        // A fixed random linear functional of the points, differentiated w.r.t. pixels,
        // weights and cameras.
        let dir = Tensor::from_slice(&[
            0.3, -1.1, 0.7, 0.2, 0.9, -0.4, 1.3, 0.5, -0.8, 0.1, 0.6, -1.2,
        ])
        .view([1, 4, 3]);
        let f =
            |p: &Tensor, x: &Tensor, w: &Tensor| (triangulate(p, x, w) * &dir).sum(Kind::Double);
        for which in 0..3 {
            let inputs = [&p, &x, &wt];
            let v = inputs[which].detach().copy().set_requires_grad(true);
            let args = |t: &Tensor| -> [Tensor; 3] {
                let mut a = [p.shallow_clone(), x.shallow_clone(), wt.shallow_clone()];
                a[which] = t.shallow_clone();
                a
            };
            let [a0, a1, a2] = args(&v);
            f(&a0, &a1, &a2).backward();
            let g = Vec::<f64>::try_from(v.grad().flatten(0, -1)).unwrap();
            let base = Vec::<f64>::try_from(inputs[which].flatten(0, -1)).unwrap();
            let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            let mut worst: f64 = 0.0;
            for i in (0..base.len()).step_by(3) {
                let h = 1e-6 * base[i].abs().max(1.0);
                let eval = |d: f64| {
                    let mut b = base.clone();
                    b[i] += d;
                    let t = Tensor::from_slice(&b).view(inputs[which].size().as_slice());
                    let [a0, a1, a2] = args(&t);
                    f(&a0, &a1, &a2).double_value(&[])
                };
                let fd = (eval(h) - eval(-h)) / (2.0 * h);
                worst = worst.max((fd - g[i]).abs() / scale);
            }
            assert!(worst < 1e-5, "input {which}: worst relative error {worst}");
        }
    }

    #[test]
    fn gradient_is_finite_where_the_eigenvalues_meet() {
        // Joint 0 seen by one weighted view only: M has rank 2, its two smallest eigenvalues
        // are both 0, and libtorch's eigh backward divides by their difference.
        let cams = rig();
        let (_, px, mut w) = observations(&cams, 3, 0x7a3);
        for wc in w.iter_mut().skip(1) {
            wc[0] = 0.0;
        }
        let (p, x, wt) = tensors(&cams, &px, &w);
        let p = p.set_requires_grad(true);
        let x = x.set_requires_grad(true);
        let out = triangulate(&p, &x, &wt);
        out.sum(Kind::Double).backward();
        for g in [p.grad(), x.grad()] {
            let v = Vec::<f64>::try_from(g.flatten(0, -1)).unwrap();
            assert!(v.iter().all(|g| g.is_finite()), "{v:?}");
            assert!(v.iter().any(|g| *g != 0.0));
        }
        // The unguarded derivative (eigh's own backward) is not finite there: the guard is
        // what makes the difference.
        let (p2, x2, wt2) = tensors(&cams, &px, &w);
        let p2 = p2.set_requires_grad(true);
        let raw = {
            let s = p2.size();
            let (b, c) = (s[0], s[1]);
            let n = x2.size()[2];
            let pp = p2.unsqueeze(2);
            let p3 = pp.select(-2, 2);
            let rows: Vec<Tensor> = (0..2)
                .map(|r| x2.select(-1, r).unsqueeze(-1) * &p3 - pp.select(-2, r))
                .collect();
            let a = Tensor::stack(&rows, 3) * wt2.unsqueeze(-1).unsqueeze(-1);
            let a = a.permute([0, 2, 1, 3, 4]).reshape([b, n, 2 * c, 4]);
            let (_, v) = a.transpose(-1, -2).matmul(&a).linalg_eigh("L");
            v.select(-1, 0).select(1, 0).sum(Kind::Double)
        };
        raw.backward();
        let g = Vec::<f64>::try_from(p2.grad().flatten(0, -1)).unwrap();
        assert!(
            g.iter().any(|g| !g.is_finite()),
            "eigh's backward stayed finite: {g:?}"
        );
    }
    #[test]
    fn the_inference_eigenvector_is_the_eigensolvers() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        // Normal matrices of noisy DLT systems (8 rows nearly orthogonal to a point x), noise
        // from 1e-6 (clean) to 0.3 (a gross error), and two singular ones (one view; none).
        let mut mats = Vec::new();
        for k in 0..200 {
            let x = nalgebra::Vector4::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                1.0,
            );
            let noise = 10f64.powf(-6.0 + 5.5 * (k as f64 / 199.0));
            let mut m = nalgebra::Matrix4::<f64>::zeros();
            for _ in 0..8 {
                let r: nalgebra::Vector4<f64> =
                    nalgebra::Vector4::from_fn(|_, _| rng.random_range(-1.0..1.0));
                let r = r - x * (r.dot(&x) / x.norm_squared())
                    + nalgebra::Vector4::from_fn(|_, _| noise * rng.random_range(-1.0..1.0));
                m += r * r.transpose();
            }
            mats.push(m);
        }
        let r = nalgebra::Vector4::new(0.3, -0.2, 0.5, 0.1);
        mats.push(
            r * r.transpose()
                + nalgebra::Vector4::new(0.0, 1.0, 0.0, 0.2)
                    * nalgebra::Vector4::new(0.0, 1.0, 0.0, 0.2).transpose(),
        );
        mats.push(nalgebra::Matrix4::zeros());
        let flat: Vec<f64> = mats
            .iter()
            .flat_map(|m| m.transpose().iter().copied().collect::<Vec<_>>())
            .collect();
        let t = Tensor::from_slice(&flat).view([mats.len() as i64, 4, 4]);
        let fast = smallest_eigenvector_f64(&t);
        let (vals, vecs) = t.linalg_eigh("L");
        let want = vecs.select(-1, 0);
        for (b, m) in mats.iter().enumerate() {
            let get = |t: &Tensor| {
                nalgebra::Vector4::from_fn(|i, _| t.double_value(&[b as i64, i as i64]))
            };
            let (h, w) = (get(&fast), get(&want));
            assert!(
                (h.norm() - 1.0).abs() < 1e-12,
                "matrix {b}: |h| = {}",
                h.norm()
            );
            let lambda0 = vals.double_value(&[b as i64, 0]);
            // Its Rayleigh quotient is the smallest eigenvalue: the same eigenvector.
            let rq = (h.transpose() * m * h)[0];
            assert!(
                (rq - lambda0).abs() <= 1e-12 * m.norm().max(1e-300),
                "matrix {b}: {rq} vs {lambda0}"
            );
            if b < 200 {
                // Unique up to sign where the smallest eigenvalue is simple.
                assert!(
                    1.0 - h.dot(&w).abs() < 1e-9,
                    "matrix {b}: |h·w| = {}",
                    h.dot(&w).abs()
                );
            }
        }
        // f32 in, f32 out.
        let f = smallest_eigenvector_f64(&t.to_kind(tch::Kind::Float));
        assert_eq!(f.kind(), tch::Kind::Float);
        assert_eq!(f.size(), vec![mats.len() as i64, 4]);
    }
    #[test]
    fn the_adjugate_is_the_determinant_times_the_inverse() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..50 {
            let m = nalgebra::Matrix4::<f64>::from_fn(|_, _| rng.random_range(-2.0..2.0));
            let adj = adjugate(&m);
            // adj(M) M = det(M) I, for any M.
            let err = (adj * m - nalgebra::Matrix4::identity() * m.determinant())
                .abs()
                .max();
            assert!(err < 1e-12, "{err}");
        }
        // Rank 2: the adjugate vanishes.
        let (u, w) = (
            nalgebra::Vector4::new(1.0, 2.0, 0.5, -1.0),
            nalgebra::Vector4::new(0.0, 1.0, -1.0, 3.0),
        );
        assert!(
            adjugate(&(u * u.transpose() + w * w.transpose()))
                .abs()
                .max()
                < 1e-12
        );
    }
}
