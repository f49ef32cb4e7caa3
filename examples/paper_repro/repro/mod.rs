//! The paper-repro runner: every table of the paper that the classical half can fill, on a
//! keypoint-level synthetic benchmark built from real parts, with the learned rows marked as
//! not computed in this build. `examples/paper_repro/main.rs` is the command line; the test
//! `tests/paper_repro.rs` runs this module's [`run`] with `--quick`.
//!
//! Stages: the scenes ([`bench`]); per scene, the 8-point initialization and every objective,
//! `gcpose calibrate` with and without the true intrinsics, the true rig's joints
//! ([`methods`]); the peers ([`peers`], Python); the tables ([`table`]) and figures; then one
//! atomic move of the output folder into place.

pub mod bench;
#[cfg(feature = "learned")]
pub mod learned;
pub mod methods;
pub mod peers;
pub mod table;

use bench::{Group, Scene};
use indicatif::{ProgressBar, ProgressStyle};
use methods::{Estimate, Init, Points};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use table::{Cell, Row, Section, Table};

/// What to run.
#[derive(Clone, Debug)]
pub struct Config {
    /// Output folder.
    pub out: PathBuf,
    /// The small cut (one rig and motion per rig family, 360 frames).
    pub quick: bool,
    /// VideoPose3D's `data_3d_h36m.npz`, for the Human3.6M scenes' poses.
    pub h36m: Option<PathBuf>,
    /// A Panoptic sequence folder, for the dome scenes' rig and poses.
    pub panoptic: Option<PathBuf>,
    /// The command line, for INDEX.md.
    pub command: String,
    /// Show the progress bar.
    pub progress: bool,
}

