//! Reader fuzzing (issue 14, section 6): property tests that mutate REAL files (the Pose2Sim
//! demo's OpenPose JSON and calibration, a CMU BVH clip, the dataset fixtures' `.npz` files
//! with their pickles, the Panoptic and Human3.6M rig files, and a `points3d.json` written from
//! the BVH) by byte flips, truncation, deletions, huge and non-finite numbers and missing
//! fields (a dropped line or JSON key), then read them. Every reader must return, never panic,
//! and every error must name the file it read.
//!
//! CI runs a modest number of cases per reader ([`DEFAULT_CASES`]); run it longer with
//! `PROPTEST_CASES=5000 cargo test --release --test reader_fuzz`. A failure prints the
//! minimal mutation list that reproduces it.

use gcpose::datasets::h36m::{H36mDetections2d, H36mPoses3d};
use gcpose::datasets::npy::Npz;
use gcpose::io::trc::{Axes, TrcHeader, format_trc};
use gcpose::io::{calibration, openpose, points3d};
use gcpose::layout::Layout;
use gcpose::motion::bvh::Bvh;
use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Cases per reader in CI (`PROPTEST_CASES` overrides).
const DEFAULT_CASES: u32 = 48;

/// Numbers a corrupt or hostile file may hold where a finite value is expected.
const HOSTILE: [&str; 12] = [
    "1e308",
    "-1e308",
    "1e400",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e300",
    "99999999999999999999999",
    "-0",
    "1e-320",
    "0",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn config() -> Config {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_CASES);
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

/// One edit of a file's bytes; positions are taken modulo the file's length.
#[derive(Clone, Debug)]
enum Mutation {
    /// Flip bit `bit` of byte `at`.
    Flip { at: usize, bit: u8 },
    /// Keep the first `at` bytes.
    Truncate { at: usize },
    /// Remove `len` bytes from `at`.
    Delete { at: usize, len: usize },
    /// Replace the `nth` number of the text with a hostile one.
    Number { nth: usize, with: usize },
    /// Overwrite 8 bytes at `at` with a hostile `f64` (binary files).
    Float { at: usize, with: usize },
    /// Remove the `nth` line (a missing field of TOML, BVH, ...).
    DropLine { nth: usize },
    /// Remove the `nth` key of the JSON document (depth first), when it is JSON.
    DropKey { nth: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        any::<usize>().prop_map(|at| Mutation::Truncate { at }),
        (any::<usize>(), 1usize..64).prop_map(|(at, len)| Mutation::Delete { at, len }),
        (any::<usize>(), 0..HOSTILE.len()).prop_map(|(nth, with)| Mutation::Number { nth, with }),
        (any::<usize>(), 0usize..6).prop_map(|(at, with)| Mutation::Float { at, with }),
        any::<usize>().prop_map(|nth| Mutation::DropLine { nth }),
        any::<usize>().prop_map(|nth| Mutation::DropKey { nth }),
    ]
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..4)
}

/// The byte ranges of the numbers of a text (runs of `[-+0-9.eE]` holding a digit).
fn numbers(b: &[u8]) -> Vec<(usize, usize)> {
    let num = |c: u8| c.is_ascii_digit() || b"-+.eE".contains(&c);
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if num(b[i]) {
            let s = i;
            while i < b.len() && num(b[i]) {
                i += 1;
            }
            if b[s..i].iter().any(u8::is_ascii_digit) {
                out.push((s, i));
            }
        } else {
            i += 1;
        }
    }
    out
}

/// Removes the `nth` (modulo their count) object key met depth first; `false` if none.
fn drop_key(v: &mut serde_json::Value, nth: &mut usize) -> bool {
    match v {
        serde_json::Value::Object(m) => {
            let keys: Vec<String> = m.keys().cloned().collect();
            for k in keys {
                if *nth == 0 {
                    m.remove(&k);
                    return true;
                }
                *nth -= 1;
                if let Some(child) = m.get_mut(&k) {
                    if drop_key(child, nth) {
                        return true;
                    }
                }
            }
            false
        }
        serde_json::Value::Array(a) => a.iter_mut().any(|x| drop_key(x, nth)),
        _ => false,
    }
}

