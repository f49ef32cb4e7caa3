//! The Temporal Equivariant Rectifier (TER, paper section 3.5, eqs. 26-32): a recurrent
//! corrector of a sequence of triangulated 3D poses.
//!
//! Per frame `t` of `M_t` (`J` joints, here rows of `[J, 3]`, the paper's columns):
//! 1. *Normalization* (eq. 26): `c_t` the mean joint, `s_t` the mean distance over all pairs
//!    of joints, `M̄_t = (M_t - c_t) / s_t`, `ȳ_t = vec(M̄_t)` (`3J` numbers, joint-major).
//! 2. *Dynamic input* (eq. 27): `x_t = [ȳ_t; ȳ_t - ȳ_{t-1}; ȳ_t - 2ȳ_{t-1} + ȳ_{t-2}]`, the
//!    first frame replicated for the missing history.
//! 3. *Innovation-gated GRU* (eqs. 28-31): the prior `ŷ_{t|t-1} = G h_{t-1}`, the innovation
//!    `δ_t = ȳ_t - ŷ_{t|t-1}`, gates `z_t = σ(W_z x_t + U_z h_{t-1} + Q_z δ_t + b_z)`,
//!    `r_t = σ(W_r x_t + U_r h_{t-1} + Q_r δ_t + b_r)`, candidate
//!    `h̃_t = tanh(W_h x_t + U_h (r_t ⊙ h_{t-1}) + b_h)`, `h_t = (1 - z_t) ⊙ h_{t-1} + z_t ⊙ h̃_t`,
//!    `h_0 = 0`.
//! 4. *Heads*: a rigid rotation `R_t = exp([W_Ω h_t]x)` applied to `M̄_t` and a non-rigid
//!    residual `Δȳ_t = W_Y h_t`: `ŷ̂_t = vec(R_t M̄_t) + Δȳ_t`, mapped back by
//!    `M̂_t = s_t unvec(ŷ̂_t) + c_t`.
//!
//! The heads start at zero, so an untrained TER returns its input exactly. Translation
//! equivariance is exact by construction (the centroid); rotation equivariance is only
//! encouraged, by `L_equiv` ([`crate::learned::loss_equiv`]) in training. The ablation
//! variants of the paper's TER table (rows b-h) switch the parts off ([`Variant`]).
//!
//! # Example
//!
//! An untrained TER returns its input; the normalization and the dynamic input by hand:
//!
//! ```
//! use gcpose::learned::ter::{Config, KIND, Output, Ter, Variant, dynamic_input, normalize};
//! use tch::{Device, Tensor, nn};
//!
//! let _lock = gcpose::learned::torch_rng_lock(); // the weights' initialization draws
//! tch::manual_seed(0);
//! let vs = nn::VarStore::new(Device::Cpu);
//! let config = Config::new(17);
//! config.validate()?;
//! assert!(Config { num_joints: 2, ..config }.validate().is_err());
//! let ter = Ter::new(&vs.root(), config)?;
//! assert_eq!((ter.config().hidden, ter.config().variant), (96, Variant::Full));
//! let m = Tensor::randn([2, 5, 17, 3], (KIND, Device::Cpu)); // [B, T, J, 3]
//! let out: Output = ter.forward(&m);
//! assert!((&out.joints - &m).abs().max().double_value(&[]) < 1e-5);
//! assert_eq!(out.normalized.size(), [2, 5, 51]);
//!
//! // Eq. 26: centred on the mean joint, scaled by the mean distance between joints.
//! let (y, c, s) = normalize(&m);
//! let back = y.view([2, 5, 17, 3]) * &s + &c;
//! assert!((back - &m).abs().max().double_value(&[]) < 1e-5);
//! // Eq. 27: [ȳ, Δȳ, Δ²ȳ], the first frame standing in for the history.
//! let x = dynamic_input(&y);
//! assert_eq!(x.size(), [2, 5, 3 * 51]);
//! assert!(x.narrow(1, 0, 1).narrow(2, 51, 102).abs().max().double_value(&[]) < 1e-6);
//!
//! // The ablation rows, by name.
//! for v in Variant::ALL {
//!     assert_eq!(Variant::from_name(v.name())?, v);
//! }
//! let plain = Variant::PlainGru;
//! assert_eq!(plain.row(), 'b');
//! assert!(plain.dynamic_input() && !plain.innovation_gate() && !plain.rigid_head());
//! assert!(!plain.equivariance_loss() && !plain.smoothness_loss() && Variant::Full.smoothness_loss());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::so3;
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// The TER ablation variants (the paper's TER table, rows b to h; row a is the per-frame
/// triangulation without any TER).
///
/// Example: [the module's](crate::learned::ter#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// (b) A plain GRU: dynamic input, no innovation gate, a residual head only, trained with
    /// `L_POSE` alone.
    PlainGru,
    /// (c) Without the dynamic input: `x_t = ȳ_t`.
    NoDynamicInput,
    /// (d) Without the innovation gate: no `G`, no `Q_z`, `Q_r`.
    NoInnovationGate,
    /// (e) Without the rigid/non-rigid decomposition: the residual head only.
    NoDecomposition,
    /// (f) The full model trained without `L_equiv`.
    NoEquivariance,
    /// (g) The full model trained without `L_vel` and `L_jerk`.
    NoSmoothness,
    /// (h) The full TER.
    Full,
}