/// What a run wrote.
#[derive(Debug)]
pub struct Written {
    /// The tables.
    pub tables: Vec<Table>,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// The objectives of the nonlinear least squares: key, (reprojection, Sampson, GC orders).
pub const OBJECTIVES: [(&str, bool, bool, &[usize]); 9] = [
    ("a", true, false, &[]),
    ("b", true, true, &[]),
    ("c", true, false, &[2]),
    ("d", true, false, &[3]),
    ("e", true, false, &[4]),
    ("f", true, false, &[2, 3]),
    ("g", true, false, &[2, 4]),
    ("h", true, false, &[3, 4]),
    ("i", true, false, &[2, 3, 4]),
];

/// Rig errors of one method on one scene.
#[derive(Clone, Debug)]
pub struct Metrics {
    /// Camera rotation error after the similarity alignment, median and worst, degrees.
    pub rotation_deg: [f64; 2],
    /// Translation-direction error over camera pairs, median, degrees.
    pub translation_dir_deg: f64,
    /// Camera-centre error after the similarity alignment, median, % of the rig diameter.
    pub centre_pct: f64,
    /// Focal error, worst camera, %.
    pub focal_pct: f64,
    /// MPJPE of per-frame robust triangulation with the method's rig, after the rig's
    /// similarity alignment, mm.
    pub mpjpe_mm: f64,
    /// MPJPE of the method's own joints (bundle adjustment, motion pass), same alignment, mm.
    pub own_mpjpe_mm: Option<f64>,
    /// Wall time from the detections, s.
    pub time_s: f64,
    /// Median reprojection error of the robust triangulation with the rig, px
    /// ([`methods::score`]).
    pub fit_px: f64,
}

/// Everything measured on one scene.
pub struct SceneResult {
    /// Scene name.
    pub name: String,
    /// Rig family.
    pub group: Group,
    /// Per method key, its metrics or why it has none.
    pub methods: BTreeMap<String, Result<Metrics, String>>,
    /// Per method key, the estimated rig aligned to the truth (for the figure).
    pub rigs: BTreeMap<String, gcpose::camera::Rig>,
    /// MPJPE (mm) of the true rig: per-frame triangulation, and the motion pass.
    pub truth_mpjpe_mm: [Option<f64>; 2],
    /// The relative pose errors of our pair estimators with the true `K`, per pair:
    /// `(method, rotation °, translation direction °, time s)`.
    pub our_pairs: Vec<(String, f64, f64, f64)>,
    /// The export for the peers.
    pub export: Option<Value>,
    /// The true rig and the Huber BA (Table 2's comparison with pycolmap).
    pub truth: gcpose::camera::Rig,
    /// The learned rows' MPJPE (mm) by key (`ttr_ter`, `calibrate_ter`), or why there is
    /// none; empty without the feature `learned`.
    pub learned_mpjpe: BTreeMap<String, Result<f64, String>>,
    /// `calibrate --init ttr`: which initial rig won and why (feature `learned`).
    pub init_choice: Option<String>,
}

/// Rows of ours and the notes that go with them.
pub type Rows = (Vec<Row>, Vec<String>);

/// The learned ablations' rows (Tables 3, 4, 5), each with the notes of its budget; `None`
/// without the feature `learned` (the rows keep their mark).
#[derive(Default)]
pub struct Ablations {
    /// Table 4, ours.
    pub ttr: Option<Rows>,
    /// Table 5, ours.
    pub ter: Option<Rows>,
    /// Table 3, the TTR trained with each GC loss.
    pub gc: Option<Rows>,
}

fn metrics(scene: &Scene, est: &Estimate) -> Result<Metrics, String> {
    let e = gcpose::eval::compare_rigs(&est.rig, &scene.truth).map_err(|e| e.to_string())?;
    let s = methods::alignment(&est.rig, &scene.truth).ok_or("no alignment")?;
    let (points, _) = methods::triangulate(scene, &est.rig);
    let rot = e.rotation_deg.ok_or("no cameras")?;
    Ok(Metrics {
        rotation_deg: [rot.median, rot.max],
        translation_dir_deg: e.translation_direction_deg.map_or(f64::NAN, |t| t.median),
        centre_pct: e.centre_pct.map_or(f64::NAN, |c| c.median),
        focal_pct: e.focal_pct.map_or(f64::NAN, |f| f.max),
        mpjpe_mm: methods::mpjpe_mm(&points, &scene.joints, Some(&s))
            .ok_or("no joint triangulated")?,
        own_mpjpe_mm: est
            .points
            .as_ref()
            .and_then(|p| methods::mpjpe_mm(p, &scene.joints, Some(&s))),
        time_s: est.time_s,
        fit_px: methods::score(scene, &est.rig).unwrap_or(f64::NAN),
    })
}

/// The angle between two rotations and between two directions, degrees.
fn pose_errors(
    r: &nalgebra::Matrix3<f64>,
    t: &nalgebra::Vector3<f64>,
    rt: &nalgebra::Matrix3<f64>,
    tt: &nalgebra::Vector3<f64>,
) -> (f64, f64) {
    let rot = gcpose::camera::so3::angle_between(r, rt).to_degrees();
    let dir = (t.normalize().dot(&tt.normalize()))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    (rot, dir)
}

/// The true relative pose of pair `(i, j)`: `x_j = R x_i + t`.
fn true_relative(truth: &gcpose::camera::Rig, i: usize, j: usize) -> gcpose::camera::Pose {
    truth.cameras[i].pose.relative_to(&truth.cameras[j].pose)
}

/// Our pair estimators with the true `K` (Table 2): the 8-point `F` of the initialization,
/// and `gcpose calibrate`'s LO-RANSAC 7-point `F`, each turned into `E` and a pose by
/// cheirality.
fn our_pairs(scene: &Scene, init: &Init, seed: u64) -> Vec<(String, f64, f64, f64)> {
    use gcpose::geometry::essential::pose_from_fundamental;
    let mut out = Vec::new();
    for (g, c) in init.pairs.iter().zip(&init.corr) {
        let (ki, kj) = (
            &scene.truth.cameras[g.i].intrinsics,
            &scene.truth.cameras[g.j].intrinsics,
        );
        let truth = true_relative(&scene.truth, g.i, g.j);
        let mut push = |name: &str, f: Option<nalgebra::Matrix3<f64>>, mask: &[bool], t: f64| {
            let (x1, x2): (Vec<_>, Vec<_>) =
                c.x1.iter()
                    .zip(&c.x2)
                    .zip(mask)
                    .filter(|(_, m)| **m)
                    .map(|((a, b), _)| (*a, *b))
                    .unzip();
            let Some(f) = f else { return };
            if let Ok((p, _)) = pose_from_fundamental(&f, ki, kj, &x1, &x2) {
                let (r, d) = pose_errors(&p.r, &p.t, &truth.r, &truth.t);
                out.push((name.to_string(), r, d, t));
            }
        };
        push(
            "8pt",
            g.f,
            &g.inlier_mask,
            init.time_s / init.pairs.len().max(1) as f64,
        );
        let start = std::time::Instant::now();
        let lo = gcpose::calibrate::pairwise::estimate_pair(
            g.i,
            g.j,
            c,
            peers::pair_threshold(scene, g.i, g.j),
            30,
            seed,
        );
        let t = start.elapsed().as_secs_f64();
        push("lo7", lo.f, &lo.inlier_mask, t);
    }
    out
}

/// Runs every method on one scene. `tick` advances the progress bar by one step.
fn run_scene(scene: &Scene, seed: u64, tick: &dyn Fn(&str)) -> SceneResult {
    let mut methods: BTreeMap<String, Result<Metrics, String>> = BTreeMap::new();
    let mut rigs = BTreeMap::new();
    let mut record =
        |key: &str,
         est: Result<Estimate, String>,
         methods: &mut BTreeMap<String, Result<Metrics, String>>| {
            let m = est.and_then(|e| {
                if let Some(s) = methods::alignment(&e.rig, &scene.truth) {
                    rigs.insert(key.to_string(), methods::aligned_rig(&e.rig, &s));
                }
                metrics(scene, &e)
            });
            methods.insert(key.to_string(), m);
        };
    tick(&format!("{}: 8-point", scene.name));
    let init8 = methods::eight_point(scene, seed, false);
    let mut our = Vec::new();
    match &init8 {
        Ok(init) => {
            record(
                "8pt",
                Ok(Estimate {
                    rig: init.rig.clone(),
                    points: None,
                    time_s: init.time_s,
                }),
                &mut methods,
            );
            our = our_pairs(scene, init, seed);
            for key in TABLE1_OBJECTIVES {
                let (_, reproj, sampson, gc) = OBJECTIVES
                    .iter()
                    .find(|o| o.0 == key)
                    .copied()
                    .unwrap_or(("a", true, false, &[]));
                record(
                    &format!("8pt_{key}"),
                    methods::objective(init, reproj, sampson, gc),
                    &mut methods,
                );
            }
        }
        Err(e) => {
            methods.insert("8pt".into(), Err(e.clone()));
            for key in TABLE1_OBJECTIVES {
                methods.insert(format!("8pt_{key}"), Err(e.clone()));
            }
        }
    }
    record(
        "8pt_sampson",
        methods::eight_point(scene, seed, true).map(|i| Estimate {
            rig: i.rig,
            points: None,
            time_s: i.time_s,
        }),
        &mut methods,
    );
    tick(&format!("{}: LO-RANSAC start", scene.name));
    let initr = methods::robust_init(scene, seed);
    let mut export = None;
    match &initr {
        Ok(init) => {
            record(
                "init",
                Ok(Estimate {
                    rig: init.rig.clone(),
                    points: Some(init.points.clone()),
                    time_s: init.time_s,
                }),
                &mut methods,
            );
            export = Some(peers::export_scene(scene, init));
            for (key, reproj, sampson, gc) in OBJECTIVES {
                tick(&format!("{}: objective {key}", scene.name));
                record(
                    key,
                    methods::objective(init, reproj, sampson, gc),
                    &mut methods,
                );
            }
            record("ba_huber", methods::ba_huber(init), &mut methods);
        }
        Err(e) => {
            for key in ["init", "ba_huber"]
                .into_iter()
                .chain(OBJECTIVES.iter().map(|o| o.0))
            {
                methods.insert(key.to_string(), Err(e.clone()));
            }
            for _ in OBJECTIVES {
                tick(&format!("{}: no start", scene.name));
            }
        }
    }
    tick(&format!("{}: gcpose calibrate", scene.name));
    record(
        "calibrate",
        methods::calibrate_scene(scene, false, seed),
        &mut methods,
    );
    tick(&format!(
        "{}: gcpose calibrate, true intrinsics",
        scene.name
    ));
    record(
        "known_k",
        methods::calibrate_scene(scene, true, seed),
        &mut methods,
    );
    tick(&format!("{}: the true rig", scene.name));
    let (tri, _) = methods::triangulate(scene, &scene.truth);
    let truth_mpjpe_mm = [
        methods::mpjpe_mm(&tri, &scene.joints, None),
        methods::motion_pass_on_truth(scene)
            .ok()
            .and_then(|p: Points| methods::mpjpe_mm(&p, &scene.joints, None)),
    ];
    SceneResult {
        name: scene.name.clone(),
        group: scene.group,
        methods,
        rigs,
        truth_mpjpe_mm,
        our_pairs: our,
        export,
        truth: scene.truth.clone(),
        learned_mpjpe: BTreeMap::new(),
        init_choice: None,
    }
}

/// The learned rows of one scene: "TTR alone", "TTR + BA" (`calibrate --init ttr`), and the
/// shipped TER on the per-frame joints of the TTR's and of `gcpose calibrate`'s rigs.
#[cfg(feature = "learned")]
fn run_learned_scene(
    scene: &Scene,
    r: &mut SceneResult,
    models: &Result<learned::Models, String>,
    seed: u64,
) {
    let put = |key: &str, est: Result<Estimate, String>, r: &mut SceneResult| {
        let m = est.and_then(|e| {
            if let Some(s) = methods::alignment(&e.rig, &scene.truth) {
                r.rigs
                    .insert(key.to_string(), methods::aligned_rig(&e.rig, &s));
            }
            metrics(scene, &e)
        });
        r.methods.insert(key.to_string(), m);
    };
    let models = match models {
        Ok(m) => m,
        Err(e) => {
            for k in ["ttr", "ttr_ba"] {
                r.methods.insert(k.into(), Err(e.clone()));
            }
            for k in ["ttr_ter", "calibrate_ter"] {
                r.learned_mpjpe.insert(k.into(), Err(e.clone()));
            }
            return;
        }
    };
    let ter = &models.ter.1;
    let ttr = learned::ttr_alone(&models.ttr.model, scene);
    let ba = ttr.clone().and_then(|t| {
        learned::ttr_then_calibrate(scene, &t, seed).map(|(e, why)| {
            r.init_choice = Some(why);
            e
        })
    });
    put("ttr", ttr, r);
    put("ttr_ba", ba, r);
    for (key, rig) in [("ttr_ter", "ttr"), ("calibrate_ter", "calibrate")] {
        // The rigs of `r.rigs` are aligned onto the truth already.
        let v = match r.rigs.get(rig) {
            Some(aligned) => learned::ter_mpjpe(ter, scene, aligned, true),
            None => Err(match r.methods.get(rig) {
                Some(Err(e)) => e.clone(),
                _ => format!("no {rig} rig"),
            }),
        };
        r.learned_mpjpe.insert(key.into(), v);
    }
}

/// Labels of Table 4's rows, in `ttr::Variant::ALL`'s order, with the paper's numbers.
const PAPER_TTR: [(&str, f64, f64); 8] = [
    ("(a) Direct-F regression", 29.5, 17.2),
    ("(b) Direct-3D", 38.2, 21.5),
    ("(c) No global tokens (Free)", 26.1, 15.4),
    ("(d) Only [POSE] token (Fix)", 25.4, 14.9),
    ("(e) No uncertainty bias (S+Δ)", 23.9, 13.5),
    ("(f) Global-K only (S)", 23.2, 13.1),
    ("(g) Per-pair K (Free)", 24.8, 14.3),
    ("(h) Full (S+Δ)", 22.5, 12.8),
];

/// Labels of Table 5's rows: (a) then `ter::Variant::ALL`'s order, with the paper's numbers.
const PAPER_TER: [(&str, f64, f64); 8] = [
    ("(a) Baseline (w/o TER)", 22.5, 12.8),
    ("(b) Plain GRU", 21.5, 12.0),
    ("(c) w/o dynamic input", 20.8, 11.4),
    ("(d) w/o innovation gate", 20.5, 11.2),
    ("(e) w/o rigid-non-rigid decomposition", 21.0, 11.6),
    ("(f) w/o L_equiv", 20.3, 11.0),
    ("(g) w/o L_vel+jerk", 20.0, 10.9),
    ("(h) Full TER", 19.6, 10.6),
];

/// The mean MPJPE (mm) and the worst rotation (°) over the benchmark scenes of the rigs in
/// `ests`, or why there are none.
#[cfg(feature = "learned")]
fn bench_figures(
    scenes: &[&Scene],
    ests: &[Result<Estimate, String>],
) -> Result<(f64, f64, f64), String> {
    let mut m = Vec::new();
    for (s, e) in scenes.iter().zip(ests) {
        let e = e.as_ref().map_err(|e| format!("{}: {e}", s.name))?;
        m.push(metrics(s, e).map_err(|e| format!("{}: {e}", s.name))?);
    }
    if m.is_empty() {
        return Err("no Human3.6M scene".into());
    }
    Ok((
        mean(&m.iter().map(|x| x.mpjpe_mm).collect::<Vec<_>>()),
        m.iter().map(|x| x.rotation_deg[1]).fold(0.0, f64::max),
        mean(&m.iter().map(|x| x.time_s).collect::<Vec<_>>()),
    ))
}

/// Tables 3 (second half), 4 and 5: every variant trained here with one budget and seed.
#[cfg(feature = "learned")]
fn run_ablations(scenes: &[Scene], quick: bool, dir: &Path, tick: &dyn Fn(&str)) -> Ablations {
    use gcpose::learned::{ter, ttr};
    use learned::{Budget, num, row};
    let budget = Budget::new(quick);
    let h36m: Vec<&Scene> = scenes.iter().filter(|s| s.group == Group::H36m).collect();
    let work = dir.join("training");
    if let Err(e) = std::fs::create_dir_all(&work) {
        let why = format!("{}: {e}", work.display());
        let rows = |l: &[(&str, f64, f64)]| -> Vec<Row> {
            l.iter()
                .map(|(x, ..)| Row::unavailable(*x, why.clone()))
                .collect()
        };
        return Ablations {
            ttr: Some((rows(&PAPER_TTR), Vec::new())),
            ter: Some((rows(&PAPER_TER), Vec::new())),
            gc: Some((
                PAPER_GC
                    .iter()
                    .map(|(k, l, ..)| Row::unavailable(format!("({k}) {l}"), why.clone()))
                    .collect(),
                Vec::new(),
            )),
        };
    }
    let _ = std::fs::create_dir_all(dir.join("learned"));
    let not_ranked = "Short budgets do not rank variants reliably: these rows show that every variant trains and runs end to end on the benchmark, not which is best; no ranking is claimed from them.".to_string();
    let seconds = std::cell::Cell::new(0.0f64);
    // Table 4: every TTR variant with the default loss (GB-2/3/4 + L_POSE + camera).
    let mut full_run = None;
    let mut ttr_rows = Vec::new();
    for (v, (label, ..)) in ttr::Variant::ALL.iter().zip(PAPER_TTR) {
        tick(&format!("training TTR {}", v.name()));
        let run = learned::train_ttr(
            *v,
            ttr::LossWeights::default().gc,
            &budget,
            &work,
            v.name(),
            &h36m,
        );
        let cells = run.as_ref().map_err(Clone::clone).map(|r| {
            seconds.set(seconds.get() + r.train_s);
            let bench = bench_figures(&h36m, &r.estimates).ok();
            let cams = v.predicts_cameras();
            let h = &r.held_out;
            vec![
                bench.map_or(Cell::Blank, |b| num(b.0)),
                Cell::Blank,
                bench.map_or(Cell::Blank, |b| num(b.1)),
                // train::evaluate's MPJPE: of the triangulated joints, of Direct-3D's
                // regressed joints; NaN (blank) for Direct-F, which has no joints.
                num(h.mean_mpjpe_mm),
                if cams {
                    num(h.median_worst_rotation_deg)
                } else {
                    Cell::Blank
                },
                if cams {
                    num(100.0 * h.median_worst_focal)
                } else {
                    Cell::Blank
                },
                Cell::Number(r.train_s),
            ]
        });
        if let Ok(r) = &run {
            let _ = gcpose::io::write_atomic(
                &dir.join(format!("learned/ttr_{}.manifest.json", v.name())),
                r.manifest.as_bytes(),
            );
        }
        ttr_rows.push(row(label, cells));
        if *v == ttr::Variant::Full {
            full_run = Some(run);
        }
    }
    let ttr_notes = vec![
        format!("Ours: each variant trained here from scratch, {} per variant; the weights are not kept (their manifests are, under learned/).", budget.describe_ttr()),
        "MPJPE Human3.6M and worst rotation Human3.6M: the benchmark's Human3.6M scenes (held-out S9/S11 rigs and CMU motions), per-frame robust triangulation of the detections on the variant's rig after its similarity alignment, as in Table 1; blank for the variants without cameras (Direct-F, Direct-3D). MPJPE CMU: blank, the TTR reads the Human3.6M-17 layout and the dome's scenes are COCO-19.".into(),
        "Held-out: `gcpose::learned::train::evaluate` on synthetic held-out scenes (S9/S11 and procedural rigs, held-out motions, 20 frames at 10 or 120 Hz): mean MPJPE of the TTR's own triangulated joints, medians over scenes of the worst rotation and worst focal error. Blank for Direct-F and Direct-3D (the evaluation gives them no camera errors and its MPJPE reads 0 for them).".into(),
        not_ranked.clone(),
    ];
    // Table 3, second half: the full TTR with each GC loss; (i) is Table 4's (h).
    let mut gc_rows = Vec::new();
    let mut bench_failures = Vec::new();
    for (k, l, ..) in PAPER_GC {
        let label = format!("({k}) {l}");
        let run = if k == "i" {
            full_run
                .take()
                .unwrap_or_else(|| Err("the full TTR was not trained".into()))
        } else {
            tick(&format!("training TTR with loss ({k}) {l}"));
            let (_, gc) = learned::gc_loss_setting(k);
            let r = learned::train_ttr(
                ttr::Variant::Full,
                gc,
                &budget,
                &work,
                &format!("gc_{k}"),
                &h36m,
            );
            if let Ok(r) = &r {
                seconds.set(seconds.get() + r.train_s);
                let _ = gcpose::io::write_atomic(
                    &dir.join(format!("learned/ttr_gc_{k}.manifest.json")),
                    r.manifest.as_bytes(),
                );
            }
            r
        };
        // A rig of a short budget may triangulate nothing on the benchmark: the row keeps
        // its training time and the reason goes into the notes.
        let cells = run.map(|r| match bench_figures(&h36m, &r.estimates) {
            Ok((m, rot, t)) => vec![
                num(m),
                Cell::Blank,
                num(rot),
                Cell::Blank,
                num(t),
                Cell::Number(r.train_s),
            ],
            Err(e) => {
                bench_failures.push(format!("{label}: {e}"));
                vec![
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Number(r.train_s),
                ]
            }
        });
        gc_rows.push(row(&label, cells));
    }
    let gc_notes = vec![
        format!(
            "Ours, as the TTR's training loss: the full TTR trained here with each loss setting (plus L_POSE and the camera supervision in every row; (a) has no geometric term), {} per setting; row (i) is Table 4's (h). MPJPE and worst rotation on the benchmark's Human3.6M scenes as in Table 4; time: the TTR's forward pass and the rig read-out per scene. Dome columns blank: the TTR reads the Human3.6M-17 layout.",
            budget.describe_ttr()
        ),
        not_ranked.clone(),
    ];
    let mut gc_notes = gc_notes;
    if !bench_failures.is_empty() {
        gc_notes.push(format!(
            "No benchmark figures (the rig triangulates no joint, or no alignment): {}.",
            bench_failures.join("; ")
        ));
    }
    // Table 5: the TER variants, one data set for all.
    tick("TER training data");
    let data = learned::ter_data(&budget);
    let mut ter_rows = Vec::new();
    let mut baseline = None;
    for (v, (label, ..)) in ter::Variant::ALL.iter().zip(&PAPER_TER[1..]) {
        tick(&format!("training TER {}", v.name()));
        let run = data
            .as_ref()
            .map_err(Clone::clone)
            .and_then(|d| learned::train_ter(*v, &budget, d, &h36m));
        let cells = run.map(|r| {
            seconds.set(seconds.get() + r.train_s);
            let bench: Option<Vec<f64>> = r.benchmark_mm.iter().map(|x| x.clone().ok()).collect();
            if baseline.is_none() {
                baseline = Some(r.held_out.per_frame_mm);
            }
            vec![
                bench.as_ref().map_or(Cell::Blank, |b| num(mean(b))),
                Cell::Blank,
                num(r.held_out.ter_mm),
                num(r.held_out.per_frame_mm),
                num(r.held_out.butterworth_mm),
                Cell::Number(r.train_s),
            ]
        });
        ter_rows.push(row(label, cells));
    }
    // (a): no TER, the per-frame triangulation (the same on every variant's held-out set).
    let per_frame: Option<Vec<f64>> = h36m
        .iter()
        .map(|s| {
            let (p, _) = methods::triangulate(s, &s.truth);
            methods::mpjpe_mm(&p, &s.joints, None)
        })
        .collect();
    ter_rows.insert(
        0,
        match (per_frame, baseline) {
            (Some(p), Some(b)) if !p.is_empty() => Row::computed(
                PAPER_TER[0].0,
                vec![
                    num(mean(&p)),
                    Cell::Blank,
                    num(b),
                    num(b),
                    Cell::Blank,
                    Cell::Blank,
                ],
            ),
            _ => Row::unavailable(
                PAPER_TER[0].0,
                "no TER variant trained, or no joints triangulated",
            ),
        },
    );
    let ter_notes = vec![
        format!("Ours: each TER variant trained here from scratch, {}; the weights are not kept.", budget.describe_ter()),
        "MPJPE Human3.6M: the benchmark's Human3.6M scenes, the TER on the per-frame robust triangulation with the true rig (calibrated), mean over scenes; (a) is that triangulation alone. MPJPE CMU: blank, the TER reads the Human3.6M-17 layout and the dome's scenes are COCO-19. Held-out: `gcpose::learned::ter_train::evaluate` (the TER, the per-frame triangulation it starts from, and a 6 Hz Butterworth on the same joints).".into(),
        not_ranked,
    ];
    let _ = std::fs::remove_dir_all(&work);
    let total = format!(
        "Training wall time of all the ablations' variants: {:.0} s.",
        seconds.get()
    );
    let with = |mut n: Vec<String>| {
        n.push(total.clone());
        n
    };
    Ablations {
        ttr: Some((ttr_rows, with(ttr_notes))),
        ter: Some((ter_rows, with(ter_notes))),
        gc: Some((gc_rows, with(gc_notes))),
    }
}

/// Steps of the progress bar per scene.
const STEPS_PER_SCENE: u64 = 2 + OBJECTIVES.len() as u64 + 3;

/// Checks the output folder: absent, empty, or a previous run's (it holds INDEX.md).
pub fn check_out(out: &Path) -> Result<(), String> {
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        return Err(format!(
            "--out {}: exists and is not a folder",
            out.display()
        ));
    }
    let empty = std::fs::read_dir(out)
        .map_err(|e| format!("--out {}: {e}", out.display()))?
        .next()
        .is_none();
    if empty || out.join("INDEX.md").is_file() {
        Ok(())
    } else {
        Err(format!(
            "--out {}: exists, is not empty and holds no INDEX.md of a previous run: nothing is overwritten (remove it or choose another folder)",
            out.display()
        ))
    }
}