fn count_keys(v: &serde_json::Value) -> usize {
    match v {
        serde_json::Value::Object(m) => m.len() + m.values().map(count_keys).sum::<usize>(),
        serde_json::Value::Array(a) => a.iter().map(count_keys).sum(),
        _ => 0,
    }
}

fn apply(bytes: &[u8], muts: &[Mutation]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for m in muts {
        let n = b.len().max(1);
        match *m {
            Mutation::Flip { at, bit } => {
                if !b.is_empty() {
                    b[at % n] ^= 1 << bit;
                }
            }
            Mutation::Truncate { at } => b.truncate(at % n),
            Mutation::Delete { at, len } => {
                let s = at % n;
                let e = (s + len).min(b.len());
                if s < e {
                    b.drain(s..e);
                }
            }
            Mutation::Number { nth, with } => {
                let spans = numbers(&b);
                if !spans.is_empty() {
                    let (s, e) = spans[nth % spans.len()];
                    b.splice(s..e, HOSTILE[with].bytes());
                }
            }
            Mutation::Float { at, with } => {
                let v = [
                    f64::NAN,
                    f64::INFINITY,
                    -f64::INFINITY,
                    1e308,
                    -1e300,
                    1e-320,
                ][with];
                if b.len() >= 8 {
                    let s = (at % (b.len() - 7)) & !7;
                    b[s..s + 8].copy_from_slice(&v.to_le_bytes());
                }
            }
            Mutation::DropLine { nth } => {
                let lines: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
                let k = nth % lines.len();
                let kept: Vec<&[u8]> = lines
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != k)
                    .map(|(_, l)| *l)
                    .collect();
                b = kept.join(&b'\n');
            }
            Mutation::DropKey { nth } => {
                if let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(&b) {
                    let total = count_keys(&v);
                    if total > 0 {
                        let mut k = nth % total;
                        drop_key(&mut v, &mut k);
                        b = serde_json::to_vec(&v).unwrap_or_default();
                    }
                }
            }
        }
    }
    b
}

/// Runs `read` on mutated copies of `bytes` written at `dir/name`; every error must name
/// `names` (the file the mutation hit).
fn fuzz<T>(
    bytes: &[u8],
    name: &str,
    read: impl Fn(&Path) -> Result<T, gcpose::Error>,
) -> Result<(), proptest::test_runner::TestError<Vec<Mutation>>> {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    let mut runner = TestRunner::new(config());
    runner.run(&mutations(), |muts| {
        std::fs::write(&path, apply(bytes, &muts)).expect("write");
        if let Err(e) = read(&path) {
            let m = e.to_string();
            prop_assert!(
                m.contains(&path.display().to_string()),
                "the error does not name {}: {m}",
                path.display()
            );
        }
        Ok(())
    })
}

fn check(r: Result<(), proptest::test_runner::TestError<Vec<Mutation>>>) {
    if let Err(e) = r {
        panic!("{e}");
    }
}

fn demo_pose() -> PathBuf {
    root().join("data/pose2sim-demo/pose")
}

#[test]
fn openpose_json_files() {
    // Two cameras of three demo frames; the mutation hits one file of the second camera.
    let dir = tempfile::tempdir().expect("temp dir");
    for cam in ["cam1_json", "cam2_json"] {
        std::fs::create_dir(dir.path().join(cam)).expect("mkdir");
        for f in 0..3 {
            let name = format!("cam0{}.000{f}.json", &cam[3..4]);
            std::fs::copy(
                demo_pose().join(cam).join(&name),
                dir.path().join(cam).join(&name),
            )
            .expect("copy");
        }
    }
    let target = dir.path().join("cam2_json/cam02.0001.json");
    let bytes = std::fs::read(&target).expect("read");
    let mut runner = TestRunner::new(config());
    check(runner.run(&mutations(), |muts| {
        std::fs::write(&target, apply(&bytes, &muts)).expect("write");
        for layout in [Some(Layout::Body25b), None] {
            if let Err(e) = openpose::read_folder(dir.path(), layout) {
                let m = e.to_string();
                prop_assert!(
                    m.contains(&target.display().to_string()),
                    "the error does not name {}: {m}",
                    target.display()
                );
            }
        }
        Ok(())
    }));
}