impl Variant {
    /// Every variant, in the table's order (b to h).
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub const ALL: [Variant; 7] = [
        Variant::PlainGru,
        Variant::NoDynamicInput,
        Variant::NoInnovationGate,
        Variant::NoDecomposition,
        Variant::NoEquivariance,
        Variant::NoSmoothness,
        Variant::Full,
    ];

    /// The name on the command line (`--variant`).
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn name(&self) -> &'static str {
        match self {
            Variant::PlainGru => "plain-gru",
            Variant::NoDynamicInput => "no-dynamic-input",
            Variant::NoInnovationGate => "no-innovation-gate",
            Variant::NoDecomposition => "no-decomposition",
            Variant::NoEquivariance => "no-equivariance",
            Variant::NoSmoothness => "no-smoothness",
            Variant::Full => "full",
        }
    }

    /// The row of the paper's TER table.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn row(&self) -> char {
        match self {
            Variant::PlainGru => 'b',
            Variant::NoDynamicInput => 'c',
            Variant::NoInnovationGate => 'd',
            Variant::NoDecomposition => 'e',
            Variant::NoEquivariance => 'f',
            Variant::NoSmoothness => 'g',
            Variant::Full => 'h',
        }
    }

    /// The variant of a `--variant` name; the error lists the valid names.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn from_name(name: &str) -> crate::Result<Self> {
        Self::ALL
            .into_iter()
            .find(|v| v.name() == name)
            .ok_or_else(|| {
                crate::Error::Invalid(format!(
                    "--variant {name}: expected one of {}",
                    Self::ALL.map(|v| v.name()).join(", ")
                ))
            })
    }

    /// Whether the input is `[ȳ, Δȳ, Δ²ȳ]` (else `ȳ` alone).
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn dynamic_input(&self) -> bool {
        *self != Variant::NoDynamicInput
    }

    /// Whether the gates see the innovation `δ_t`.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn innovation_gate(&self) -> bool {
        !matches!(self, Variant::PlainGru | Variant::NoInnovationGate)
    }

    /// Whether the rigid head `exp([W_Ω h]x)` is there.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn rigid_head(&self) -> bool {
        !matches!(self, Variant::PlainGru | Variant::NoDecomposition)
    }

    /// Whether training adds `L_equiv`.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn equivariance_loss(&self) -> bool {
        !matches!(self, Variant::PlainGru | Variant::NoEquivariance)
    }

    /// Whether training adds `L_vel` and `L_jerk`.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn smoothness_loss(&self) -> bool {
        !matches!(self, Variant::PlainGru | Variant::NoSmoothness)
    }
}

