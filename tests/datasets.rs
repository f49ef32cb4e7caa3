//! The dataset and rig readers on the small files of `tests/fixtures/datasets/`, written by
//! `scripts/make_dataset_fixtures.py` (numpy) in the exact formats of VideoPose3D and CMU
//! Panoptic. The expected numbers are the script's formulas, repeated here.

use gcpose::datasets::h36m::{H36M_32_TO_17, H36mDetections2d, H36mPoses3d};
use gcpose::datasets::npy::{ArrayData, Npz};
use gcpose::datasets::panoptic::{read_frame, read_sequence};
use gcpose::rigs::{H36mCameras, read_panoptic_rig};
use nalgebra::{Matrix3, Vector3};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/datasets")
        .join(name)
}

const SUBJECTS: [&str; 2] = ["S1", "S9"];
const ACTIONS: [&str; 2] = ["Directions", "Walking 1"];

/// frames(s, a) = 3 + a + s.
fn frames(s: usize, a: usize) -> usize {
    3 + a + s
}

/// value[f, j, k] = base + f + j / 64 + k / 256.
fn value(base: f64, f: usize, j: usize, k: usize) -> f64 {
    base + f as f64 + j as f64 / 64.0 + k as f64 / 256.0
}

fn check_3d(p: &H36mPoses3d) {
    assert_eq!(p.subjects.keys().collect::<Vec<_>>(), SUBJECTS);
    for (s, subject) in SUBJECTS.iter().enumerate() {
        for (a, action) in ACTIONS.iter().enumerate() {
            let seq = p.sequence(subject, action).expect("present");
            assert_eq!(seq.len(), frames(s, a), "{subject} {action}");
            for (f, frame) in seq.iter().enumerate() {
                assert_eq!(frame.len(), 32);
                for (j, x) in frame.iter().enumerate() {
                    for k in 0..3 {
                        let want = value((100 * s + 10 * a) as f64, f, j, k);
                        assert_eq!(x[k], want, "{subject} {action} f{f} j{j} k{k}");
                    }
                }
            }
        }
    }
}

#[test]
fn h36m_3d_positions_read_as_written() {
    check_3d(&H36mPoses3d::read(&fixture("data_3d_h36m.npz")).unwrap());
}

#[test]
fn h36m_3d_positions_pickled_by_numpy_1_read_the_same() {
    let a = H36mPoses3d::read(&fixture("data_3d_h36m.npz")).unwrap();
    let b = H36mPoses3d::read(&fixture("data_3d_h36m_numpy1.npz")).unwrap();
    check_3d(&b);
    assert_eq!(a, b);
}

#[test]
fn h36m_17_joint_subset_picks_the_mapped_joints() {
    let p = H36mPoses3d::read(&fixture("data_3d_h36m.npz"))
        .unwrap()
        .to_17_joints()
        .unwrap();
    let seq = p.sequence("S9", "Walking 1").unwrap();
    assert_eq!(seq.len(), 5);
    for (i, &j32) in H36M_32_TO_17.iter().enumerate() {
        assert_eq!(seq[2][i].y, value(110.0, 2, j32, 1));
    }
}

#[test]
fn h36m_3d_with_the_wrong_joint_count_names_subject_and_action() {
    let path = fixture("data_3d_h36m_bad_shape.npz");
    let e = H36mPoses3d::read(&path).unwrap_err().to_string();
    assert!(e.contains("data_3d_h36m_bad_shape.npz"), "{e}");
    assert!(e.contains("positions_3d[S9][Walking 1]"), "{e}");
    assert!(
        e.contains("[5, 31, 3]") && e.contains("(frames, 32, 3)"),
        "{e}"
    );
}

