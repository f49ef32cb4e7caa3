//! The paper-repro runner (`examples/paper_repro`, issue 12) end to end on its `--quick` cut:
//! every table is written in its three forms, every row has its numbers or its explicit mark,
//! and relations between rows that could fail hold. No expected number is written here.

// The runner's library code, as the example builds it; the test uses part of it.
#[allow(dead_code)]
#[path = "../examples/paper_repro/repro/mod.rs"]
mod repro;

use repro::table::{Cell, Status, Table};

fn table<'a>(tables: &'a [Table], id: &str) -> &'a Table {
    tables
        .iter()
        .find(|t| t.id == id)
        .unwrap_or_else(|| panic!("table {id} is missing"))
}

/// The numeric cell `col` of the row whose label starts with `label`, in section `sec`.
fn value(t: &Table, sec: usize, label: &str, col: usize) -> f64 {
    let row = t.sections[sec]
        .rows
        .iter()
        .find(|r| r.label.starts_with(label))
        .unwrap_or_else(|| panic!("{}: no row {label}", t.id));
    assert_eq!(row.status, Status::Computed, "{}: {label}", t.id);
    match row.cells.get(col) {
        Some(Cell::Number(v)) => *v,
        c => panic!("{}: {label} column {col} is {c:?}", t.id),
    }
}

#[test]
fn the_quick_run_writes_every_table_with_its_numbers_and_its_relations_hold() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let cfg = repro::Config {
        out: out.clone(),
        quick: true,
        h36m: None,
        panoptic: None,
        command: "tests/paper_repro.rs".into(),
        progress: false,
    };
    let w = repro::run(&cfg).expect("the quick run");
    let ids = [
        "table1_extrinsics",
        "table2_peers",
        "table3_gc_ablation",
        "table4_ttr_ablation",
        "table5_ter_ablation",
        "table6_mpjpe_h36m",
        "table7_mpjpe_panoptic",
    ];
    let index = std::fs::read_to_string(out.join("INDEX.md")).expect("INDEX.md");
    assert!(index.contains("commit: `"), "{index}");
    for id in ids {
        let t = table(&w.tables, id);
        for ext in ["md", "json", "csv"] {
            let f = out.join(format!("{id}.{ext}"));
            let text =
                std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(!text.trim().is_empty(), "{} is empty", f.display());
            assert!(
                index.contains(&format!("({id}.{ext})")),
                "INDEX.md does not link {id}.{ext}"
            );
        }
        serde_json::from_str::<serde_json::Value>(
            &std::fs::read_to_string(out.join(format!("{id}.json"))).expect("json"),
        )
        .expect("the JSON parses");
        assert!(!t.sections.is_empty(), "{id} has no rows");
        for sec in &t.sections {
            for row in &sec.rows {
                match &row.status {
                    Status::Computed => {
                        assert_eq!(row.cells.len(), t.columns.len(), "{id}: {}", row.label);
                        let numbers: Vec<f64> = row
                            .cells
                            .iter()
                            .filter_map(|c| match c {
                                Cell::Number(v) => Some(*v),
                                _ => None,
                            })
                            .collect();
                        assert!(!numbers.is_empty(), "{id}: {} has no number", row.label);
                        assert!(
                            numbers.iter().all(|v| v.is_finite()),
                            "{id}: {} has a non-finite number: {numbers:?}",
                            row.label
                        );
                    }
                    Status::NotInBuild(_) => assert!(row.cells.is_empty(), "{id}: {}", row.label),
                    Status::Paper => {
                        assert!(sec.heading == "paper, real images", "{id}: {}", row.label)
                    }
                    // Only the peers may be missing (their Python packages), and, with the
                    // learned path, the learned rows of the dome (the shipped models read the
                    // Human3.6M-17 layout, the dome's scenes are COCO-19); every other row of
                    // ours must be computed on the quick cut.
                    Status::Unavailable(why) => assert!(
                        (id == "table2_peers" && !row.label.starts_with("ours"))
                            || (cfg!(feature = "learned")
                                && why.contains("Human3.6M-17")
                                && (id == "table7_mpjpe_panoptic" || sec.heading.contains("dome"))),
                        "{id}: {} was not computed: {why}",
                        row.label
                    ),
                }
            }
        }
    }
    // Without the learned path every learned row is marked in the Markdown, never given a
    // number; with it, no row is marked.
    for id in ids {
        let md = std::fs::read_to_string(out.join(format!("{id}.md"))).expect("md");
        let marked = md.contains(repro::table::NOT_IN_BUILD);
        if cfg!(feature = "learned") {
            assert!(!marked, "{id} has a learned row marked in a build with it");
        } else if id.starts_with("table4") || id.starts_with("table5") {
            assert!(marked, "{id} has no learned row marked");
        }
    }
    // The frustum figures.
    let figures: Vec<&String> = w.files.iter().filter(|f| f.ends_with(".svg")).collect();
    assert!(figures.len() >= 2, "{figures:?}");
    for f in figures {
        let svg = std::fs::read_to_string(out.join(f)).expect("svg");
        assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"), "{f}");
    }

    // Relations between rows, in each rig family of Table 1.
    let t1 = table(&w.tables, "table1_extrinsics");
    let (median_rot, mpjpe, fit) = (0, 5, 6);
    for sec in 0..t1.sections.len() {
        let uncalibrated = [
            "RANSAC 8-point",
            "8-point + Sampson",
            "BA from",
            "BA + GB-2",
            "`gcpose calibrate`",
        ];
        for col in [median_rot, mpjpe] {
            let known = value(t1, sec, "known intrinsics", col);
            for row in uncalibrated {
                let v = value(t1, sec, row, col);
                assert!(
                    known <= v,
                    "{}: the known-intrinsics row ({known}) is worse than `{row}` ({v}) in column {}",
                    t1.sections[sec].heading,
                    t1.columns[col]
                );
            }
        }
        // The bundle adjustment from the 8-point rig explains the detections at least as well
        // as its start.
        let (ba, start) = (
            value(t1, sec, "BA from", fit),
            value(t1, sec, "RANSAC 8-point", fit),
        );
        assert!(
            ba <= start,
            "{}: BA fit {ba} px, 8-point {start} px",
            t1.sections[sec].heading
        );
    }

    #[cfg(feature = "learned")]
    learned_relations(&w.tables);

    // A second run may replace a previous run's folder; a folder of other files is refused.
    assert!(repro::check_out(&out).is_ok());
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).expect("dir");
    std::fs::write(other.join("notes.txt"), "mine").expect("file");
    let err = repro::check_out(&other).expect_err("refused");
    assert!(err.contains("INDEX.md"), "{err}");
    assert_eq!(
        std::fs::read_to_string(other.join("notes.txt")).expect("kept"),
        "mine"
    );
}