#[test]
fn calibration_toml() {
    let bytes = std::fs::read(root().join("data/pose2sim-demo/calibration/Calib_qualisys.toml"))
        .expect("demo calibration");
    check(fuzz(&bytes, "Calib_qualisys.toml", |p| {
        calibration::read(p).map(|rig| {
            // What was read can be written back or is refused, without a panic.
            let _ = calibration::to_toml_string(&rig);
        })
    }));
}

/// The CMU clip cut to its hierarchy and first 30 frames (the `Frames:` line rewritten).
fn bvh_excerpt() -> String {
    let text = std::fs::read_to_string(root().join("data/mocap/cmu/01_01_first360.bvh"))
        .expect("CMU clip");
    let mut out = Vec::new();
    let mut rows = None;
    for line in text.lines() {
        match rows {
            Some(n) if n >= 30 => break,
            Some(n) => {
                out.push(line.to_string());
                rows = Some(n + 1);
            }
            None if line.trim_start().starts_with("Frames:") => out.push("Frames: 30".into()),
            None => {
                if line.trim_start().starts_with("Frame Time:") {
                    rows = Some(0);
                }
                out.push(line.to_string());
            }
        }
    }
    out.join("\n") + "\n"
}

#[test]
fn bvh_motion() {
    let text = bvh_excerpt();
    assert_eq!(
        Bvh::parse(&text).expect("the excerpt reads").frames.len(),
        30
    );
    check(fuzz(text.as_bytes(), "01_01.bvh", Bvh::read));
}

/// `points3d.json` of the BVH excerpt in BODY_25B (the keypoints `gcpose synth` writes as
/// truth).
fn points3d_text() -> String {
    let bvh = Bvh::parse(&bvh_excerpt()).expect("excerpt");
    let motion = gcpose::motion::kinematics::Motion::from_bvh(&bvh, 0.056444);
    let frames = gcpose::motion::mapping::keypoints(&motion, Layout::Body25b).expect("mapping");
    let p = points3d::Points3d::from_positions(Layout::Body25b, 120.0, &frames);
    points3d::to_json_string(&p).expect("points3d JSON")
}

#[test]
fn points3d_json() {
    check(fuzz(
        points3d_text().as_bytes(),
        "points3d.json",
        points3d::read,
    ));
}

/// TRC is written, not read, by gcpose: the writer gets hostile numbers (the mutated
/// points3d.json's values, where they still parse) and hostile header fields, and must
/// return text or an error naming the file, never panic.
#[test]
fn trc_writer() {
    let text = points3d_text();
    let good = points3d::parse(&text, Path::new("points3d.json")).expect("reads");
    let mut runner = TestRunner::new(config());
    // Start frames near the top of the range too: `start + frames` must not overflow.
    let start = prop_oneof![any::<u64>(), (u64::MAX - 64)..=u64::MAX];
    let hostile_frames = (mutations(), any::<usize>(), start, 0..HOSTILE.len());
    check_tuple(runner.run(&hostile_frames, |(muts, seed, start, rate)| {
        let mut frames: Vec<Vec<Option<Vector3<f64>>>> = good.frames.clone();
        // Hostile coordinates, through the same number mutations as the files.
        for (k, m) in muts.iter().enumerate() {
            if let Mutation::Number { nth, with } = *m {
                let f = (nth ^ seed) % frames.len();
                let j = nth % frames[f].len();
                let v = HOSTILE[with].parse::<f64>().unwrap_or(f64::NAN);
                frames[f][j] = Some(Vector3::new(v, -v, k as f64));
            }
        }
        let header = TrcHeader {
            markers: Layout::Body25b
                .keypoint_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            rate_hz: HOSTILE[rate].parse().unwrap_or(f64::NAN),
            start_frame: start as usize,
            axes: Axes::AsIs,
        };
        if let Err(e) = format_trc("points3d.trc", &header, &frames) {
            let m = e.to_string();
            prop_assert!(m.contains("points3d.trc"), "{m}");
        }
        Ok(())
    }));
}

