//! The battery of issue 14: one test per hostile or unusual input the issue reports, each
//! reproducing it with the `gcpose` binary on the Pose2Sim demo (or a modified copy of it),
//! asserting the new behaviour; each would fail on the behaviour the issue reports. Tests are
//! named `s<section>_<case>`. To add a case: build the input with [`modified_copy`] or a
//! temp dir, run it with [`run`] (choosing where stdout and stderr go) and assert with
//! [`Run::expect`].
//!
//! `GCPOSE_BIN=/path/to/an/older/gcpose cargo test --test hostile_input` runs the battery
//! against another binary: on one built before these fixes, every test fails.

mod common;

use common::{DEMO_CAMERAS, demo_calibration, demo_keypoints, modified_copy};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Where a standard stream of the run goes.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Stream {
    /// Captured by the test.
    Captured,
    /// `/dev/full`: every write fails with ENOSPC.
    Full,
    /// A pipe whose read end is closed at once (as `| head -1` soon does): writes fail with
    /// EPIPE.
    Closed,
}

/// A finished run: exit code and the captured streams (empty when not captured).
#[derive(Debug)]
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    /// Asserts the exit code and that stderr holds every needle.
    fn expect(&self, code: i32, needles: &[&str]) -> &Self {
        assert_eq!(self.code, Some(code), "exit status; {self:?}");
        for n in needles {
            assert!(
                self.stderr.contains(n),
                "stderr should hold {n:?}:\n{}",
                self.stderr
            );
        }
        self
    }
}

fn stdio(s: Stream) -> Stdio {
    match s {
        Stream::Captured | Stream::Closed => Stdio::piped(),
        Stream::Full => Stdio::from(
            std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .expect("/dev/full"),
        ),
    }
}

/// Runs `gcpose args` with stdout and stderr connected as given.
fn run(args: &[&str], stdout: Stream, stderr: Stream) -> Run {
    let bin = std::env::var_os("GCPOSE_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_gcpose").into());
    let mut child = Command::new(bin)
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdio(stdout))
        .stderr(stdio(stderr))
        .spawn()
        .expect("gcpose starts");
    if stdout == Stream::Closed {
        drop(child.stdout.take());
    }
    if stderr == Stream::Closed {
        drop(child.stderr.take());
    }
    let o = child.wait_with_output().expect("gcpose runs");
    Run {
        code: o.status.code(),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

/// [`run`] with both streams captured.
fn run_captured(args: &[&str]) -> Run {
    run(args, Stream::Captured, Stream::Captured)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// `gcpose calibrate` on `keypoints` with the demo's layout and image size, into `out`.
fn calibrate_args<'a>(keypoints: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "calibrate",
        "--keypoints",
        s(keypoints),
        "--layout",
        "body25b",
        "--image-size",
        "1088x1920",
        "--out",
        s(out),
    ];
    a.extend_from_slice(extra);
    a
}

/// A copy of the demo with cam1 only (calibrate stops at once: exit 3), edited by `edit`.
fn one_camera(edit: impl Fn(usize, usize, &mut Value)) -> tempfile::TempDir {
    let dir = modified_copy(edit);
    for cam in &DEMO_CAMERAS[1..] {
        std::fs::remove_dir_all(dir.path().join(cam)).expect("rm");
    }
    dir
}

/// An earlier run's results in `out` (each file holds its own name).
const EARLIER: [&str; 4] = ["calibration.toml", "points3d.trc", "rig.svg", "report.json"];

