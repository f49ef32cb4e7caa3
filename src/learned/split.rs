//! The data split of the learned path, written in one place: which rigs and which motions may
//! be seen in training, and which are held out for every reported figure (the paper's
//! Human3.6M protocol, S1, S5-S8 for training and S9, S11 for testing, section 4.1).
//!
//! The motions are the CMU clips in `shared/data/mocap/cmu/` (see its `SOURCES.md`). The held-out
//! clips cover each of the three skeleton conventions (MB, MAX, DAZ) and activities that no
//! training clip repeats closely: playground jumps, hopping, modern dance, a plain walk, sitting
//! down on a stool and a running turn.
//!
//! # Example
//!
//! ```
//! use gcpose::learned::split::{HELD_OUT_H36M_SUBJECTS, HELD_OUT_MOTIONS, TRAIN_H36M_SUBJECTS, TRAIN_MOTIONS, is_held_out_motion, is_training_motion};
//!
//! // The bundled cut of 01_01 is held out, as the whole clip is; 131_01 is a training clip.
//! assert!(is_held_out_motion("data/mocap/cmu/01_01_first360.bvh") && !is_training_motion("01_01_first360"));
//! assert!(is_training_motion("../shared/data/mocap/cmu/131_01.bvh") && !is_held_out_motion("131_01"));
//! // No clip and no subject is on both sides.
//! assert!(TRAIN_MOTIONS.iter().all(|m| !HELD_OUT_MOTIONS.contains(m)));
//! assert!(TRAIN_H36M_SUBJECTS.iter().all(|s| !HELD_OUT_H36M_SUBJECTS.contains(s)));
//! ```

/// Human3.6M subjects whose rigs the training scenes may use.
///
/// Example: [the module's](crate::learned::split#example).
pub const TRAIN_H36M_SUBJECTS: [&str; 5] = ["S1", "S5", "S6", "S7", "S8"];

/// Human3.6M subjects whose rigs are held out: every learned-path figure is measured on them.
///
/// Example: [the module's](crate::learned::split#example).
pub const HELD_OUT_H36M_SUBJECTS: [&str; 2] = ["S9", "S11"];

/// CMU clips (file stems) that training may read.
///
/// Example: [the module's](crate::learned::split#example).
pub const TRAIN_MOTIONS: [&str; 17] = [
    "01_14", "02_04", "02_05", "02_06", "03_01", "05_01", "05_06", "05_17", "06_04", "06_14",
    "07_01", "10_01", "13_11", "13_33", "14_31", "131_01", "131_02",
];

/// CMU clips (file stems) held out from training and used for every figure.
///
/// Example: [the module's](crate::learned::split#example).
pub const HELD_OUT_MOTIONS: [&str; 6] = ["01_01", "131_03", "05_02", "06_01", "13_01", "102_01"];

/// Whether a motion file (by stem or path, e.g. `../shared/data/mocap/cmu/01_01.bvh` or the
/// bundled cut `01_01_first360.bvh`) is held out. A file of a held-out clip, or any cut of it,
/// is held out.
///
/// Example: [the module's](crate::learned::split#example).
pub fn is_held_out_motion(path_or_stem: &str) -> bool {
    let stem = clip_stem(path_or_stem);
    HELD_OUT_MOTIONS.contains(&stem)
}

/// Whether a motion file may be used in training: it names a training clip.
///
/// Example: [the module's](crate::learned::split#example).
pub fn is_training_motion(path_or_stem: &str) -> bool {
    let stem = clip_stem(path_or_stem);
    TRAIN_MOTIONS.contains(&stem)
}

/// The CMU clip a file name stands for: `01_01` for `dir/01_01.bvh` and for
/// `01_01_first360.bvh` (a cut of the clip keeps the clip's `SUBJECT_TRIAL` stem).
fn clip_stem(path_or_stem: &str) -> &str {
    let name = path_or_stem
        .rsplit(['/', '\\'])
        .next()
        .unwrap_or(path_or_stem);
    let name = name.strip_suffix(".bvh").unwrap_or(name);
    // SUBJECT_TRIAL is two groups of digits; anything after a second underscore is a cut's tag.
    let mut end = name.len();
    let mut groups = 0;
    for (i, c) in name.char_indices() {
        if c == '_' {
            groups += 1;
            if groups == 2 {
                end = i;
                break;
            }
        }
    }
    &name[..end]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_split_is_disjoint_and_names_the_required_held_out_clips() {
        for m in TRAIN_MOTIONS {
            assert!(!HELD_OUT_MOTIONS.contains(&m), "{m} is in both sets");
        }
        for s in TRAIN_H36M_SUBJECTS {
            assert!(!HELD_OUT_H36M_SUBJECTS.contains(&s), "{s} is in both sets");
        }
        for required in ["131_03", "01_01"] {
            assert!(is_held_out_motion(required));
        }
        assert!(is_held_out_motion("data/mocap/cmu/01_01_first360.bvh"));
        assert!(!is_training_motion("data/mocap/cmu/01_01_first360.bvh"));
        assert!(is_training_motion("../shared/data/mocap/cmu/131_01.bvh"));
        assert!(!is_held_out_motion("131_01"));
    }

    #[test]
    fn every_shared_clip_is_in_exactly_one_set() {
        // The shared folder sits beside the repository (as laid for sessions and CI).
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/mocap/cmu");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            // Outside this workplace the shared data may be absent; the constants are still
            // checked by the test above.
            return;
        };
        let mut clips = 0;
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(stem) = name.strip_suffix(".bvh") {
                clips += 1;
                assert!(
                    is_held_out_motion(stem) ^ is_training_motion(stem),
                    "{stem} must be in exactly one of the two sets"
                );
            }
        }
        assert_eq!(clips, TRAIN_MOTIONS.len() + HELD_OUT_MOTIONS.len());
    }
}