/// The TER's size and variant.
///
/// Example: [the module's](crate::learned::ter#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Config {
    /// Joints per frame, `J`.
    pub num_joints: usize,
    /// Hidden state size, `d_h`. Default 96.
    pub hidden: usize,
    /// Which parts are on.
    pub variant: Variant,
}

impl Config {
    /// The full TER with `d_h = 96` for `num_joints` joints.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn new(num_joints: usize) -> Self {
        Self {
            num_joints,
            hidden: 96,
            variant: Variant::Full,
        }
    }

    /// At least 3 joints (a scale needs two, a rotation three) and a hidden state.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn validate(&self) -> crate::Result<()> {
        if self.num_joints < 3 || self.hidden == 0 {
            return Err(crate::Error::Invalid(format!(
                "TER config: needs at least 3 joints and a hidden state, got {} joints, d_h = {}",
                self.num_joints, self.hidden
            )));
        }
        Ok(())
    }

    fn state_dim(&self) -> i64 {
        3 * self.num_joints as i64
    }

    fn input_dim(&self) -> i64 {
        if self.variant.dynamic_input() {
            9 * self.num_joints as i64
        } else {
            self.state_dim()
        }
    }
}

/// The TER's weights (eqs. 28-31).
///
/// Example: [the module's](crate::learned::ter#example).
#[derive(Debug)]
pub struct Ter {
    config: Config,
    /// `[W_z; W_r; W_h]` and `[b_z; b_r; b_h]`: input `[.., in]` to `[.., 3 d_h]`.
    w: nn::Linear,
    /// `[U_z, U_r]` `[d_h, 2 d_h]` (applied as `h U`).
    u_zr: Tensor,
    /// `U_h` `[d_h, d_h]`.
    u_h: Tensor,
    /// `[Q_z, Q_r]` `[3J, 2 d_h]`, with the innovation gate.
    q_zr: Option<Tensor>,
    /// The one-step prior `G` `[3J, d_h]`, with the innovation gate.
    g: Option<nn::Linear>,
    /// The rigid head `W_Ω` `[3, d_h]`, with the decomposition.
    w_omega: Option<nn::Linear>,
    /// The residual head `W_Y` `[3J, d_h]`.
    w_y: nn::Linear,
}

/// What [`Ter::forward`] returns.
///
/// Example: [the module's](crate::learned::ter#example).
#[derive(Debug)]
pub struct Output {
    /// The rectified joints `M̂` `[B, T, J, 3]`, in the input's frame and units.
    pub joints: Tensor,
    /// The rectified normalized poses `ŷ̂_t` `[B, T, 3J]` (what `L_vel`, `L_jerk` see).
    pub normalized: Tensor,
}

/// The normalization of eq. 26 for `m` `[B, T, J, 3]`: `(ȳ [B, T, 3J], c [B, T, 1, 3],
/// s [B, T, 1, 1])`. The scale is floored at 1e-6 of the input's units (a sequence whose
/// joints all coincide).
///
/// Example: [the module's](crate::learned::ter#example).
pub fn normalize(m: &Tensor) -> (Tensor, Tensor, Tensor) {
    let size = m.size();
    let (b, t, j) = (size[0], size[1], size[2]);
    let c = m.mean_dim(2, true, m.kind()); // [B, T, 1, 3]
    let (ia, ib): (Vec<i64>, Vec<i64>) = (0..j)
        .flat_map(|a| (a + 1..j).map(move |bb| (a, bb)))
        .unzip();
    let ia = Tensor::from_slice(&ia).to_device(m.device());
    let ib = Tensor::from_slice(&ib).to_device(m.device());
    // [B, T, P, 3] differences over the P = J(J-1)/2 pairs.
    let d = m.index_select(2, &ia) - m.index_select(2, &ib);
    let s = d
        .square()
        .sum_dim_intlist(-1, false, m.kind())
        .sqrt()
        .mean_dim(-1, true, m.kind()) // [B, T, 1]
        .clamp_min(1e-6)
        .unsqueeze(-1); // [B, T, 1, 1]
    let y = ((m - &c) / &s).reshape([b, t, 3 * j]); // [B, T, 3J]
    (y, c, s)
}

