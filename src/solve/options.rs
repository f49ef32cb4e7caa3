//! Options of the bundle adjustment: which parameters are free, which residual families are on
//! (each with its weight and robust loss), the gauge and the Levenberg-Marquardt settings.
//! Every field has a documented default; [`RefineOptions::validate`] checks them all.
//!
//! # Example
//!
//! ```
//! use gcpose::robust::loss::Loss;
//! use gcpose::solve::{
//!     BoneLengthOptions, FamilyOptions, Freedom, Gauge, GcArgument, GcOptions, IntrinsicsOptions, LinearSolver,
//!     ProblemOptions, RefineOptions, ReprojectionOptions, SmoothnessOptions, SolverOptions,
//! };
//!
//! let mut opts = RefineOptions::default();
//! opts.validate(4, 17)?;
//! let p: &ProblemOptions = &opts.problem;
//! assert_eq!(p.intrinsics, IntrinsicsOptions::default());
//! assert_eq!((p.intrinsics.focal, p.intrinsics.k1), (Freedom::PerCamera, Freedom::Fixed));
//! assert_eq!(p.reprojection, Some(ReprojectionOptions::default()));
//! assert_eq!(p.gauge, Gauge::CameraBaseline { second: 1 });
//! assert_eq!(opts.solver.linear_solver, LinearSolver::Auto);
//!
//! // A robust Sampson family and GB-2/3 next to the reprojection error, bone lengths as the gauge.
//! opts.problem.sampson = Some(FamilyOptions { weight: 0.5, loss: Loss::Huber(2.0) });
//! opts.problem.gc = Some(GcOptions::new(vec![2, 3], 1.0).expect("valid orders and weight"));
//! opts.problem.bone_length = Some(BoneLengthOptions::new(vec![[0, 1], [1, 2]]));
//! opts.problem.gauge = Gauge::BoneLength { bone: 1, length_m: 0.45 };
//! opts.validate(4, 17)?;
//! // Errors name the field.
//! opts.problem.gauge = Gauge::BoneLength { bone: 2, length_m: 0.45 };
//! assert!(opts.problem.validate(4, 17).unwrap_err().to_string().contains("bone 2"));
//! assert!(opts.problem.validate(4, 1).unwrap_err().to_string().contains("bone_length.bones[0]"));
//! assert_eq!(GcOptions::new(vec![5], 1.0), Err(GcArgument::Orders));
//! let solver = SolverOptions { function_tolerance: 0.0, ..SolverOptions::default() };
//! assert!(solver.validate().unwrap_err().to_string().contains("solver.function_tolerance"));
//!
//! // The motion pass on a settled rig: every pose and intrinsic held, the joints smoothed.
//! let mut motion = ProblemOptions::default();
//! motion.hold_rig();
//! assert_eq!((motion.gauge, motion.intrinsics), (Gauge::Rig, IntrinsicsOptions::held()));
//! motion.smoothness = Some(SmoothnessOptions::default());
//! motion.validate(4, 17)?;
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::robust::loss::Loss;
use crate::{Error, Result};
use serde::Serialize;

/// How one intrinsic parameter is estimated across the rig, as the paper's shared base plus a
/// per-camera update `K_c = K_shared ⊕ ΔK_c` (paper section 3.3, "S+Δ").
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Freedom {
    /// Held at each camera's given value.
    Fixed,
    /// One common update for all cameras: the shared base `S` moves, the per-camera offsets
    /// `Δ_c` (the differences between the given values) stay as given.
    Shared,
    /// One update per camera: `Δ_c` free, `S` held.
    PerCamera,
}