/// The staging folder `.<name>.tmp<pid>` next to `out`.
fn staging(out: &Path) -> Result<PathBuf, String> {
    let name = out
        .file_name()
        .ok_or_else(|| format!("--out {}: not a folder name", out.display()))?;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut tmp = std::ffi::OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".tmp{}", std::process::id()));
    let tmp = parent.join(tmp);
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    Ok(tmp)
}

/// Moves the finished staging folder to `out`; a previous run there is replaced only once
/// the new one is complete.
fn commit(tmp: &Path, out: &Path) -> Result<(), String> {
    let io = |e: std::io::Error| format!("{}: {e}", out.display());
    if out.is_dir() {
        let mut old = tmp.as_os_str().to_owned();
        old.push(".old");
        let old = PathBuf::from(old);
        std::fs::rename(out, &old).map_err(io)?;
        if let Err(e) = std::fs::rename(tmp, out) {
            // Put the previous run back.
            let _ = std::fs::rename(&old, out);
            return Err(io(e));
        }
        std::fs::remove_dir_all(&old).map_err(io)?;
    } else {
        if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(p).map_err(io)?;
        }
        std::fs::rename(tmp, out).map_err(io)?;
    }
    Ok(())
}

/// Removes the staging folder unless the run committed it.
struct Cleanup(PathBuf);
impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn git_commit(root: &Path) -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(root)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let head = run(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown (not a git checkout)".into());
    let dirty =
        run(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    if dirty {
        format!("{head} (with uncommitted changes)")
    } else {
        head
    }
}

fn utc_now() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M UTC"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// Runs everything and writes `cfg.out`.
pub fn run(cfg: &Config) -> Result<Written, String> {
    let start = std::time::Instant::now();
    check_out(&cfg.out)?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let tmp = staging(&cfg.out)?;
    let _cleanup = Cleanup(tmp.clone());
    let scenes = bench::scenes(&bench::Sources {
        root: root.clone(),
        quick: cfg.quick,
        h36m: cfg.h36m.clone(),
        panoptic: cfg.panoptic.clone(),
    })?;
    // The learned rows: per scene one step, then one per trained variant (8 TTR, 8 GC
    // losses, the TER's data and 7 TER variants).
    let learned_steps = if cfg!(feature = "learned") {
        scenes.len() as u64 + 24
    } else {
        0
    };
    let total = scenes.len() as u64 * STEPS_PER_SCENE + 2 + learned_steps;
    let bar = if cfg.progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg}")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    let tick = |msg: &str| {
        bar.set_message(msg.to_string());
        bar.inc(1);
    };
    #[allow(unused_mut)]
    let mut results: Vec<SceneResult> = scenes
        .iter()
        .enumerate()
        .map(|(k, s)| run_scene(s, k as u64, &tick))
        .collect();
    #[cfg(feature = "learned")]
    let ablations = {
        let models = learned::load(&root);
        for (k, (s, r)) in scenes.iter().zip(results.iter_mut()).enumerate() {
            tick(&format!("{}: TTR, TTR + BA, TER", s.name));
            run_learned_scene(s, r, &models, k as u64);
        }
        run_ablations(&scenes, cfg.quick, &tmp, &tick)
    };
    #[cfg(not(feature = "learned"))]
    let ablations = Ablations::default();

    tick("peers (paper-repro/peers.py)");
    std::fs::create_dir_all(tmp.join("peers")).map_err(|e| e.to_string())?;
    let export = json!({
        "format": "gcpose-paper-repro-observations",
        "version": 1,
        "scenes": results.iter().filter_map(|r| r.export.clone()).collect::<Vec<_>>(),
    });
    let input = tmp.join("peers/observations.json");
    std::fs::write(
        &input,
        serde_json::to_string(&export).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", input.display()))?;
    let peer = peers::run(&root, &input, &tmp.join("peers/results.json"));

    tick("tables and figures");
    let tables = vec![
        table_extrinsics(&results),
        table_peers(&results, &peer),
        table_gc_ablation(&results, ablations.gc),
        table_ttr_ablation(ablations.ttr),
        table_ter_ablation(ablations.ter),
        table_mpjpe(&results, Group::H36m),
        table_mpjpe(&results, Group::Panoptic),
    ];
    let mut files = vec!["peers/observations.json".to_string()];
    if tmp.join("peers/results.json").is_file() {
        files.push("peers/results.json".into());
    }
    if let Ok(dir) = std::fs::read_dir(tmp.join("learned")) {
        let mut names: Vec<String> = dir
            .filter_map(|e| e.ok())
            .map(|e| format!("learned/{}", e.file_name().to_string_lossy()))
            .collect();
        names.sort();
        files.extend(names);
    }
    for t in &tables {
        for (ext, text) in [("md", t.markdown()), ("json", t.json()), ("csv", t.csv())] {
            let name = format!("{}.{ext}", t.id);
            gcpose::io::write_atomic(&tmp.join(&name), text.as_bytes())
                .map_err(|e| e.to_string())?;
            files.push(name);
        }
    }
    let figures = figures(&scenes, &results);
    std::fs::create_dir_all(tmp.join("figures")).map_err(|e| e.to_string())?;
    for (name, svg) in &figures {
        let name = format!("figures/{name}");
        gcpose::io::write_atomic(&tmp.join(&name), svg.as_bytes()).map_err(|e| e.to_string())?;
        files.push(name);
    }
    let index = index(
        cfg,
        &root,
        &tables,
        &figures,
        &scenes,
        start.elapsed().as_secs_f64(),
    );
    gcpose::io::write_atomic(&tmp.join("INDEX.md"), index.as_bytes()).map_err(|e| e.to_string())?;
    files.push("INDEX.md".into());
    commit(&tmp, &cfg.out)?;
    bar.finish_with_message(format!("done in {:.0} s", start.elapsed().as_secs_f64()));
    Ok(Written { tables, files })
}