/// The dynamic input of eq. 27 for `y` `[B, T, D]`: `[B, T, 3D]`, the first frame standing
/// in for the history before it.
///
/// Example: [the module's](crate::learned::ter#example).
pub fn dynamic_input(y: &Tensor) -> Tensor {
    let t = y.size()[1];
    let dev = y.device();
    let back = |k: i64| {
        let idx: Vec<i64> = (0..t).map(|i| (i - k).max(0)).collect();
        y.index_select(1, &Tensor::from_slice(&idx).to_device(dev))
    };
    let (y1, y2) = (back(1), back(2));
    Tensor::cat(&[y.shallow_clone(), y - &y1, y - y1 * 2.0 + y2], -1)
}

impl Ter {
    /// The weights under `p`: the gates' input weights Kaiming-uniform (tch's default for
    /// linear layers), the recurrent ones orthogonal, `Q` and `G` small, both heads zero.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn new(p: &nn::Path, config: Config) -> crate::Result<Self> {
        config.validate()?;
        let dh = config.hidden as i64;
        let sd = config.state_dim();
        let no_bias = nn::LinearConfig {
            bias: false,
            ..Default::default()
        };
        let zero_head = nn::LinearConfig {
            ws_init: nn::Init::Const(0.0),
            bias: false,
            ..Default::default()
        };
        let w = nn::linear(p / "w", config.input_dim(), 3 * dh, Default::default());
        let u_zr = p.orthogonal("u_zr", &[dh, 2 * dh], 1.0);
        let u_h = p.orthogonal("u_h", &[dh, dh], 1.0);
        let gate = config.variant.innovation_gate();
        let q_zr = gate.then(|| p.randn("q_zr", &[sd, 2 * dh], 0.0, 0.01));
        let g = gate.then(|| nn::linear(p / "g", dh, sd, no_bias));
        let w_omega = config
            .variant
            .rigid_head()
            .then(|| nn::linear(p / "w_omega", dh, 3, zero_head));
        let w_y = nn::linear(p / "w_y", dh, sd, zero_head);
        Ok(Self {
            config,
            w,
            u_zr,
            u_h,
            q_zr,
            g,
            w_omega,
            w_y,
        })
    }

    /// The configuration.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The TER on `m` `[B, T, J, 3]` (module documentation). Pure: no state is kept
    /// between calls.
    ///
    /// Example: [the module's](crate::learned::ter#example).
    pub fn forward(&self, m: &Tensor) -> Output {
        let size = m.size();
        let (b, t, j) = (size[0], size[1], size[2]);
        let dh = self.config.hidden as i64;
        let (y, c, s) = normalize(m);
        let x = if self.config.variant.dynamic_input() {
            dynamic_input(&y)
        } else {
            y.shallow_clone()
        };
        let gx = self.w.forward(&x); // [B, T, 3 d_h]
        let mut h = Tensor::zeros([b, dh], (m.kind(), m.device()));
        let mut hs = Vec::with_capacity(t as usize);
        for k in 0..t {
            let gx_t = gx.select(1, k); // [B, 3 d_h]
            let mut zr = gx_t.narrow(1, 0, 2 * dh) + h.matmul(&self.u_zr); // [B, 2 d_h]
            if let (Some(q), Some(g)) = (&self.q_zr, &self.g) {
                let delta = y.select(1, k) - g.forward(&h); // [B, 3J]
                zr = &zr + delta.matmul(q);
            }
            let zr = zr.sigmoid();
            let (z, r) = (zr.narrow(1, 0, dh), zr.narrow(1, dh, dh));
            let cand = (gx_t.narrow(1, 2 * dh, dh) + (r * &h).matmul(&self.u_h)).tanh();
            h = (1.0 - &z) * &h + z * cand;
            hs.push(h.shallow_clone());
        }
        let hs = Tensor::stack(&hs, 1); // [B, T, d_h]
        let mbar = y.reshape([b, t, j, 3]); // [B, T, J, 3]
        let rigid = match &self.w_omega {
            Some(head) => {
                let r = so3::exp(&head.forward(&hs)); // [B, T, 3, 3]
                mbar.matmul(&r.transpose(-1, -2)) // rows R p: [B, T, J, 3]
            }
            None => mbar,
        };
        let normalized = rigid.reshape([b, t, 3 * j]) + self.w_y.forward(&hs); // [B, T, 3J]
        let joints = normalized.reshape([b, t, j, 3]) * &s + &c; // [B, T, J, 3]
        Output { joints, normalized }
    }
}