/// Which intrinsics are free. Default: focal free per camera with `fx = fy` tied, principal
/// point and distortion held at the given values.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct IntrinsicsOptions {
    /// Focal length(s). Default [`Freedom::PerCamera`].
    pub focal: Freedom,
    /// Tie `fx` and `fy`: one focal update moves both by the same amount (square pixels
    /// stay square). Default `true`.
    pub single_focal: bool,
    /// Principal point `(cx, cy)`. Default [`Freedom::Fixed`].
    pub principal_point: Freedom,
    /// Radial distortion `k1`. Default [`Freedom::Fixed`].
    pub k1: Freedom,
    /// Radial distortion `k2`. Default [`Freedom::Fixed`].
    pub k2: Freedom,
}

impl IntrinsicsOptions {
    /// Every intrinsic held (focal length, principal point, `k1`, `k2`), `fx = fy` tied as
    /// by default: the start of a list of freed terms, or a rig whose lens is settled.
    ///
    /// Example: [the module's](crate::solve::options#example).
    pub fn held() -> Self {
        Self {
            focal: Freedom::Fixed,
            principal_point: Freedom::Fixed,
            k1: Freedom::Fixed,
            k2: Freedom::Fixed,
            ..Self::default()
        }
    }
}

impl Default for IntrinsicsOptions {
    fn default() -> Self {
        Self {
            focal: Freedom::PerCamera,
            single_focal: true,
            principal_point: Freedom::Fixed,
            k1: Freedom::Fixed,
            k2: Freedom::Fixed,
        }
    }
}

/// The reprojection-error family `r = π(K, d, R, t; X) - m` (px), weighted by the detection
/// confidence.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ReprojectionOptions {
    /// Weight of the family (multiplies each residual block's cost). Default 1.
    pub weight: f64,
    /// Robust loss on the squared reprojection error, scale in px. Default trivial.
    #[serde(serialize_with = "loss_as_string")]
    pub loss: Loss,
    /// Multiply each observation's cost by its detection confidence. Default `true`.
    pub use_confidence: bool,
}

impl Default for ReprojectionOptions {
    fn default() -> Self {
        Self {
            weight: 1.0,
            loss: Loss::Trivial,
            use_confidence: true,
        }
    }
}

/// A camera-only family (Sampson error, or a GC family plugged in by the caller): its weight
/// and robust loss.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FamilyOptions {
    /// Weight of the family. Default 1.
    pub weight: f64,
    /// Robust loss on the squared norm of each residual block. Default trivial.
    #[serde(serialize_with = "loss_as_string")]
    pub loss: Loss,
}

impl Default for FamilyOptions {
    fn default() -> Self {
        Self {
            weight: 1.0,
            loss: Loss::Trivial,
        }
    }
}

/// Bone-length constancy over frames: `r = (||X_a - X_b|| - L_bone) / (σ L_bone)`, one unknown
/// length `L_bone` per bone. The residual is relative, so that the family does not pull the
/// scene's scale (see the bone-length module).
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoneLengthOptions {
    /// Bones as joint index pairs `[a, b]`.
    pub bones: Vec<[usize; 2]>,
    /// Length deviation that costs as much as one pixel of reprojection error, as a fraction
    /// of the bone's length. Default 0.02.
    pub sigma_rel: f64,
    /// Weight of the family. Default 1.
    pub weight: f64,
    /// Robust loss on the squared (σ-scaled) residual. Default trivial.
    #[serde(serialize_with = "loss_as_string")]
    pub loss: Loss,
}

impl BoneLengthOptions {
    /// The family on `bones` with the defaults above.
    ///
    /// Example: [the module's](crate::solve::options#example).
    pub fn new(bones: Vec<[usize; 2]>) -> Self {
        Self {
            bones,
            sigma_rel: 0.02,
            weight: 1.0,
            loss: Loss::Trivial,
        }
    }
}

/// Temporal smoothness of each joint's trajectory: `r = (X_{t+1} - 2 X_t + X_{t-1}) / σ`
/// (a 3-vector) wherever the joint is estimated in three consecutive frames.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SmoothnessOptions {
    /// Second difference that costs as much as one pixel of reprojection error, metres.
    /// Default 0.01.
    pub sigma_m: f64,
    /// Weight of the family. Default 1.
    pub weight: f64,
    /// Robust loss on the squared (σ-scaled) norm. Default trivial.
    #[serde(serialize_with = "loss_as_string")]
    pub loss: Loss,
}