fn index(
    cfg: &Config,
    root: &Path,
    tables: &[Table],
    figures: &[(String, String)],
    scenes: &[Scene],
    secs: f64,
) -> String {
    let mut s = String::from("# gcpose paper-repro run\n\n");
    s += &format!("- command: `{}`\n", cfg.command);
    s += &format!("- commit: `{}`\n", git_commit(root));
    s += &format!("- date: {}\n", utc_now());
    s += &format!(
        "- mode: {}\n",
        if cfg.quick {
            "--quick (the small cut)"
        } else {
            "full"
        }
    );
    s += &format!("- wall time: {secs:.0} s\n");
    s += &format!(
        "- scenes ({}): {}\n\n",
        scenes.len(),
        scenes
            .iter()
            .map(|sc| format!(
                "{} (CMU {}, {} cameras, {} frames, {})",
                sc.name,
                sc.motion,
                sc.truth.len(),
                sc.joints.len(),
                sc.layout.name()
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    s += "Protocol and differences from the paper: `paper-repro/README.md`.\n\n## Tables\n\n";
    for t in tables {
        s += &format!(
            "- {}: [{id}.md]({id}.md), [{id}.json]({id}.json), [{id}.csv]({id}.csv)\n",
            t.title,
            id = t.id
        );
    }
    s += "\n## Figures\n\n";
    for (name, _) in figures {
        s += &format!("- [figures/{name}](figures/{name})\n");
    }
    s += "\n## Peers' input and output\n\n- [peers/observations.json](peers/observations.json) (what `paper-repro/peers.py` reads)\n";
    s += "- peers/results.json (what it wrote, when it ran)\n";
    s
}

/// The objectives of Table 1, from the 8-point init.
const TABLE1_OBJECTIVES: [&str; 4] = ["a", "c", "f", "i"];

/// Table 1's rows: key, label.
const TABLE1_ROWS: [(&str, &str); 7] = [
    ("8pt", "RANSAC 8-point, E + cheirality, rotation averaging"),
    (
        "8pt_sampson",
        "8-point + Sampson (each F refined on the Sampson error, then chained)",
    ),
    ("8pt_a", "BA from the 8-point init (reprojection)"),
    ("8pt_c", "BA + GB-2"),
    ("8pt_f", "BA + GB-2/3"),
    ("8pt_i", "BA + GB-2/3/4"),
    ("calibrate", "`gcpose calibrate` (full pipeline)"),
];

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The scenes of `group` and, for `key`, the metrics of those where the method succeeded,
/// or why none did.
fn collect<'a>(
    results: &'a [SceneResult],
    group: Group,
    key: &str,
) -> (Vec<&'a Metrics>, Vec<String>) {
    let mut ok = Vec::new();
    let mut failed = Vec::new();
    for r in results.iter().filter(|r| r.group == group) {
        match r.methods.get(key) {
            Some(Ok(m)) => ok.push(m),
            Some(Err(e)) => failed.push(format!("{}: {e}", r.name)),
            None => failed.push(format!("{}: not run", r.name)),
        }
    }
    (ok, failed)
}

fn rig_row(results: &[SceneResult], group: Group, key: &str, label: &str) -> Row {
    let (ok, failed) = collect(results, group, key);
    if ok.is_empty() {
        return Row::unavailable(label, failed.join("; "));
    }
    let n = ok.len() + failed.len();
    let col = |f: &dyn Fn(&Metrics) -> f64| ok.iter().map(|m| f(m)).collect::<Vec<f64>>();
    let worst = col(&|m| m.rotation_deg[1]).into_iter().fold(0.0, f64::max);
    let focal = col(&|m| m.focal_pct).into_iter().fold(0.0, f64::max);
    Row::computed(
        label,
        vec![
            Cell::Number(mean(&col(&|m| m.rotation_deg[0]))),
            Cell::Number(worst),
            Cell::Number(mean(&col(&|m| m.translation_dir_deg))),
            Cell::Number(mean(&col(&|m| m.centre_pct))),
            Cell::Number(focal),
            Cell::Number(mean(&col(&|m| m.mpjpe_mm))),
            Cell::Number(mean(&col(&|m| m.fit_px))),
            Cell::Number(mean(&col(&|m| m.time_s))),
            Cell::Text(if failed.is_empty() {
                format!("{n}/{n}")
            } else {
                format!("{}/{n} (failed: {})", ok.len(), failed.join("; "))
            }),
        ],
    )
}

fn groups(results: &[SceneResult]) -> Vec<Group> {
    let mut g = Vec::new();
    for r in results {
        if !g.contains(&r.group) {
            g.push(r.group);
        }
    }
    g
}

fn table_extrinsics(results: &[SceneResult]) -> Table {
    let mut t = table_extrinsics_rows(results);
    for r in results {
        if let Some(c) = &r.init_choice {
            t.notes
                .push(format!("{}: `calibrate --init ttr`: {c}.", r.name));
        }
    }
    t
}

fn table_extrinsics_rows(results: &[SceneResult]) -> Table {
    let mut sections = Vec::new();
    for g in groups(results) {
        let mut rows: Vec<Row> = TABLE1_ROWS
            .iter()
            .map(|(k, l)| rig_row(results, g, k, l))
            .collect();
        if cfg!(feature = "learned") {
            rows.insert(6, rig_row(results, g, "ttr", "TTR alone (shipped weights)"));
            rows.insert(
                7,
                rig_row(
                    results,
                    g,
                    "ttr_ba",
                    "TTR + BA (`gcpose calibrate --init ttr`)",
                ),
            );
        } else {
            rows.insert(6, Row::learned("TTR alone", "TTR weights"));
            rows.insert(7, Row::learned("TTR + BA", "TTR weights"));
        }
        rows.push(rig_row(
            results,
            g,
            "known_k",
            "known intrinsics (`gcpose calibrate` given the true K): upper bound",
        ));
        sections.push(Section {
            heading: format!("ours, synthetic keypoints: {}", g.name()),
            rows,
        });
    }
    Table {
        id: "table1_extrinsics".into(),
        title: "Table 1 (new): camera extrinsics, made quantitative".into(),
        columns: [
            "median rotation (°)",
            "worst rotation (°)",
            "translation direction (°)",
            "centre (% of rig diameter)",
            "worst focal (%)",
            "MPJPE (mm)",
            "fit (px)",
            "time (s)",
            "scenes",
        ]
        .map(String::from)
        .to_vec(),
        digits: vec![2, 2, 2, 2, 1, 1, 2, 1, 0],
        sections,
        notes: vec![
            "Each cell is the mean over the group's scenes (worst rotation and worst focal: the worst over them). Rotation and centre errors after a similarity alignment of the camera centres onto the truth (Umeyama); translation direction: the median over camera pairs of the angle between the estimated and true relative translations; focal: the worst camera's |f - f*| / f*.".into(),
            "MPJPE: per-frame robust triangulation of the same detections with the method's rig (the same triangulator for every row), mapped into the true world by the rig's similarity alignment; 17 (Human3.6M) or 19 (COCO-19) joints.".into(),
            "Fit: the median reprojection error (px) of that triangulation over the observations (outliers counted at the 30 px threshold), at most 100 frames per scene: how well the rig explains the detections, the quantity a bundle adjustment lowers.".into(),
            "Time: wall time from the detections (the rows after the 8-point one include its time). The paper shows this comparison only as a figure of frustums (figures/frustums_*.svg).".into(),
            "TTR alone: the shipped TTR (weights/ttr.safetensors) on at most 100 evenly spaced frames of the detections, its rig (camera 0's frame, unit baseline) evaluated like the other rows (the similarity alignment fixes the gauge). TTR + BA: `gcpose calibrate --init ttr`, the TTR's rig scored beside the classical initial rig by the multi-view score and the better one refined (its time includes the TTR's). The shipped TTR reads the Human3.6M-17 layout: on the dome's COCO-19 scenes both rows are not computed, with that reason. Without the cargo feature `learned` both rows are marked, not computed.".into(),
            "Every objective uses soft-L1 at 5 px and frees one focal length per camera (principal points at the image centres); the BA rows have one outlier round at 30 px. The GC rows start from the 8-point init, like the BA row. The 8-point rig's focal lengths come from Bougnoux's formula on the 8-point F (no field-of-view search): a bundle adjustment from it lowers the fit but can end farther from the truth than its start (the Human3.6M rows of the committed run).".into(),
        ],
    }
}

fn pair_stats(v: &[(f64, f64, f64)]) -> Vec<Cell> {
    let mut r: Vec<f64> = v.iter().map(|x| x.0).collect();
    let mut d: Vec<f64> = v.iter().map(|x| x.1).collect();
    let t: Vec<f64> = v.iter().map(|x| x.2).collect();
    let med = |x: &mut Vec<f64>| gcpose::check::median(x).unwrap_or(f64::NAN);
    let max = |x: &[f64]| x.iter().cloned().fold(f64::NAN, f64::max);
    vec![
        Cell::Number(med(&mut r)),
        Cell::Number(max(&r)),
        Cell::Number(med(&mut d)),
        Cell::Number(max(&d)),
        Cell::Number(1e3 * mean(&t)),
    ]
}

fn table_peers(results: &[SceneResult], peer: &peers::PeerRun) -> Table {
    let mut pair_rows = Vec::new();
    let crate_version = format!("gcpose {}", env!("CARGO_PKG_VERSION"));
    for (key, label) in [
        ("8pt", "ours: RANSAC 8-point F, E = K2ᵀ F K1, cheirality"),
        (
            "lo7",
            "ours: LO-RANSAC 7-point F (`gcpose calibrate`), E, cheirality",
        ),
    ] {
        let v: Vec<(f64, f64, f64)> = results
            .iter()
            .flat_map(|r| {
                r.our_pairs
                    .iter()
                    .filter(|p| p.0 == key)
                    .map(|p| (p.1, p.2, p.3))
            })
            .collect();
        let mut cells = pair_stats(&v);
        cells.push(Cell::Text(crate_version.clone()));
        pair_rows.push(Row::computed(label, cells));
    }
    let peer_methods = [
        (
            "opencv_f_magsac",
            "OpenCV findFundamentalMat USAC_MAGSAC, E = K2ᵀ F K1, recoverPose",
            "opencv",
        ),
        (
            "opencv_e_magsac",
            "OpenCV findEssentialMat USAC_MAGSAC + recoverPose",
            "opencv",
        ),
        (
            "poselib_f",
            "PoseLib estimate_fundamental, E = K2ᵀ F K1, recoverPose",
            "poselib",
        ),
        (
            "poselib_relpose",
            "PoseLib estimate_relative_pose",
            "poselib",
        ),
    ];
    let mut ba_rows = Vec::new();
    {
        let mut rot: Vec<(f64, f64, f64)> = Vec::new();
        let mut ok = 0;
        for r in results {
            if let Some(Ok(m)) = r.methods.get("ba_huber") {
                rot.push((m.rotation_deg[0], m.rotation_deg[1], m.time_s));
                ok += 1;
            }
        }
        if ok > 0 {
            ba_rows.push(Row::computed(
                "ours: `gcpose::solve::refine` (sparse LM, Schur)",
                vec![
                    Cell::Number(mean(&rot.iter().map(|x| x.0).collect::<Vec<_>>())),
                    Cell::Number(rot.iter().map(|x| x.1).fold(0.0, f64::max)),
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Number(1e3 * mean(&rot.iter().map(|x| x.2).collect::<Vec<_>>())),
                    Cell::Text(crate_version.clone()),
                ],
            ));
        } else {
            ba_rows.push(Row::unavailable(
                "ours: `gcpose::solve::refine`",
                "no 8-point start",
            ));
        }
    }
    let mut notes = vec![
        "Every method reads the same pooled correspondences per camera pair (peers/observations.json) and the same RANSAC threshold (0.6% of the image diagonal); every method is given the true K to turn F into E or to estimate E (so that relative poses can be compared). Errors are against the true relative pose of each pair, over every pair of every scene.".into(),
        "Bundle adjustment: the same start (the 8-point rig and its robust triangulation), the same inlier observations, Huber at 5 px, unweighted, one focal length per camera free, principal points fixed; rotation errors are per camera after a similarity alignment of the centres (median: mean over scenes of the per-scene median; worst: over all scenes).".into(),
    ];
    match peer {
        peers::PeerRun::Failed(why) => {
            for (_, label, _) in peer_methods {
                pair_rows.push(Row::unavailable(
                    label,
                    format!("peers.py did not run: {why}"),
                ));
            }
            ba_rows.push(Row::unavailable(
                "pycolmap bundle_adjustment (Ceres)",
                format!("peers.py did not run: {why}"),
            ));
        }
        peers::PeerRun::Done(v) => {
            let versions = v.get("versions").cloned().unwrap_or(Value::Null);
            let missing: Vec<String> = v
                .get("missing")
                .and_then(|m| m.as_array())
                .map(|a| {
                    a.iter()
                        .filter_map(|x| x.as_str().map(String::from))
                        .collect()
                })
                .unwrap_or_default();
            if !missing.is_empty() {
                notes.push(format!("Python packages missing: {} (install them in paper-repro/.venv, see paper-repro/README.md).", missing.join(", ")));
            }
            let scenes = v
                .get("scenes")
                .and_then(|s| s.as_array())
                .cloned()
                .unwrap_or_default();
            for (key, label, pkg) in peer_methods {
                let ver = versions.get(pkg).and_then(|x| x.as_str());
                let Some(ver) = ver else {
                    pair_rows.push(Row::unavailable(label, format!("{pkg} is not installed")));
                    continue;
                };
                let mut vals = Vec::new();
                let mut errors = Vec::new();
                for sc in &scenes {
                    let name = sc.get("name").and_then(|n| n.as_str()).unwrap_or("");
                    let Some(r) = results.iter().find(|r| r.name == name) else {
                        continue;
                    };
                    for p in sc
                        .get("pairs")
                        .and_then(|p| p.as_array())
                        .into_iter()
                        .flatten()
                    {
                        let (Some(i), Some(j)) = (
                            p.get("i").and_then(|x| x.as_u64()),
                            p.get("j").and_then(|x| x.as_u64()),
                        ) else {
                            continue;
                        };
                        let Some(m) = p.get(key) else { continue };
                        if let Some(e) = m.get("error").and_then(|e| e.as_str()) {
                            errors.push(format!("{name} {i}-{j}: {e}"));
                            continue;
                        }
                        let (Some(rr), Some(tt), Some(t)) = (
                            m.get("R").and_then(peers::matrix),
                            m.get("t").and_then(peers::vector),
                            m.get("time_s").and_then(|x| x.as_f64()),
                        ) else {
                            continue;
                        };
                        let truth = true_relative(&r.truth, i as usize, j as usize);
                        let (er, ed) = pose_errors(&rr, &tt, &truth.r, &truth.t);
                        vals.push((er, ed, t));
                    }
                }
                if vals.is_empty() {
                    pair_rows.push(Row::unavailable(
                        label,
                        format!("no pair estimated: {}", errors.join("; ")),
                    ));
                } else {
                    let mut cells = pair_stats(&vals);
                    cells.push(Cell::Text(format!("{pkg} {ver}")));
                    pair_rows.push(Row::computed(label, cells));
                    if !errors.is_empty() {
                        notes.push(format!(
                            "{label}: failed on {} pairs ({}).",
                            errors.len(),
                            errors.join("; ")
                        ));
                    }
                }
            }
            match versions.get("pycolmap").and_then(|x| x.as_str()) {
                None => ba_rows.push(Row::unavailable(
                    "pycolmap bundle_adjustment (Ceres)",
                    "pycolmap is not installed",
                )),
                Some(ver) => {
                    let mut per = Vec::new();
                    let mut errors = Vec::new();
                    for sc in &scenes {
                        let name = sc.get("name").and_then(|n| n.as_str()).unwrap_or("");
                        let Some(r) = results.iter().find(|r| r.name == name) else {
                            continue;
                        };
                        let Some(ba) = sc.get("ba") else { continue };
                        if let Some(e) = ba.get("error").and_then(|e| e.as_str()) {
                            errors.push(format!("{name}: {e}"));
                            continue;
                        }
                        let cams = ba
                            .get("cameras")
                            .and_then(|c| c.as_array())
                            .cloned()
                            .unwrap_or_default();
                        let mut rig = r.truth.clone();
                        let mut complete = cams.len() == rig.len();
                        for (c, j) in rig.cameras.iter_mut().zip(&cams) {
                            match (
                                j.get("R").and_then(peers::matrix),
                                j.get("t").and_then(peers::vector),
                                j.get("f").and_then(|f| f.as_f64()),
                            ) {
                                (Some(rr), Some(tt), Some(f)) => {
                                    c.pose = gcpose::camera::Pose { r: rr, t: tt };
                                    c.intrinsics.fx = f;
                                    c.intrinsics.fy = f;
                                }
                                _ => complete = false,
                            }
                        }
                        let t = ba
                            .get("time_s")
                            .and_then(|x| x.as_f64())
                            .unwrap_or(f64::NAN);
                        if complete {
                            if let Ok(e) = gcpose::eval::compare_rigs(&rig, &r.truth) {
                                if let Some(s) = e.rotation_deg {
                                    per.push((s.median, s.max, t));
                                }
                            }
                        }
                    }
                    if per.is_empty() {
                        ba_rows.push(Row::unavailable(
                            "pycolmap bundle_adjustment (Ceres)",
                            format!("no scene solved: {}", errors.join("; ")),
                        ));
                    } else {
                        ba_rows.push(Row::computed(
                            "pycolmap bundle_adjustment (Ceres)",
                            vec![
                                Cell::Number(mean(&per.iter().map(|x| x.0).collect::<Vec<_>>())),
                                Cell::Number(per.iter().map(|x| x.1).fold(0.0, f64::max)),
                                Cell::Blank,
                                Cell::Blank,
                                Cell::Number(
                                    1e3 * mean(&per.iter().map(|x| x.2).collect::<Vec<_>>()),
                                ),
                                Cell::Text(format!("pycolmap {ver}")),
                            ],
                        ));
                    }
                }
            }
        }
    }
    Table {
        id: "table2_peers".into(),
        title: "Table 2 (new): peers in the same run".into(),
        columns: [
            "median rotation (°)",
            "worst rotation (°)",
            "median translation direction (°)",
            "worst translation direction (°)",
            "time (ms)",
            "version",
        ]
        .map(String::from)
        .to_vec(),
        digits: vec![2, 2, 2, 2, 1, 0],
        sections: vec![
            Section {
                heading: "relative pose per camera pair (true K given)".into(),
                rows: pair_rows,
            },
            Section {
                heading: "bundle adjustment, same start and observations".into(),
                rows: ba_rows,
            },
        ],
        notes,
    }
}

/// The paper's GC ablation (its Table 3): setting, H36M and CMU MPJPE.
const PAPER_GC: [(&str, &str, f64, f64); 9] = [
    ("a", "No-geo (pose only)", 40.2, 38.5),
    ("b", "Sampson distance", 25.8, 14.9),
    ("c", "w/ GB-2", 25.3, 14.7),
    ("d", "w/ GB-3", 25.9, 15.1),
    ("e", "w/ GB-4", 26.2, 15.4),
    ("f", "GB-2 + GB-3", 24.0, 13.7),
    ("g", "GB-2 + GB-4", 24.1, 13.8),
    ("h", "GB-3 + GB-4", 24.5, 14.1),
    ("i", "Full GC", 22.5, 12.8),
];

/// The mean of the own-joint MPJPE of objective `key` over the group's scenes (`None` unless
/// it succeeded on every one).
fn own_mpjpe(results: &[SceneResult], g: Group, key: &str) -> Option<f64> {
    let (ok, failed) = collect(results, g, key);
    if ok.is_empty() || !failed.is_empty() {
        return None;
    }
    let v: Option<Vec<f64>> = ok.iter().map(|m| m.own_mpjpe_mm).collect();
    v.map(|v| mean(&v))
}

fn table_gc_ablation(results: &[SceneResult], trained: Option<Rows>) -> Table {
    let gs = groups(results);
    let mut ours = Vec::new();
    let settings = std::iter::once((
        "init",
        "start: LO-RANSAC 7-point, field-of-view search, robust triangulation (no refinement)"
            .to_string(),
    ))
    .chain(PAPER_GC.iter().map(|(key, setting, _, _)| {
        (
            *key,
            format!(
                "({key}) {}",
                match *key {
                    "a" => "reprojection only (pose only)",
                    "b" => "reprojection + Sampson",
                    _ => setting,
                }
            ),
        )
    }));
    for (key, label) in settings {
        let mut cells = Vec::new();
        let mut failed = Vec::new();
        for g in [Group::H36m, Group::Panoptic] {
            if !gs.contains(&g) {
                cells.push(Cell::Blank);
                continue;
            }
            match own_mpjpe(results, g, key) {
                Some(v) => cells.push(Cell::Number(v)),
                None => {
                    cells.push(Cell::Blank);
                    failed.extend(collect(results, g, key).1);
                }
            }
        }
        for g in [Group::H36m, Group::Panoptic] {
            let (ok, _) = collect(results, g, key);
            cells.push(if ok.is_empty() {
                Cell::Blank
            } else {
                Cell::Number(ok.iter().map(|m| m.rotation_deg[1]).fold(0.0, f64::max))
            });
        }
        let (ok, _) = collect(results, Group::H36m, key);
        cells.push(if ok.is_empty() {
            Cell::Blank
        } else {
            Cell::Number(mean(&ok.iter().map(|m| m.time_s).collect::<Vec<_>>()))
        });
        // The training time column is the learned rows'.
        cells.push(Cell::Blank);
        if failed.is_empty() {
            ours.push(Row::computed(label, cells));
        } else {
            ours.push(Row::unavailable(label, failed.join("; ")));
        }
    }
    let (learned, learned_notes) = trained.unwrap_or_else(|| {
        (
            PAPER_GC
                .iter()
                .map(|(k, s, _, _)| {
                    Row::learned(format!("({k}) {s}"), "TTR trained with this loss")
                })
                .collect(),
            Vec::new(),
        )
    });
    let paper: Vec<Row> = PAPER_GC
        .iter()
        .map(|(k, s, h, c)| {
            Row::paper(
                format!("({k}) {s}"),
                vec![
                    Cell::Number(*h),
                    Cell::Number(*c),
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Blank,
                    Cell::Blank,
                ],
            )
        })
        .collect();
    let mut notes = vec![
        "Ours: the objective of the nonlinear least squares from the same start (the first row: the stages 2-5 of `gcpose calibrate` rebuilt from the library; the 8-point start of Table 1 is turned inside out on the Human3.6M rigs, see there), soft-L1 at 5 px on every family, one focal length per camera free, one outlier round at 30 px on the reprojection error). The camera-only families (Sampson, GB-2/3/4) sit beside the reprojection error, which every row keeps: without it there are no joints to measure. MPJPE: the bundle adjustment's own joints after the rig's similarity alignment, mean over the group's scenes; worst rotation: over them.".into(),
        "Paper: the same losses as the TTR's training loss, on real images; its CMU column is CMU Panoptic (ours: the Panoptic-style dome).".into(),
    ];
    notes.extend(learned_notes);
    for g in gs {
        let m = |k: &str| own_mpjpe(results, g, k);
        let verdict = |claim: &str, holds: Option<bool>, detail: String| {
            format!(
                "{}: paper's claim \"{claim}\": {} ({detail}).",
                g.name(),
                match holds {
                    Some(true) => "holds on our benchmark",
                    Some(false) => "does not hold on our benchmark",
                    None => "cannot be checked (a row failed)",
                }
            )
        };
        let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1} mm"));
        let (b, c, d, e, i) = (m("b"), m("c"), m("d"), m("e"), m("i"));
        notes.push(verdict(
            "GB-2 beats Sampson",
            b.zip(c).map(|(b, c)| c < b),
            format!("(c) {} against (b) {}", f(c), f(b)),
        ));
        notes.push(verdict(
            "GB-3 alone is worse than GB-2",
            c.zip(d).map(|(c, d)| d > c),
            format!("(d) {} against (c) {}", f(d), f(c)),
        ));
        notes.push(verdict(
            "GB-4 alone is worse than GB-2",
            c.zip(e).map(|(c, e)| e > c),
            format!("(e) {} against (c) {}", f(e), f(c)),
        ));
        let all: Option<Vec<f64>> = PAPER_GC.iter().map(|(k, ..)| m(k)).collect();
        notes.push(verdict(
            "the full GC is best",
            all.as_ref().zip(i).map(|(a, i)| a.iter().all(|v| i <= *v)),
            format!(
                "(i) {} against the best of (a)-(h) {}",
                f(i),
                f(all.map(|a| a[..8].iter().cloned().fold(f64::INFINITY, f64::min)))
            ),
        ));
    }
    Table {
        id: "table3_gc_ablation".into(),
        title: "Table 3: ablation of the GC components".into(),
        columns: [
            "MPJPE Human3.6M rigs (mm)",
            "MPJPE CMU / dome (mm)",
            "worst rotation Human3.6M (°)",
            "worst rotation dome (°)",
            "time Human3.6M (s)",
            "training (s)",
        ]
        .map(String::from)
        .to_vec(),
        digits: vec![1, 1, 2, 2, 1, 1],
        sections: vec![
            Section {
                heading:
                    "ours, synthetic keypoints: as the objective of the nonlinear least squares"
                        .into(),
                rows: ours,
            },
            Section {
                heading: "ours: as the TTR's training loss".into(),
                rows: learned,
            },
            Section {
                heading: "paper, real images".into(),
                rows: paper,
            },
        ],
        notes,
    }
}

/// Tables 4 and 5: our rows (trained here, feature `learned`) or their marks, and the
/// paper's. `columns` after the paper's two; the paper's rows leave them blank.
fn learned_table(
    id: &str,
    title: &str,
    paper: &[(&str, f64, f64)],
    columns: &[&str],
    ours: Option<Rows>,
    needs: &str,
) -> Table {
    let (rows, notes) = ours.unwrap_or_else(|| {
        (
            paper.iter().map(|(l, _, _)| Row::learned(*l, needs)).collect(),
            vec!["Every row of ours needs the learned path (`--features learned`) and the shipped weights; this build has no feature `learned`, so nothing is computed.".into()],
        )
    });
    let mut cols = vec!["MPJPE Human3.6M (mm)", "MPJPE CMU (mm)"];
    cols.extend(columns);
    Table {
        id: id.into(),
        title: title.into(),
        digits: vec![1; cols.len()],
        columns: cols.into_iter().map(String::from).collect(),
        sections: vec![
            Section {
                heading: "ours".into(),
                rows,
            },
            Section {
                heading: "paper, real images".into(),
                rows: paper
                    .iter()
                    .map(|(l, h, c)| {
                        let mut cells = vec![Cell::Number(*h), Cell::Number(*c)];
                        cells.extend(std::iter::repeat_n(Cell::Blank, columns.len()));
                        Row::paper(*l, cells)
                    })
                    .collect(),
            },
        ],
        notes,
    }
}

fn table_ttr_ablation(ours: Option<Rows>) -> Table {
    learned_table(
        "table4_ttr_ablation",
        "Table 4: ablation of the TTR",
        &PAPER_TTR,
        &[
            "worst rotation Human3.6M (°)",
            "held-out MPJPE, TTR joints (mm)",
            "held-out median worst rotation (°)",
            "held-out median worst focal (%)",
            "training (s)",
        ],
        ours,
        "TTR variants",
    )
}

fn table_ter_ablation(ours: Option<Rows>) -> Table {
    learned_table(
        "table5_ter_ablation",
        "Table 5: ablation of the TER",
        &PAPER_TER,
        &[
            "held-out MPJPE, TER (mm)",
            "held-out MPJPE, per frame (mm)",
            "held-out MPJPE, Butterworth 6 Hz (mm)",
            "training (s)",
        ],
        ours,
        "TER variants",
    )
}

fn table_mpjpe(results: &[SceneResult], g: Group) -> Table {
    let rs: Vec<&SceneResult> = results.iter().filter(|r| r.group == g).collect();
    let mut columns: Vec<String> = rs.iter().map(|r| r.name.clone()).collect();
    columns.push("Mean".into());
    let row = |label: &str, f: &dyn Fn(&SceneResult) -> Result<f64, String>| -> Row {
        let mut cells = Vec::new();
        let mut vals = Vec::new();
        let mut failed = Vec::new();
        for r in &rs {
            match f(r) {
                Ok(v) => {
                    vals.push(v);
                    cells.push(Cell::Number(v));
                }
                Err(e) => failed.push(format!("{}: {e}", r.name)),
            }
        }
        if !failed.is_empty() {
            return Row::unavailable(label, failed.join("; "));
        }
        cells.push(Cell::Number(mean(&vals)));
        Row::computed(label, cells)
    };
    let method = |key: &'static str, own: bool| {
        move |r: &SceneResult| -> Result<f64, String> {
            match r.methods.get(key) {
                Some(Ok(m)) => {
                    if own {
                        m.own_mpjpe_mm.ok_or_else(|| "no joints".to_string())
                    } else {
                        Ok(m.mpjpe_mm)
                    }
                }
                Some(Err(e)) => Err(e.clone()),
                None => Err("not run".into()),
            }
        }
    };
    let learned_mpjpe = |key: &'static str| {
        move |r: &SceneResult| -> Result<f64, String> {
            r.learned_mpjpe
                .get(key)
                .cloned()
                .unwrap_or_else(|| Err("not run".into()))
        }
    };
    let ours = vec![
        row(
            "calibrated (true rig), per frame: robust triangulation",
            &|r| r.truth_mpjpe_mm[0].ok_or_else(|| "no joints".into()),
        ),
        row(
            "calibrated (true rig), classical motion pass (bone lengths)",
            &|r| r.truth_mpjpe_mm[1].ok_or_else(|| "motion pass failed".into()),
        ),
        row(
            "uncalibrated (`gcpose calibrate`), per frame: robust triangulation on its rig",
            &method("calibrate", false),
        ),
        row(
            "uncalibrated (`gcpose calibrate`), classical motion pass (its joints)",
            &method("calibrate", true),
        ),
        row(
            "uncalibrated, BA + GB-2/3/4 from the 8-point init, its joints",
            &method("i", true),
        ),
        if cfg!(feature = "learned") {
            row(
                "uncalibrated, TTR per frame: robust triangulation on the shipped TTR's rig",
                &method("ttr", false),
            )
        } else {
            Row::learned("uncalibrated, TTR per frame", "TTR weights")
        },
        if cfg!(feature = "learned") {
            row(
                "uncalibrated, TTR + TER (temporal): the shipped TER on that triangulation",
                &learned_mpjpe("ttr_ter"),
            )
        } else {
            Row::learned("uncalibrated, TTR + TER (temporal)", "TTR and TER weights")
        },
        if cfg!(feature = "learned") {
            row(
                "uncalibrated, TER on the classical per-frame joints (`gcpose calibrate`'s rig)",
                &learned_mpjpe("calibrate_ter"),
            )
        } else {
            Row::learned(
                "uncalibrated, TER on the classical per-frame joints",
                "TER weights",
            )
        },
    ];
    let paper: Vec<Row> = match g {
        Group::H36m => vec![
            (
                "Our Method ○ (no intrinsics, no extrinsics; per frame)",
                22.5,
            ),
            ("Our Method ○★ (temporal)", 19.6),
            ("Zhang et al. 2024 (geometry) ● (best calibrated)", 17.4),
            ("Iskakov et al. ● (learnable triangulation)", 20.8),
            ("Ma et al. (PPT) ○ (best uncalibrated peer)", 24.4),
        ],
        Group::Panoptic => vec![
            ("Our Method ○ (per frame)", 12.8),
            ("Our Method ○★ (temporal)", 10.6),
            ("Zhang et al. 2024 (geometry) ● (best calibrated)", 11.2),
            ("Iskakov et al. algebraic ●", 21.3),
            ("Iskakov et al. volumetric ●", 13.7),
            ("Jiang et al. ◇ (no extrinsics)", 24.2),
        ],
    }
    .into_iter()
    .map(|(l, v)| {
        let mut cells = vec![Cell::Blank; rs.len()];
        cells.push(Cell::Number(v));
        Row::paper(l, cells)
    })
    .collect();
    let mut notes = vec![
        "Ours: MPJPE in mm over every joint estimated (17 Human3.6M joints / 19 COCO-19 joints), after the rig's similarity alignment onto the true rig for the uncalibrated rows (the true world directly for the calibrated rows). Columns: our scenes (held-out rigs and CMU motions), not the paper's Human3.6M actions; the paper's rows give only its mean.".into(),
        "Paper: real images, its own 2D detector and protocol; never mixed with ours.".into(),
    ];
    if cfg!(feature = "learned") {
        notes.push("The learned rows use the shipped weights (weights/ttr.safetensors, weights/ter.safetensors). The TER runs on the per-frame joints after the rig's similarity alignment onto the truth (the alignment the MPJPE uses; the TER was trained on metric joints in a z-up world). Both read the Human3.6M-17 layout: on the dome's COCO-19 scenes the learned rows are not computed, with that reason.".into());
    }
    // The paper's claim that temporal information helps (○★ below ○), checked on our rows.
    let get = |k: usize| match &ours[k].status {
        table::Status::Computed => match ours[k].cells.last() {
            Some(Cell::Number(v)) => Some(*v),
            _ => None,
        },
        _ => None,
    };
    if let (Some(pf), Some(mp)) = (get(2), get(3)) {
        notes.push(format!(
            "Paper's claim \"temporal information lowers the error\" (○★ below ○), with our classical motion pass in the place of TER: {} ({mp:.1} mm against {pf:.1} mm per frame).",
            if mp < pf { "holds on our benchmark" } else { "does not hold on our benchmark" }
        ));
    }
    for (a, b, what) in [
        (
            5,
            6,
            "the shipped TER on the shipped TTR's per-frame joints",
        ),
        (
            2,
            7,
            "the shipped TER on `gcpose calibrate`'s per-frame joints",
        ),
    ] {
        if let (Some(pf), Some(te)) = (get(a), get(b)) {
            notes.push(format!(
                "Paper's claim \"temporal information lowers the error\" (○★ below ○), with {what}: {} ({te:.1} mm against {pf:.1} mm per frame).",
                if te < pf { "holds on our benchmark" } else { "does not hold on our benchmark" }
            ));
        }
    }
    if let (Some(cal), Some(unc)) = (get(0), get(2)) {
        notes.push(format!(
            "Uncalibrated against calibrated, per frame: {unc:.1} mm against {cal:.1} mm."
        ));
    }
    let (id, title) = match g {
        Group::H36m => (
            "table6_mpjpe_h36m",
            "MPJPE, Human3.6M rigs (the paper's Table 1)",
        ),
        Group::Panoptic => (
            "table7_mpjpe_panoptic",
            "MPJPE, Panoptic-style dome (the paper's Table 2)",
        ),
    };
    Table {
        id: id.into(),
        title: title.into(),
        digits: vec![1; columns.len()],
        columns,
        sections: vec![
            Section {
                heading: format!("ours, synthetic keypoints: {}", g.name()),
                rows: ours,
            },
            Section {
                heading: "paper, real images".into(),
                rows: paper,
            },
        ],
        notes,
    }
}