#[test]
fn h36m_2d_detections_and_metadata_read_as_written() {
    let d = H36mDetections2d::read(&fixture("data_2d_h36m_gt.npz")).unwrap();
    let m = d.metadata.as_ref().expect("metadata");
    assert_eq!(m.layout_name.as_deref(), Some("h36m"));
    assert_eq!(m.num_joints, Some(17));
    assert_eq!(
        m.keypoints_symmetry,
        Some([vec![4, 5, 6, 11, 12, 13], vec![1, 2, 3, 14, 15, 16]])
    );
    for (s, subject) in SUBJECTS.iter().enumerate() {
        for (a, action) in ACTIONS.iter().enumerate() {
            let cams = &d.subjects[*subject][*action];
            assert_eq!(cams.len(), 4);
            for (c, seq) in cams.iter().enumerate() {
                assert_eq!(seq.len(), frames(s, a));
                for (f, frame) in seq.iter().enumerate() {
                    assert_eq!(frame.len(), 17);
                    for (j, x) in frame.iter().enumerate() {
                        let base = (1000 * c + 100 * s + 10 * a) as f64;
                        assert_eq!((x.x, x.y), (value(base, f, j, 0), value(base, f, j, 1)));
                    }
                }
            }
        }
    }
    // A 3D archive is not a 2D one: the error names the missing key and what is there.
    let e = H36mDetections2d::read(&fixture("data_3d_h36m.npz"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no array `positions_2d`") && e.contains("positions_3d"),
        "{e}"
    );
}

#[test]
fn plain_npz_arrays_in_c_and_fortran_order() {
    let mut z = Npz::open(&fixture("arrays.npz")).unwrap();
    assert_eq!(z.keys(), ["a", "b", "c"]);
    let a = z.array("a").unwrap();
    assert_eq!(a.shape, [2, 3]);
    assert_eq!(
        a.data,
        ArrayData::F64(vec![0.0, 0.25, 0.5, 0.75, 1.0, 1.25])
    );
    let b = z.array("b").unwrap();
    assert_eq!(b.data, ArrayData::F32(vec![0.5, 1.5, 2.5, 3.5, 4.5, 5.5]));
    let e = z.array("c").unwrap_err().to_string();
    assert!(
        e.contains("arrays.npz") && e.contains("array `c`") && e.contains("'>f8'"),
        "{e}"
    );
    let e = Npz::open(&fixture("h36m_projection.json"))
        .err()
        .expect("not a zip")
        .to_string();
    assert!(
        e.contains("h36m_projection.json") && e.contains("not a .npz"),
        "{e}"
    );
}

#[test]
fn h36m_projection_matches_numpy_project_point_radial() {
    let text = std::fs::read_to_string(fixture("h36m_projection.json")).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    let points: Vec<Vector3<f64>> = v["points_world_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            Vector3::new(
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            )
        })
        .collect();
    let cams = H36mCameras::read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("data/rigs/h36m_cameras.json"),
    )
    .unwrap();
    let mut checked = 0;
    for subject in ["S1", "S9"] {
        let rig = cams.rig(subject).unwrap();
        for cam in &rig.cameras {
            let px = &v["pixels"][subject][&cam.name];
            for (i, p) in points.iter().enumerate() {
                let got = cam.project(p);
                let want = (px[i][0].as_f64().unwrap(), px[i][1].as_f64().unwrap());
                assert!(
                    (got.x - want.0).abs() < 1e-8 && (got.y - want.1).abs() < 1e-8,
                    "{subject} {} point {i}: {got} vs {want:?}",
                    cam.name
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 24);
}

#[test]
fn panoptic_hd_rig_matches_the_calibration_numbers() {
    let path = fixture("panoptic/calibration_fixture.json");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let rig = read_panoptic_rig(&path, None).unwrap();
    assert_eq!(rig.names(), ["00_00", "00_03", "00_16"]);
    for (i, cam) in rig.cameras.iter().enumerate() {
        let c = &v["cameras"][i];
        let m = |key: &str| Matrix3::from_fn(|r, k| c[key][r][k].as_f64().unwrap());
        assert_eq!(cam.intrinsics.matrix(), m("K"));
        assert!((cam.pose.r - m("R")).amax() < 1e-14);
        let t = Vector3::from_fn(|r, _| c["t"][r][0].as_f64().unwrap() / 100.0);
        assert!((cam.pose.t - t).norm() < 1e-15);
        let d: Vec<f64> = c["distCoef"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(cam.distortion.to_array().to_vec(), d);
        assert_eq!(cam.image_size, [1920.0, 1080.0]);
    }
    let sub = read_panoptic_rig(&path, Some(&["00_16", "00_00"])).unwrap();
    assert_eq!(sub.names(), ["00_16", "00_00"]);
    let e = read_panoptic_rig(&path, Some(&["50_01"]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no camera of type `hd` named `50_01`"), "{e}");
}

#[test]
fn panoptic_calibration_errors_name_file_camera_and_field() {
    let path = fixture("panoptic/calibration_fixture.json");
    let base: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let write = |v: &Value| {
        let p = dir.path().join("calibration_bad.json");
        std::fs::write(&p, serde_json::to_string(v).unwrap()).unwrap();
        p
    };
    let mut v = base.clone();
    v["cameras"][1].as_object_mut().unwrap().remove("K");
    let e = read_panoptic_rig(&write(&v), None).unwrap_err().to_string();
    assert!(
        e.contains("calibration_bad.json")
            && e.contains("cameras[1] (00_03)")
            && e.contains("`K`: missing"),
        "{e}"
    );
    let mut v = base.clone();
    v["cameras"][2]["R"][1][1] = Value::from(3.0);
    let e = read_panoptic_rig(&write(&v), None).unwrap_err().to_string();
    assert!(
        e.contains("cameras[2] (00_16)") && e.contains("`R`: not a rotation"),
        "{e}"
    );
    let mut v = base;
    v["cameras"][0]["distCoef"] = serde_json::json!([0.1, 0.2, 0.3]);
    let e = read_panoptic_rig(&write(&v), None).unwrap_err().to_string();
    assert!(
        e.contains("cameras[0] (00_00)") && e.contains("`distCoef`") && e.contains("found 3"),
        "{e}"
    );
    let e = read_panoptic_rig(&dir.path().join("missing.json"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.json"), "{e}");
}

#[test]
fn panoptic_body_frames_read_in_metres() {
    let frames = read_sequence(&fixture("panoptic/hdPose3d_stage1_coco19")).unwrap();
    assert_eq!(
        frames.iter().map(|f| f.index).collect::<Vec<_>>(),
        [120, 121, 122]
    );
    let ids: Vec<Vec<i64>> = frames
        .iter()
        .map(|f| f.bodies.iter().map(|b| b.id).collect())
        .collect();
    assert_eq!(ids, [vec![0], vec![0, 3], vec![]]);
    for (i, f) in frames.iter().enumerate() {
        assert!((f.univ_time.unwrap() - (14346.297 + i as f64 / 29.97)).abs() < 1e-9);
        for b in &f.bodies {
            assert_eq!(b.joints.len(), 19);
            for j in 0..19 {
                // x = 100 (b + 1) + 10 i + j, y = x + 0.25, z = x + 0.5 cm; conf = (j + 1) / 20.
                let x = 100.0 * (b.id + 1) as f64 + 10.0 * i as f64 + j as f64;
                let want = Vector3::new(x, x + 0.25, x + 0.5) / 100.0;
                assert!(
                    (b.joints[j] - want).norm() < 1e-12,
                    "frame {i} body {} joint {j}",
                    b.id
                );
                assert_eq!(b.confidence[j], (j + 1) as f64 / 20.0);
            }
        }
    }
}

#[test]
fn panoptic_body_errors_name_the_body_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("body3DScene_00000007.json");
    std::fs::write(
        &p,
        r#"{"version": 0.7, "bodies": [{"id": 0, "joints19": [1, 2, 3]}]}"#,
    )
    .unwrap();
    let e = read_frame(&p).unwrap_err().to_string();
    assert!(
        e.contains("body3DScene_00000007.json")
            && e.contains("bodies[0]")
            && e.contains("`joints19`"),
        "{e}"
    );
    std::fs::write(&p, r#"{"version": 0.7, "bodies": [{"joints19": []}]}"#).unwrap();
    let e = read_frame(&p).unwrap_err().to_string();
    assert!(
        e.contains("bodies[0]") && e.contains("`id`: missing"),
        "{e}"
    );
    let empty = tempfile::tempdir().unwrap();
    assert!(read_sequence(empty.path()).is_err());
}