impl Default for SmoothnessOptions {
    fn default() -> Self {
        Self {
            sigma_m: 0.01,
            weight: 1.0,
            loss: Loss::Trivial,
        }
    }
}

/// How the 7-dimensional similarity ambiguity (gauge) of the problem is removed. The first two
/// choices hold the first camera's pose (6 dimensions) exactly and differ in the scale; the
/// third holds every pose.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Gauge {
    /// Hold the distance between the centres of camera 0 and camera `second` (its centre
    /// moves on a sphere around camera 0's centre). Default, with `second = 1`.
    CameraBaseline {
        /// Index of the second camera.
        second: usize,
    },
    /// Hold the length of bone `bone` (an index into [`BoneLengthOptions::bones`]) at
    /// `length_m` metres; the initial scene is first scaled about camera 0's centre so that
    /// the bone's mean triangulated length matches. Needs the bone-length family.
    BoneLength {
        /// Index of the bone.
        bone: usize,
        /// Its length, metres.
        length_m: f64,
    },
    /// Hold every camera's pose: the rig fixes the gauge. With the intrinsics held too the
    /// refinement is structure-only, for instance the 3D motion under bone-length and
    /// smoothness priors once a calibration is settled (the smoothness family is in metres,
    /// so it needs the scene's scale held).
    Rig,
}

impl Default for Gauge {
    fn default() -> Self {
        Gauge::CameraBaseline { second: 1 }
    }
}

/// Which factorization solves the reduced camera system.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum LinearSolver {
    /// Dense below [`SolverOptions::sparse_threshold`] reduced parameters, sparse above.
    Auto,
    /// Dense Cholesky (nalgebra).
    Dense,
    /// Sparse supernodal Cholesky (faer `sparse::linalg::solvers::Llt`).
    Sparse,
}

/// Levenberg-Marquardt settings (Ceres `Solver::Options` names and defaults).
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SolverOptions {
    /// Iterations (accepted or rejected steps) allowed. Default 100.
    pub max_iterations: usize,
    /// Stop when an accepted step changes the cost by less than this, relative. Default 1e-6.
    pub function_tolerance: f64,
    /// Stop when the largest gradient entry is below this. Default 1e-10.
    pub gradient_tolerance: f64,
    /// Stop when `||δ|| <= tol (||x|| + tol)`. Default 1e-8.
    pub parameter_tolerance: f64,
    /// Initial trust-region radius `1/λ`. Default 1e4.
    pub initial_trust_region_radius: f64,
    /// Largest radius. Default 1e16.
    pub max_trust_region_radius: f64,
    /// Stop (no convergence) when the radius falls below this. Default 1e-32.
    pub min_trust_region_radius: f64,
    /// A step is accepted when its gain ratio exceeds this. Default 1e-3.
    pub min_relative_decrease: f64,
    /// Factorization of the reduced camera system. Default [`LinearSolver::Auto`].
    pub linear_solver: LinearSolver,
    /// Reduced-system size from which `Auto` uses the sparse factorization. Default 200
    /// (a 31-camera rig with free focals has 210). Where every camera sees every joint `S` is
    /// dense and both factorizations take the same (negligible) time.
    pub sparse_threshold: usize,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            function_tolerance: 1e-6,
            gradient_tolerance: 1e-10,
            parameter_tolerance: 1e-8,
            initial_trust_region_radius: 1e4,
            max_trust_region_radius: 1e16,
            min_trust_region_radius: 1e-32,
            min_relative_decrease: 1e-3,
            linear_solver: LinearSolver::Auto,
            sparse_threshold: 200,
        }
    }
}