/// With the learned path: the learned rows have their numbers, and relations between them and
/// the classical rows hold on the Human3.6M rigs.
#[cfg(feature = "learned")]
fn learned_relations(tables: &[Table]) {
    let t1 = table(tables, "table1_extrinsics");
    let (median_rot, worst_rot, mpjpe, fit) = (0, 1, 5, 6);
    let h36m = t1
        .sections
        .iter()
        .position(|s| s.heading.contains("Human3.6M"))
        .expect("a Human3.6M section");
    // `calibrate --init ttr` refines the better of the TTR's and the classical rig: at least
    // as good as the TTR's rig alone, in rotation and in the fit.
    for col in [median_rot, worst_rot, fit] {
        let (alone, ba) = (
            value(t1, h36m, "TTR alone", col),
            value(t1, h36m, "TTR + BA", col),
        );
        assert!(
            ba <= alone,
            "TTR + BA ({ba}) is worse than TTR alone ({alone}) in column {}",
            t1.columns[col]
        );
    }
    // The known-intrinsics upper bound is at least as good as TTR + BA.
    for col in [median_rot, mpjpe] {
        let (known, ba) = (
            value(t1, h36m, "known intrinsics", col),
            value(t1, h36m, "TTR + BA", col),
        );
        assert!(known <= ba, "known K {known}, TTR + BA {ba}, column {col}");
    }
    // Table 6: the TTR rows and the TER rows have a mean.
    let t6 = table(tables, "table6_mpjpe_h36m");
    let last = t6.columns.len() - 1;
    for label in [
        "uncalibrated, TTR per frame",
        "uncalibrated, TTR + TER",
        "uncalibrated, TER on the classical",
    ] {
        assert!(value(t6, 0, label, last) > 0.0, "{label}");
    }
    // Tables 4 and 5: every variant trained (a short budget's rig may triangulate nothing on
    // the benchmark, so only the training is required of the TTR variants).
    let t4 = table(tables, "table4_ttr_ablation");
    for label in ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)", "(g)", "(h)"] {
        assert!(
            value(t4, 0, label, 6) > 0.0,
            "Table 4 {label} training time"
        );
    }
    let t5 = table(tables, "table5_ter_ablation");
    for label in ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)", "(g)", "(h)"] {
        assert!(value(t5, 0, label, 0) > 0.0, "Table 5 {label}");
        assert!(value(t5, 0, label, 2) > 0.0, "Table 5 {label} held-out");
    }
    // Table 3's second half: every loss setting trained.
    let t3 = table(tables, "table3_gc_ablation");
    let sec = t3
        .sections
        .iter()
        .position(|s| s.heading.contains("training loss"))
        .expect("the training-loss section");
    for k in ["a", "b", "c", "d", "e", "f", "g", "h", "i"] {
        assert!(value(t3, sec, &format!("({k})"), 5) > 0.0, "Table 3 ({k})");
    }
}