/// The frustum figures (top view): per rig family, its first scene, the truth (green) and
/// each Table 1 method (red) aligned onto it.
fn figures(scenes: &[Scene], results: &[SceneResult]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut done = Vec::new();
    for (s, r) in scenes.iter().zip(results) {
        if done.contains(&s.group) {
            continue;
        }
        done.push(s.group);
        let bones: Vec<(usize, usize)> = s
            .layout
            .bones()
            .iter()
            .map(|b| (b.parent, b.child))
            .collect();
        let mid: Vec<Option<nalgebra::Vector3<f64>>> = s.joints[s.joints.len() / 2]
            .iter()
            .map(|p| Some(*p))
            .collect();
        let skeleton = gcpose::figure::Skeleton {
            joints: &mid,
            bones: &bones,
        };
        let opts = gcpose::figure::FigureOptions {
            elevation_deg: 89.0,
            azimuth_deg: 0.0,
            ..Default::default()
        };
        let tag = match s.group {
            Group::H36m => "h36m",
            Group::Panoptic => "dome",
        };
        for (key, _) in TABLE1_ROWS
            .iter()
            .chain(&[("known_k", ""), ("ttr", ""), ("ttr_ba", "")])
        {
            if let Some(rig) = r.rigs.get(*key) {
                out.push((
                    format!("frustums_{tag}_{key}.svg"),
                    gcpose::figure::rig_svg(rig, Some(&s.truth), Some(&skeleton), &opts),
                ));
            }
        }
    }
    out
}