fn check_tuple<T: std::fmt::Debug>(r: Result<(), proptest::test_runner::TestError<T>>) {
    if let Err(e) = r {
        panic!("{e}");
    }
}

fn fixture(name: &str) -> PathBuf {
    root().join("tests/fixtures/datasets").join(name)
}

/// The members of an `.npz` (name, bytes).
fn members(path: &Path) -> Vec<(String, Vec<u8>)> {
    let mut z = zip::ZipArchive::new(std::fs::File::open(path).expect("npz")).expect("zip");
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).expect("member");
            let mut b = Vec::new();
            f.read_to_end(&mut b).expect("read member");
            (f.name().to_string(), b)
        })
        .collect()
}

/// An `.npz` of `members` (stored, as `np.savez` writes).
fn npz(path: &Path, members: &[(String, Vec<u8>)]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).expect("create"));
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in members {
        z.start_file(name.as_str(), opts).expect("member");
        z.write_all(bytes).expect("write");
    }
    z.finish().expect("finish");
}

/// Mutates the `.npy` members of a real `.npz` (their headers, their pickles, their data) and
/// the archive's own bytes, then reads it with `read`.
fn fuzz_npz<T>(name: &str, read: impl Fn(&Path) -> Result<T, gcpose::Error>) {
    let original = members(&fixture(name));
    let raw = std::fs::read(fixture(name)).expect("npz bytes");
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    let mut runner = TestRunner::new(config());
    check_tuple(runner.run(
        &(mutations(), any::<usize>(), any::<bool>()),
        |(muts, which, archive)| {
            if archive {
                std::fs::write(&path, apply(&raw, &muts)).expect("write");
            } else {
                let mut m = original.clone();
                let k = which % m.len();
                m[k].1 = apply(&m[k].1, &muts);
                npz(&path, &m);
            }
            if let Err(e) = read(&path) {
                let msg = e.to_string();
                prop_assert!(
                    msg.contains(&path.display().to_string()),
                    "the error does not name {}: {msg}",
                    path.display()
                );
            }
            Ok(())
        },
    ));
}

#[test]
fn h36m_3d_npz_and_its_pickle() {
    fuzz_npz("data_3d_h36m.npz", H36mPoses3d::read);
}

#[test]
fn h36m_2d_npz_and_its_pickle() {
    fuzz_npz("data_2d_h36m_gt.npz", H36mDetections2d::read);
}

#[test]
fn plain_npz_arrays() {
    fuzz_npz("arrays.npz", |p| {
        let mut z = Npz::open(p)?;
        for key in z.keys() {
            z.array(&key)?;
        }
        Ok(())
    });
}

#[test]
fn panoptic_and_human36m_rig_files() {
    let body = fixture("panoptic/hdPose3d_stage1_coco19/body3DScene_00000120.json");
    check(fuzz(
        &std::fs::read(body).expect("panoptic body"),
        "body3DScene_00000120.json",
        gcpose::datasets::panoptic::read_frame,
    ));
    check(fuzz(
        &std::fs::read(fixture("panoptic/calibration_fixture.json")).expect("panoptic rig"),
        "calibration_fixture.json",
        |p| gcpose::rigs::read_panoptic_rig(p, None),
    ));
    check(fuzz(
        &std::fs::read(root().join("data/rigs/h36m_cameras.json")).expect("h36m rig"),
        "h36m_cameras.json",
        gcpose::rigs::H36mCameras::read,
    ));
}