/// The Gröbner-basis families GB-2, GB-3, GB-4 (paper eq. 25) in the bundle adjustment.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GcOptions {
    /// Which families: any of 2 (pairs), 3 (triples), 4 (quadruples). Default `[2, 3, 4]`.
    pub orders: Vec<usize>,
    /// Weight and robust loss of each family (residuals in about pixels, see
    /// [`crate::solve::gc_family`]). Default weight 1, trivial loss.
    pub family: FamilyOptions,
}

/// Which argument of [`GcOptions::new`] is wrong.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GcArgument {
    /// An order that is not 2, 3 or 4, or none at all.
    Orders,
    /// A weight that is not positive and finite.
    Weight,
}

impl GcOptions {
    /// The families of `orders` (each 2, 3 or 4), each weighted by `weight` (positive) with
    /// the default loss; the error names the argument that is wrong, for the caller to word
    /// in its own names (a flag, a keyword).
    ///
    /// ```
    /// use gcpose::solve::{GcArgument, GcOptions};
    /// assert_eq!(GcOptions::new(vec![2, 3], 0.5).unwrap().family.weight, 0.5);
    /// assert_eq!(GcOptions::new(vec![5], 1.0), Err(GcArgument::Orders));
    /// assert_eq!(GcOptions::new(vec![2], 0.0), Err(GcArgument::Weight));
    /// ```
    pub fn new(orders: Vec<usize>, weight: f64) -> std::result::Result<Self, GcArgument> {
        if orders.is_empty() || orders.iter().any(|o| !(2..=4).contains(o)) {
            return Err(GcArgument::Orders);
        }
        if !(weight.is_finite() && weight > 0.0) {
            return Err(GcArgument::Weight);
        }
        Ok(Self {
            orders,
            family: FamilyOptions {
                weight,
                ..FamilyOptions::default()
            },
        })
    }
}

impl Default for GcOptions {
    fn default() -> Self {
        Self {
            orders: vec![2, 3, 4],
            family: FamilyOptions::default(),
        }
    }
}

/// Everything that defines the problem: free parameters, residual families, gauge.
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProblemOptions {
    /// Free intrinsics.
    pub intrinsics: IntrinsicsOptions,
    /// Reprojection family; `None` turns it off. Default on.
    pub reprojection: Option<ReprojectionOptions>,
    /// Sampson-error family over every camera pair; `None` (default) turns it off.
    pub sampson: Option<FamilyOptions>,
    /// Bone-length family; `None` (default) turns it off.
    pub bone_length: Option<BoneLengthOptions>,
    /// Temporal smoothness family; `None` (default) turns it off.
    pub smoothness: Option<SmoothnessOptions>,
    /// The Gröbner-basis families ([`crate::solve::gc_family`]); `None` (default) turns them
    /// off.
    pub gc: Option<GcOptions>,
    /// Gauge. Default [`Gauge::CameraBaseline`] with the second camera 1.
    pub gauge: Gauge,
    /// A continuous time offset per camera ([`crate::solve::time_offset`]); `None` (default)
    /// takes the streams as synchronized.
    pub time_offsets: Option<crate::solve::time_offset::TimeOffsetOptions>,
}

impl Default for ProblemOptions {
    fn default() -> Self {
        Self {
            intrinsics: IntrinsicsOptions::default(),
            reprojection: Some(ReprojectionOptions::default()),
            sampson: None,
            bone_length: None,
            smoothness: None,
            gc: None,
            gauge: Gauge::default(),
            time_offsets: None,
        }
    }
}

impl ProblemOptions {
    /// Holds the whole rig: every camera pose ([`Gauge::Rig`]) and every intrinsic, so that
    /// only the joints (and the bone lengths, with that family) move: the motion pass on a
    /// settled rig.
    ///
    /// Example: [the module's](crate::solve::options#example).
    pub fn hold_rig(&mut self) {
        self.gauge = Gauge::Rig;
        self.intrinsics = IntrinsicsOptions::held();
    }
}