fn plant_earlier_results(out: &Path) {
    std::fs::create_dir_all(out).expect("mkdir");
    for name in EARLIER {
        std::fs::write(out.join(name), format!("earlier {name}")).expect("write");
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

// ---- Section 2: output lost ----------------------------------------------------------------

#[test]
fn s2_a_failed_calibrate_keeps_the_earlier_results() {
    let kp = one_camera(|_, _, _| {});
    let out = tempfile::tempdir().expect("temp dir");
    plant_earlier_results(out.path());
    let r = run_captured(&calibrate_args(kp.path(), out.path(), &["--quiet"]));
    r.expect(3, &["at least two cameras", "report.failed.json", "kept"]);
    for name in EARLIER {
        assert_eq!(
            read(&out.path().join(name)),
            format!("earlier {name}"),
            "{name}"
        );
    }
    let failed: Value = serde_json::from_str(&read(&out.path().join("report.failed.json")))
        .expect("the diagnosis is JSON");
    assert_eq!(failed["status"], "failed");
    // Nothing else: no staging folder left behind.
    assert_eq!(std::fs::read_dir(out.path()).expect("dir").count(), 5);
}

/// A successful rerun replaces the four files, leaves the user's own, and drops the stale
/// diagnosis; with stderr closed from the start (section 4) it runs as it would have.
#[test]
fn s2_s4_a_successful_rerun_replaces_the_results_with_stderr_closed() {
    let out = tempfile::tempdir().expect("temp dir");
    plant_earlier_results(out.path());
    std::fs::write(out.path().join("report.failed.json"), "{}").expect("write");
    std::fs::write(out.path().join("notes.txt"), "mine").expect("write");
    let r = run(
        &calibrate_args(&demo_keypoints(), out.path(), &[]),
        Stream::Captured,
        Stream::Closed,
    );
    assert_eq!(r.code, Some(0), "{r:?}");
    let rig = gcpose::io::calibration::read(&out.path().join("calibration.toml"))
        .expect("a new calibration");
    assert_eq!(rig.len(), 4);
    for name in EARLIER {
        assert_ne!(
            read(&out.path().join(name)),
            format!("earlier {name}"),
            "{name}"
        );
    }
    assert_eq!(read(&out.path().join("notes.txt")), "mine");
    assert!(!out.path().join("report.failed.json").exists());
    assert_eq!(std::fs::read_dir(out.path()).expect("dir").count(), 5);
}

// ---- Section 3: real input refused ----------------------------------------------------------

/// Every frame of cam1 gets a person with an empty `pose_keypoints_2d`, as in Pose2Sim's demo
/// trials.
fn with_empty_people(c: usize, _: usize, v: &mut Value) {
    if c == 0 {
        if let Some(p) = v["people"].as_array_mut() {
            p.insert(
                0,
                serde_json::json!({"person_id": [-1], "pose_keypoints_2d": []}),
            );
        }
    }
}

#[test]
fn s3_empty_people_are_no_detection_in_check_refine_and_calibrate() {
    let kp = modified_copy(with_empty_people);
    let cal = demo_calibration();
    let note = "skipped 100 people with an empty pose_keypoints_2d";
    let r = run_captured(&[
        "check",
        "--calibration",
        s(&cal),
        "--keypoints",
        s(kp.path()),
        "--layout",
        "body25b",
        "--json",
    ]);
    r.expect(0, &[note]);
    let report: Value = serde_json::from_str(&r.stdout).expect("check's JSON");
    assert_eq!(report["cameras"].as_array().map(Vec::len), Some(4));
    let out = tempfile::tempdir().expect("temp dir");
    let refined = out.path().join("refined");
    run_captured(&[
        "refine",
        "--calibration",
        s(&cal),
        "--keypoints",
        s(kp.path()),
        "--layout",
        "body25b",
        "--hold-rig",
        "--free",
        "none",
        "--out",
        s(&refined),
    ])
    .expect(0, &[note]);
    assert!(refined.join("calibration.toml").is_file());
    // Calibrate reads them too: the one-camera copy then stops at its diagnosis (3), not at
    // the reader (2).
    let one = one_camera(with_empty_people);
    run_captured(&calibrate_args(one.path(), &out.path().join("cal"), &[])).expect(3, &[note]);
}

// ---- Section 4: a closed or full stderr, a full stdout ---------------------------------------

#[test]
fn s4_a_full_or_closed_stderr_changes_neither_the_exit_nor_the_report() {
    let kp = one_camera(|_, _, _| {});
    for how in [Stream::Full, Stream::Closed] {
        let out = tempfile::tempdir().expect("temp dir");
        let r = run(
            &calibrate_args(kp.path(), out.path(), &[]),
            Stream::Captured,
            how,
        );
        assert_eq!(r.code, Some(3), "{how:?}: {r:?}");
        let rep: Value =
            serde_json::from_str(&read(&out.path().join("report.json"))).expect("JSON");
        assert_eq!(rep["status"], "failed", "{how:?}");
        // Bad input is 2, not a panic's 101.
        let missing = out.path().join("missing");
        let r = run(
            &[
                "check",
                "--calibration",
                s(&demo_calibration()),
                "--keypoints",
                s(&missing),
            ],
            Stream::Captured,
            how,
        );
        assert_eq!(r.code, Some(2), "{how:?}: {r:?}");
    }
}

fn synth_args<'a>(out: &'a Path, motion: &'a Path) -> Vec<&'a str> {
    vec![
        "synth",
        "--rig",
        "ring:4",
        "--layout",
        "coco17",
        "--frames",
        "5",
        "--motion",
        s(motion),
        "--out",
        s(out),
    ]
}

fn cmu_clip() -> PathBuf {
    common::root().join("data/mocap/cmu/01_01_first360.bvh")
}

#[test]
fn s4_a_full_stdout_names_the_stream_and_says_the_output_is_complete() {
    let work = tempfile::tempdir().expect("temp dir");
    let scene = work.path().join("scene");
    let clip = cmu_clip();
    let r = run(&synth_args(&scene, &clip), Stream::Full, Stream::Captured);
    r.expect(
        1,
        &["standard output", &scene.display().to_string(), "complete"],
    );
    assert!(scene.join("manifest.json").is_file());
    assert!(scene.join("calibration.toml").is_file());
    let refined = work.path().join("refined");
    let cal = scene.join("calibration.toml");
    let pose = scene.join("pose");
    let r = run(
        &[
            "refine",
            "--calibration",
            s(&cal),
            "--keypoints",
            s(&pose),
            "--layout",
            "coco17",
            "--out",
            s(&refined),
        ],
        Stream::Full,
        Stream::Captured,
    );
    r.expect(
        1,
        &[
            "standard output",
            &refined.display().to_string(),
            "complete",
        ],
    );
    assert!(refined.join("report.json").is_file());
    // A closed stdout (`| head`) is no failure.
    let again = work.path().join("again");
    let r = run(&synth_args(&again, &clip), Stream::Closed, Stream::Captured);
    assert_eq!(r.code, Some(0), "{r:?}");
}

// ---- Section 5: errors that point at the cause ----------------------------------------------

#[test]
fn s5_one_absurd_detection_is_refused_naming_the_file_and_keypoint() {
    for v in [1e300, 1e12] {
        let kp = modified_copy(|c, f, json| {
            if c == 0 && f == 10 {
                let k = &mut json["people"][0]["pose_keypoints_2d"];
                k[0] = serde_json::json!(v);
                k[1] = serde_json::json!(-v);
                k[2] = serde_json::json!(0.9);
            }
        });
        let out = tempfile::tempdir().expect("temp dir");
        run_captured(&calibrate_args(kp.path(), out.path(), &["--quiet"])).expect(
            2,
            &[
                "cam1_json/cam01.0010.json",
                "people[0].pose_keypoints_2d keypoint 0",
            ],
        );
    }
}

#[test]
fn s5_nan_in_a_bvh_names_the_file_and_line() {
    let work = tempfile::tempdir().expect("temp dir");
    let text = read(&cmu_clip());
    // The third frame row (line 190) gets a NaN in its fourth channel.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    assert!(lines[186].starts_with("Frame Time"), "{}", lines[186]);
    let mut row: Vec<&str> = lines[189].split_whitespace().collect();
    row[3] = "NaN";
    lines[189] = row.join(" ");
    let bvh = work.path().join("nan.bvh");
    std::fs::write(&bvh, lines.join("\n") + "\n").expect("write");
    let out = work.path().join("scene");
    run_captured(&synth_args(&out, &bvh)).expect(
        2,
        &[&bvh.display().to_string(), "line 190", "channel 4", "NaN"],
    );
    assert!(!out.exists());
}

#[test]
fn s5_an_unwritable_out_is_named_by_synth_and_refine() {
    let work = tempfile::tempdir().expect("temp dir");
    let file = work.path().join("a-file");
    std::fs::write(&file, "x").expect("write");
    let out = file.join("out");
    let named = out.display().to_string();
    run_captured(&synth_args(&out, &cmu_clip())).expect(1, &[&named]);
    run_captured(&[
        "refine",
        "--calibration",
        s(&demo_calibration()),
        "--keypoints",
        s(&demo_keypoints()),
        "--layout",
        "body25b",
        "--hold-rig",
        "--free",
        "none",
        "--out",
        s(&out),
    ])
    .expect(1, &[&named]);
}

#[test]
fn s5_coincident_centres_in_refine_are_a_degenerate_rig() {
    let work = tempfile::tempdir().expect("temp dir");
    let mut rig = gcpose::io::calibration::read(&demo_calibration()).expect("demo rig");
    let c = rig.cameras[0].pose.center();
    for cam in rig.cameras.iter_mut() {
        cam.pose = gcpose::camera::Pose::from_center(cam.pose.r, &c);
    }
    let cal = work.path().join("coincident.toml");
    gcpose::io::calibration::write(&cal, &rig).expect("write");
    let r = run_captured(&[
        "refine",
        "--calibration",
        s(&cal),
        "--keypoints",
        s(&demo_keypoints()),
        "--layout",
        "body25b",
        "--out",
        s(&work.path().join("out")),
    ]);
    assert_ne!(r.code, Some(0), "{r:?}");
    assert!(r.stderr.contains("degenerate"), "{}", r.stderr);
    assert!(!r.stderr.contains("no joint is seen"), "{}", r.stderr);
}

#[test]
fn s5_an_overflowing_frame_number_is_said_to_be_too_large() {
    let kp = modified_copy(|_, _, _| {});
    let cam2 = kp.path().join("cam2_json");
    let big = cam2.join("cam02.99999999999999999999999.json");
    std::fs::rename(cam2.join("cam02.0005.json"), &big).expect("rename");
    run_captured(&[
        "check",
        "--calibration",
        s(&demo_calibration()),
        "--keypoints",
        s(kp.path()),
    ])
    .expect(2, &[&big.display().to_string(), "too large"]);
}

#[test]
fn s5_a_principal_point_outside_the_image_names_the_flag_the_camera_and_its_folder() {
    let out = tempfile::tempdir().expect("temp dir");
    let kp = demo_keypoints();
    let r = run_captured(&calibrate_args(
        &kp,
        out.path(),
        &["--principal-point-px", "544:960,544:960,5440:960,544:960"],
    ));
    r.expect(
        2,
        &[
            "--principal-point-px",
            "camera 3",
            &kp.join("cam3_json").display().to_string(),
            "not inside its 1088x1920 image",
        ],
    );
}

#[test]
fn s5_intrinsics_with_a_focal_length_are_refused() {
    let out = tempfile::tempdir().expect("temp dir");
    let cal = demo_calibration();
    run_captured(&calibrate_args(
        &demo_keypoints(),
        out.path(),
        &["--intrinsics", s(&cal), "--focal-px", "1500"],
    ))
    .expect(2, &["--intrinsics", "--focal-px"]);
}

#[test]
fn s5_image_sizes_far_too_small_or_large_are_refused_before_any_geometry() {
    let out = tempfile::tempdir().expect("temp dir");
    let kp = demo_keypoints();
    for (size, needle) in [
        ("1x1", "lie outside the declared 1x1 image"),
        (
            "1088000x1920000",
            "less than 1% of the declared 1088000x1920000 image",
        ),
    ] {
        let mut a = calibrate_args(&kp, out.path(), &["--quiet"]);
        let i = a.iter().position(|x| *x == "1088x1920").expect("size");
        a[i] = size;
        run_captured(&a).expect(2, &[needle, "--image-size", "camera 1", "cam1_json"]);
    }
    assert!(!out.path().join("report.json").exists());
}

#[test]
fn s5_negated_coordinates_in_cam1_are_blamed_on_cam1() {
    // The first 50 files of cam1 with every coordinate negated.
    let kp = modified_copy(|c, f, v| {
        if c == 0 && f < 50 {
            if let Some(people) = v["people"].as_array_mut() {
                for p in people {
                    if let Some(k) = p["pose_keypoints_2d"].as_array_mut() {
                        for (i, x) in k.iter_mut().enumerate() {
                            if i % 3 != 2 {
                                *x = serde_json::json!(-x.as_f64().unwrap_or(0.0));
                            }
                        }
                    }
                }
            }
        }
    });
    let out = tempfile::tempdir().expect("temp dir");
    let r = run_captured(&calibrate_args(kp.path(), out.path(), &["--quiet"]));
    r.expect(2, &["camera 1 (", "cam1_json", "--image-size"]);
    assert!(!r.stderr.contains("cam3"), "{}", r.stderr);
}

#[test]
fn s5_check_and_refine_test_the_keypoints_against_the_calibration_sizes() {
    let work = tempfile::tempdir().expect("temp dir");
    let mut rig = gcpose::io::calibration::read(&demo_calibration()).expect("demo rig");
    for cam in rig.cameras.iter_mut() {
        cam.image_size = [cam.image_size[1], cam.image_size[0]];
    }
    let cal = work.path().join("swapped.toml");
    gcpose::io::calibration::write(&cal, &rig).expect("write");
    let kp = demo_keypoints();
    let needles = [
        "camera 1",
        "outside the declared 1920x1088 image",
        "`size` entries of",
    ];
    run_captured(&["check", "--calibration", s(&cal), "--keypoints", s(&kp)]).expect(2, &needles);
    run_captured(&[
        "refine",
        "--calibration",
        s(&cal),
        "--keypoints",
        s(&kp),
        "--layout",
        "body25b",
        "--out",
        s(&work.path().join("out")),
    ])
    .expect(2, &needles);
}