/// The kind the TER computes in (its weights' kind).
///
/// Example: [the module's](crate::learned::ter#example).
pub const KIND: Kind = Kind::Float;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::testing::random_sequences;
    use nalgebra::Vector3;
    use tch::Device;

    fn sequence(seed: u64, b: usize, t: usize, j: usize) -> Tensor {
        let s = random_sequences(seed, b, t, 3 * j);
        let flat: Vec<f64> = s.iter().flatten().flatten().copied().collect();
        Tensor::from_slice(&flat).view([b as i64, t as i64, j as i64, 3])
    }

    fn model(variant: Variant, j: usize) -> (nn::VarStore, Ter) {
        let _rng = crate::learned::torch_rng_lock();
        tch::manual_seed(5);
        let mut vs = nn::VarStore::new(Device::Cpu);
        let ter = Ter::new(
            &vs.root(),
            Config {
                num_joints: j,
                hidden: 8,
                variant,
            },
        )
        .unwrap();
        vs.double();
        (vs, ter)
    }

    /// Perturbs every weight, so that the heads are no longer zero.
    fn perturb(vs: &nn::VarStore, seed: i64) {
        let _rng = crate::learned::torch_rng_lock();
        tch::manual_seed(seed);
        tch::no_grad(|| {
            for (_, mut v) in vs.variables() {
                let n = v.randn_like() * 0.3;
                let _ = v.f_add_(&n).unwrap();
            }
        });
    }

    #[test]
    fn normalization_matches_eq_26_in_f64() {
        let (b, t, j) = (2usize, 3usize, 5usize);
        let s = random_sequences(51, b, t, 3 * j);
        let m = sequence(51, b, t, j);
        let (y, c, sc) = normalize(&m);
        let yv = Vec::<f64>::try_from(y.flatten(0, -1)).unwrap();
        let cv = Vec::<f64>::try_from(c.flatten(0, -1)).unwrap();
        let sv = Vec::<f64>::try_from(sc.flatten(0, -1)).unwrap();
        for (bb, seq) in s.iter().enumerate() {
            for (tt, frame) in seq.iter().enumerate() {
                let p: Vec<Vector3<f64>> = frame
                    .chunks(3)
                    .map(|q| Vector3::new(q[0], q[1], q[2]))
                    .collect();
                let centre = p.iter().sum::<Vector3<f64>>() / j as f64;
                let mut dist = 0.0;
                for a in 0..j {
                    for e in a + 1..j {
                        dist += (p[a] - p[e]).norm();
                    }
                }
                let scale = dist / (j * (j - 1) / 2) as f64;
                let f = bb * t + tt;
                assert!((sv[f] - scale).abs() < 1e-12);
                for k in 0..3 {
                    assert!((cv[3 * f + k] - centre[k]).abs() < 1e-12);
                }
                for (a, q) in p.iter().enumerate() {
                    let want = (q - centre) / scale;
                    for k in 0..3 {
                        assert!((yv[3 * j * f + 3 * a + k] - want[k]).abs() < 1e-12);
                    }
                }
            }
        }
    }

    #[test]
    fn dynamic_input_replicates_the_first_frame() {
        // One sequence of 4 frames of one number: 1, 3, 7, 15.
        let y = Tensor::from_slice(&[1.0f64, 3.0, 7.0, 15.0]).view([1, 4, 1]);
        let x = Vec::<f64>::try_from(dynamic_input(&y).flatten(0, -1)).unwrap();
        // [y, y - y1, y - 2 y1 + y2] with y_{-1} = y_{-2} = y_0.
        let want = [
            1.0, 0.0, 0.0, //
            3.0, 2.0, 2.0, //
            7.0, 4.0, 2.0, //
            15.0, 8.0, 4.0,
        ];
        assert_eq!(x, want);
    }

    #[test]
    fn an_untrained_ter_is_the_identity_and_every_variant_runs() {
        for v in Variant::ALL {
            let (_vs, ter) = model(v, 6);
            let m = sequence(52, 2, 7, 6);
            let out = ter.forward(&m);
            assert_eq!(out.joints.size(), vec![2, 7, 6, 3]);
            let d = (&out.joints - &m).abs().max().double_value(&[]);
            assert!(d < 1e-12, "{v:?}: the zero heads moved the input by {d}");
            assert_eq!(Variant::from_name(v.name()).unwrap(), v);
        }
        assert!(Variant::from_name("nope").is_err());
    }

    #[test]
    fn translation_equivariance_is_exact_and_the_variants_differ() {
        let mut outs = Vec::new();
        for v in [
            Variant::Full,
            Variant::NoInnovationGate,
            Variant::NoDynamicInput,
        ] {
            let (vs, ter) = model(v, 5);
            perturb(&vs, 9);
            let m = sequence(53, 2, 6, 5);
            let shift = Tensor::from_slice(&[0.7f64, -1.2, 2.5]);
            let a = ter.forward(&m).joints;
            let b = ter.forward(&(&m + &shift)).joints;
            let d = (b - &shift - &a).abs().max().double_value(&[]);
            assert!(d < 1e-12, "{v:?}: translation moved the output by {d}");
            // The output also scales with the input (s_t): M̂(k M) = k M̂(M).
            let k = ter.forward(&(&m * 2.5)).joints;
            let d = (k - &a * 2.5).abs().max().double_value(&[]);
            assert!(d < 1e-12, "{v:?}: scale moved the output by {d}");
            let moved = (&a - &m).abs().max().double_value(&[]);
            assert!(
                moved > 1e-3,
                "{v:?}: perturbed weights left the input ({moved})"
            );
            outs.push(a);
        }
        for k in 1..outs.len() {
            assert!((&outs[0] - &outs[k]).abs().max().double_value(&[]) > 1e-6);
        }
    }

    #[test]
    fn the_output_is_causal() {
        // A GRU sees the past only: changing the last frame changes only the last output.
        let (vs, ter) = model(Variant::Full, 5);
        perturb(&vs, 10);
        let m = sequence(54, 1, 6, 5);
        let a = ter.forward(&m).joints;
        let bump = Tensor::zeros([1, 6, 5, 3], (Kind::Double, Device::Cpu));
        let _ = bump.narrow(1, 5, 1).fill_(0.3);
        let b = ter
            .forward(&(&m + bump * Tensor::from_slice(&[1.0f64, 0.0, 0.0])))
            .joints;
        let d_past = (a.narrow(1, 0, 5) - b.narrow(1, 0, 5))
            .abs()
            .max()
            .double_value(&[]);
        let d_last = (a.narrow(1, 5, 1) - b.narrow(1, 5, 1))
            .abs()
            .max()
            .double_value(&[]);
        assert!(d_past == 0.0 && d_last > 1e-3, "{d_past} {d_last}");
    }
}