/// Options of [`crate::solve::refine()`].
///
/// Example: [the module's](crate::solve::options#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RefineOptions {
    /// The problem.
    pub problem: ProblemOptions,
    /// The solver.
    pub solver: SolverOptions,
    /// Iterative outlier rejection (Anipose-style): after a solve, observations whose
    /// reprojection error exceeds the next threshold are dropped and the problem is solved
    /// again, for each threshold in turn (px, decreasing, e.g. `[15, 10, 6, 4]`). Default
    /// empty (one solve, nothing dropped).
    pub outlier_thresholds_px: Vec<f64>,
    /// Detections with a confidence at or below this are ignored. Default 0.
    pub min_confidence: f64,
    /// A 3D joint is estimated only where at least this many cameras see it. Default 2.
    pub min_views: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            problem: ProblemOptions::default(),
            solver: SolverOptions::default(),
            outlier_thresholds_px: Vec::new(),
            min_confidence: 0.0,
            min_views: 2,
        }
    }
}

fn positive(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "{name} must be positive and finite, got {v}"
        )))
    }
}

fn loss(name: &str, l: &Loss) -> Result<()> {
    l.validate()
        .map_err(|e| Error::Invalid(format!("{name}: {e}")))
}

impl SolverOptions {
    /// Checks every tolerance and radius.
    ///
    /// Example: [the module's](crate::solve::options#example).
    pub fn validate(&self) -> Result<()> {
        positive("solver.function_tolerance", self.function_tolerance)?;
        positive("solver.gradient_tolerance", self.gradient_tolerance)?;
        positive("solver.parameter_tolerance", self.parameter_tolerance)?;
        positive(
            "solver.initial_trust_region_radius",
            self.initial_trust_region_radius,
        )?;
        positive(
            "solver.max_trust_region_radius",
            self.max_trust_region_radius,
        )?;
        positive(
            "solver.min_trust_region_radius",
            self.min_trust_region_radius,
        )?;
        if !(self.min_relative_decrease >= 0.0 && self.min_relative_decrease < 1.0) {
            return Err(Error::Invalid(format!(
                "solver.min_relative_decrease must be in [0, 1), got {}",
                self.min_relative_decrease
            )));
        }
        if self.min_trust_region_radius > self.initial_trust_region_radius
            || self.initial_trust_region_radius > self.max_trust_region_radius
        {
            return Err(Error::Invalid(
                "solver: need min_trust_region_radius <= initial_trust_region_radius <= max_trust_region_radius".into(),
            ));
        }
        Ok(())
    }
}

impl ProblemOptions {
    /// Checks weights, losses, bones and the gauge against a rig of `num_cameras` cameras and
    /// skeletons of `num_joints` joints.
    ///
    /// Example: [the module's](crate::solve::options#example).
    pub fn validate(&self, num_cameras: usize, num_joints: usize) -> Result<()> {
        if let Some(r) = &self.reprojection {
            positive("reprojection.weight", r.weight)?;
            loss("reprojection.loss", &r.loss)?;
        }
        if let Some(t) = &self.time_offsets {
            t.validate(num_cameras)?;
        }
        if let Some(s) = &self.sampson {
            positive("sampson.weight", s.weight)?;
            loss("sampson.loss", &s.loss)?;
        }
        if let Some(g) = &self.gc {
            positive("gc.weight", g.family.weight)?;
            loss("gc.loss", &g.family.loss)?;
            if g.orders.is_empty() || g.orders.iter().any(|o| !(2..=4).contains(o)) {
                return Err(Error::Invalid(format!(
                    "gc.orders must be among 2, 3, 4, got {:?}",
                    g.orders
                )));
            }
        }
        if let Some(m) = &self.smoothness {
            positive("smoothness.weight", m.weight)?;
            positive("smoothness.sigma_m", m.sigma_m)?;
            loss("smoothness.loss", &m.loss)?;
        }
        if let Some(b) = &self.bone_length {
            positive("bone_length.weight", b.weight)?;
            positive("bone_length.sigma_rel", b.sigma_rel)?;
            loss("bone_length.loss", &b.loss)?;
            for (i, [a, c]) in b.bones.iter().enumerate() {
                if *a >= num_joints || *c >= num_joints || a == c {
                    return Err(Error::Invalid(format!(
                        "bone_length.bones[{i}] = [{a}, {c}]: joints must be distinct and below {num_joints}"
                    )));
                }
            }
        }
        if self.reprojection.is_none() && self.sampson.is_none() && self.gc.is_none() {
            return Err(Error::Invalid(
                "no residual family observes the cameras: turn on reprojection, sampson or gc"
                    .into(),
            ));
        }
        match self.gauge {
            Gauge::CameraBaseline { second } => {
                if second == 0 || second >= num_cameras {
                    return Err(Error::Invalid(format!(
                        "gauge: the second camera must be in 1..{num_cameras}, got {second}"
                    )));
                }
            }
            Gauge::BoneLength { bone, length_m } => {
                positive("gauge.length_m", length_m)?;
                let n = self.bone_length.as_ref().map_or(0, |b| b.bones.len());
                if bone >= n {
                    return Err(Error::Invalid(format!(
                        "gauge: bone {bone} does not exist (the bone-length family has {n} bones)"
                    )));
                }
            }
            Gauge::Rig => {}
        }
        Ok(())
    }
}

impl RefineOptions {
    /// Checks every option (see [`ProblemOptions::validate`], [`SolverOptions::validate`]).
    ///
    /// Example: [the module's](crate::solve::options#example).
    pub fn validate(&self, num_cameras: usize, num_joints: usize) -> Result<()> {
        self.problem.validate(num_cameras, num_joints)?;
        self.solver.validate()?;
        for (i, t) in self.outlier_thresholds_px.iter().enumerate() {
            positive(&format!("outlier_thresholds_px[{i}]"), *t)?;
        }
        if !(self.min_confidence.is_finite() && self.min_confidence >= 0.0) {
            return Err(Error::Invalid(format!(
                "min_confidence must be >= 0, got {}",
                self.min_confidence
            )));
        }
        if self.min_views < 2 {
            return Err(Error::Invalid(format!(
                "min_views must be at least 2, got {}",
                self.min_views
            )));
        }
        Ok(())
    }
}

fn loss_as_string<S: serde::Serializer>(l: &Loss, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&l.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        RefineOptions::default()
            .validate(4, 17)
            .expect("defaults are valid");
        let mut o = RefineOptions::default();
        o.problem.gauge = Gauge::CameraBaseline { second: 4 };
        assert!(o.validate(4, 17).unwrap_err().to_string().contains("gauge"));
        let mut o = RefineOptions::default();
        o.problem.bone_length = Some(BoneLengthOptions::new(vec![[0, 17]]));
        assert!(
            o.validate(4, 17)
                .unwrap_err()
                .to_string()
                .contains("bones[0]")
        );
        let mut o = RefineOptions::default();
        o.solver.function_tolerance = -1.0;
        assert!(
            o.validate(4, 17)
                .unwrap_err()
                .to_string()
                .contains("function_tolerance")
        );
        let mut o = RefineOptions::default();
        o.problem.reprojection = Some(ReprojectionOptions {
            loss: Loss::Huber(0.0),
            ..Default::default()
        });
        assert!(
            o.validate(4, 17)
                .unwrap_err()
                .to_string()
                .contains("reprojection.loss")
        );
        let mut o = RefineOptions::default();
        o.problem.gauge = Gauge::BoneLength {
            bone: 0,
            length_m: 0.4,
        };
        assert!(
            o.validate(4, 17)
                .unwrap_err()
                .to_string()
                .contains("bone 0")
        );
    }
}
