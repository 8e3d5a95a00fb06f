//! The bad-input catalogue (issue 12, part 3): one table of every bad input tried,
//! by component, run against the real `leap` binary. Each row must exit with its
//! status, without a panic, with a message that names the input and says what is
//! wrong, and without leaving any file behind (no half-written output, no
//! temporary file). The table, with what the user actually sees, is rendered to
//! `docs/bad-inputs.md` and compared with it, so the document cannot drift from
//! the tests: `LEAP_UPDATE_CATALOGUE=1 cargo test -p leap-cli --test
//! bad_input_catalogue` rewrites it.
//!
//! The fixtures are written by the project's own writers (`leap sim record`,
//! `leap train`, `leap adapt`, `leap export`, `leap sim wrist-record`, the
//! example configurations) and then damaged in one way per row.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use common::{leap, ok};

/// One bad input: what it is, how it is fed to `leap`, and what must come back.
struct Case {
    component: &'static str,
    bad: &'static str,
    args: &'static [&'static str],
    exit: i32,
    /// The input as the message must name it (a file, a flag or a value).
    names: &'static str,
    /// What is wrong, as the message must say it.
    says: &'static str,
}

const fn case(
    component: &'static str,
    bad: &'static str,
    args: &'static [&'static str],
    exit: i32,
    names: &'static str,
    says: &'static str,
) -> Case {
    Case {
        component,
        bad,
        args,
        exit,
        names,
        says,
    }
}

const DATASET: &str = "dataset CSV";
const LEAPBIN: &str = ".leapbin";
const BAG: &str = "MCAP bag";
const TOPICS: &str = "topics.toml";
const NODE: &str = "node config";
const DAMAGE: &str = "damage notation";
const WEIGHTS: &str = "weights JSON";
const MODEL: &str = "model bundle";
const MECH: &str = "mechanism file";
const WRIST: &str = "wrist CSV";
const CATALOGUE: &str = "catalogue file";
const ARGS: &str = "CLI arguments";
const WINDOW: &str = "adaptation window";

/// Rows in the order of the document. Every file named here is written by
/// [`fixtures`]; every output named here must not exist afterwards.
const CASES: &[Case] = &[
    // ---- dataset CSV (leap-data's reader, through `leap train`)
    case(
        DATASET,
        "file does not exist",
        &["train", "--data", "missing.csv", "--out", "m"],
        1,
        "missing.csv",
        "No such file",
    ),
    case(
        DATASET,
        "empty file (0 bytes)",
        &["train", "--data", "csv/empty.csv", "--out", "m"],
        1,
        "csv/empty.csv",
        "header",
    ),
    case(
        DATASET,
        "header only, no rows",
        &["train", "--data", "csv/header_only.csv", "--out", "m"],
        1,
        "csv/header_only.csv",
        "no recordings",
    ),
    case(
        DATASET,
        "a wrench column missing (fz_n)",
        &["train", "--data", "csv/no_fz.csv", "--out", "m"],
        1,
        "csv/no_fz.csv",
        "fz_n",
    ),
    case(
        DATASET,
        "NaN in a wrench column",
        &["train", "--data", "csv/nan.csv", "--out", "m"],
        1,
        "csv/nan.csv",
        "not finite",
    ),
    case(
        DATASET,
        "a word where a number belongs",
        &["train", "--data", "csv/word.csv", "--out", "m"],
        1,
        "csv/word.csv",
        "abc",
    ),
    case(
        DATASET,
        "quaternion not of unit norm",
        &["train", "--data", "csv/quat.csv", "--out", "m"],
        1,
        "csv/quat.csv",
        "quaternion",
    ),
    case(
        DATASET,
        "time goes backwards",
        &["train", "--data", "csv/backwards.csv", "--out", "m"],
        1,
        "csv/backwards.csv",
        "time",
    ),
    case(
        DATASET,
        "a row with a field too few",
        &["train", "--data", "csv/short_row.csv", "--out", "m"],
        1,
        "csv/short_row.csv",
        "line",
    ),
    case(
        DATASET,
        "unknown damage label (VC Q1)",
        &["train", "--data", "csv/badlabel.csv", "--out", "m"],
        1,
        "csv/badlabel.csv",
        "VC Q1",
    ),
    case(
        DATASET,
        "binary garbage",
        &["train", "--data", "csv/garbage.csv", "--out", "m"],
        1,
        "csv/garbage.csv",
        "",
    ),
    case(
        DATASET,
        "a folder with no dataset files",
        &["train", "--data", "emptydir", "--out", "m"],
        1,
        "emptydir",
        "no",
    ),
    case(
        DATASET,
        "poses-only input with NaN (sim wrench)",
        &[
            "sim",
            "wrench",
            "--input",
            "csv/poses_nan.csv",
            "--out",
            "o.csv",
        ],
        1,
        "csv/poses_nan.csv",
        "line 3",
    ),
    // ---- .leapbin
    case(
        LEAPBIN,
        "cut short (half the file)",
        &["train", "--data", "bin/cut.leapbin", "--out", "m"],
        1,
        "bin/cut.leapbin",
        "truncated",
    ),
    case(
        LEAPBIN,
        "one byte changed",
        &["train", "--data", "bin/flipped.leapbin", "--out", "m"],
        1,
        "bin/flipped.leapbin",
        "checksum",
    ),
    case(
        LEAPBIN,
        "only the magic bytes",
        &["train", "--data", "bin/magic_only.leapbin", "--out", "m"],
        1,
        "bin/magic_only.leapbin",
        "",
    ),
    case(
        LEAPBIN,
        "a CSV named .leapbin",
        &["train", "--data", "bin/csv_inside.leapbin", "--out", "m"],
        1,
        "bin/csv_inside.leapbin",
        "",
    ),
    // ---- MCAP bags (leap import)
    case(
        BAG,
        "bag does not exist",
        &[
            "import",
            "missing.mcap",
            "--topics",
            "topics.toml",
            "--out",
            "o.csv",
        ],
        1,
        "missing.mcap",
        "",
    ),
    case(
        BAG,
        "a text file named .mcap",
        &[
            "import",
            "bag/text.mcap",
            "--topics",
            "topics.toml",
            "--out",
            "o.csv",
        ],
        1,
        "bag/text.mcap",
        "MCAP",
    ),
    case(
        BAG,
        "empty file",
        &[
            "import",
            "bag/empty.mcap",
            "--topics",
            "topics.toml",
            "--out",
            "o.csv",
        ],
        1,
        "bag/empty.mcap",
        "",
    ),
    case(
        BAG,
        "cut inside the header",
        &[
            "import",
            "bag/header_cut.mcap",
            "--topics",
            "topics.toml",
            "--out",
            "o.csv",
        ],
        1,
        "bag/header_cut.mcap",
        "",
    ),
    case(
        BAG,
        "rosbag2 folder without an .mcap",
        &[
            "import",
            "emptydir",
            "--topics",
            "topics.toml",
            "--out",
            "o.csv",
        ],
        1,
        "emptydir",
        "mcap",
    ),
    case(
        BAG,
        "topics.toml names a wrench topic the bag lacks",
        &[
            "import",
            "bag/rec.mcap",
            "--topics",
            "topics/wrong_topic.toml",
            "--out",
            "o.csv",
        ],
        1,
        "/no/such/wrench",
        "",
    ),
    // ---- topics.toml
    case(
        TOPICS,
        "file does not exist",
        &[
            "import",
            "bag/rec.mcap",
            "--topics",
            "missing.toml",
            "--out",
            "o.csv",
        ],
        1,
        "missing.toml",
        "",
    ),
    case(
        TOPICS,
        "TOML syntax error",
        &[
            "import",
            "bag/rec.mcap",
            "--topics",
            "topics/syntax.toml",
            "--out",
            "o.csv",
        ],
        1,
        "topics/syntax.toml",
        "line",
    ),
    case(
        TOPICS,
        "unknown key",
        &[
            "import",
            "bag/rec.mcap",
            "--topics",
            "topics/unknown_key.toml",
            "--out",
            "o.csv",
        ],
        1,
        "topics/unknown_key.toml",
        "colour",
    ),
    case(
        TOPICS,
        "no [pose] table",
        &[
            "import",
            "bag/rec.mcap",
            "--topics",
            "topics/no_pose.toml",
            "--out",
            "o.csv",
        ],
        1,
        "topics/no_pose.toml",
        "pose",
    ),
    // ---- node config (leap ros2 --config; refused before any DDS traffic)
    case(
        NODE,
        "file does not exist",
        &["ros2", "--model", "model", "--config", "missing.toml"],
        1,
        "missing.toml",
        "",
    ),
    case(
        NODE,
        "no [[actuators]] and no [wrist]",
        &["ros2", "--model", "model", "--config", "node/empty.toml"],
        1,
        "node/empty.toml",
        "actuator",
    ),
    case(
        NODE,
        "[wrist] and [[actuators]] together",
        &["ros2", "--model", "model", "--config", "node/both.toml"],
        1,
        "node/both.toml",
        "together",
    ),
    case(
        NODE,
        "domain_id out of range (300)",
        &["ros2", "--model", "model", "--config", "node/domain.toml"],
        1,
        "node/domain.toml",
        "domain_id",
    ),
    case(
        NODE,
        "a topic name with a space",
        &["ros2", "--model", "model", "--config", "node/topic.toml"],
        1,
        "node/topic.toml",
        "output_topic",
    ),
    case(
        NODE,
        "[wrist] with five servo joints for six slots",
        &[
            "ros2",
            "--model",
            "model",
            "--config",
            "node/wrist_joints.toml",
        ],
        1,
        "node/wrist_joints.toml",
        "wrist.servo.joints",
    ),
    case(
        NODE,
        "[wrist] mechanism file missing",
        &[
            "ros2",
            "--model",
            "model",
            "--config",
            "node/wrist_mech.toml",
        ],
        1,
        "node/wrist_mech.toml",
        "no_such_wrist.toml",
    ),
    case(
        NODE,
        "[online] forgetting factor 1.5",
        &[
            "ros2",
            "--model",
            "model",
            "--config",
            "node/online_forgetting.toml",
        ],
        1,
        "node/online_forgetting.toml",
        "forgetting",
    ),
    case(
        NODE,
        "[online] pending = 0",
        &[
            "ros2",
            "--model",
            "model",
            "--config",
            "node/online_pending.toml",
        ],
        1,
        "node/online_pending.toml",
        "online.pending",
    ),
    case(
        NODE,
        "[online] unknown key",
        &[
            "ros2",
            "--model",
            "model",
            "--config",
            "node/online_key.toml",
        ],
        1,
        "node/online_key.toml",
        "treshold",
    ),
    // ---- damage notation
    case(
        DAMAGE,
        "level out of range (VC A9)",
        &[
            "sim",
            "record",
            "--damage",
            "VC A1, VC A9",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "VC A9",
        "out of range",
    ),
    case(
        DAMAGE,
        "unknown damage code (XX B2)",
        &[
            "sim",
            "record",
            "--damage",
            "XX B2",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "XX B2",
        "",
    ),
    case(
        DAMAGE,
        "unknown strut (VC D1)",
        &[
            "sim",
            "record",
            "--damage",
            "VC D1",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "VC D1",
        "strut",
    ),
    case(
        DAMAGE,
        "four damages (at most 3)",
        &[
            "sim",
            "record",
            "--damage",
            "VC A1, HC B3, VC B4, B C0",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "--damage",
        "at most 3",
    ),
    case(
        DAMAGE,
        "the same damage twice",
        &[
            "sim",
            "record",
            "--damage",
            "VC A1, vc a1",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "VC A1",
        "",
    ),
    case(
        DAMAGE,
        "a repair of a link that is not cut",
        &[
            "sim",
            "record",
            "--damage",
            "VC A1",
            "--repair",
            "VC B2",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "VC B2",
        "",
    ),
    case(
        DAMAGE,
        "a cut event on a burn coordinate",
        &[
            "sim",
            "record",
            "--seconds",
            "2",
            "--events",
            "1s: cut B A1",
            "--out",
            "o.csv",
        ],
        1,
        "--events",
        "burn coordinate",
    ),
    case(
        DAMAGE,
        "wrist slot beyond the mechanism (7: VC A1)",
        &[
            "sim",
            "wrist-record",
            "--damage",
            "7: VC A1",
            "--seconds",
            "1",
            "--out",
            "o.csv",
        ],
        1,
        "7",
        "slot",
    ),
    // ---- weights JSON (leap predict / eval / adapt --previous)
    case(
        WEIGHTS,
        "file does not exist",
        &[
            "predict",
            "--model",
            "model",
            "--weights",
            "missing.json",
            "--input",
            "rec.csv",
            "--out",
            "o.csv",
        ],
        1,
        "missing.json",
        "",
    ),
    case(
        WEIGHTS,
        "not JSON",
        &[
            "predict",
            "--model",
            "model",
            "--weights",
            "weights/text.json",
            "--input",
            "rec.csv",
            "--out",
            "o.csv",
        ],
        1,
        "weights/text.json",
        "",
    ),
    case(
        WEIGHTS,
        "one weight too few for the ensemble",
        &[
            "predict",
            "--model",
            "model",
            "--weights",
            "weights/short.json",
            "--input",
            "rec.csv",
            "--out",
            "o.csv",
        ],
        1,
        "weights/short.json",
        "",
    ),
    case(
        WEIGHTS,
        "a weight of 1e999 (overflows f64)",
        &[
            "predict",
            "--model",
            "model",
            "--weights",
            "weights/overflow.json",
            "--input",
            "rec.csv",
            "--out",
            "o.csv",
        ],
        1,
        "weights/overflow.json",
        "out of range",
    ),
    case(
        WEIGHTS,
        "single-HSA weights given to the wrist",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "w.json",
            "--data",
            "wrist.csv",
        ],
        1,
        "w.json",
        "",
    ),
    case(
        WEIGHTS,
        "--previous that is not a weights file",
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--previous",
            "topics.toml",
            "--out",
            "o.json",
        ],
        1,
        "topics.toml",
        "--previous",
    ),
    // ---- model bundle
    case(
        MODEL,
        "folder does not exist",
        &[
            "adapt",
            "--model",
            "no_model",
            "--window",
            "window.csv",
            "--out",
            "o.json",
        ],
        1,
        "no_model",
        "",
    ),
    case(
        MODEL,
        "model.json is not JSON",
        &[
            "adapt",
            "--model",
            "models/bad_json",
            "--window",
            "window.csv",
            "--out",
            "o.json",
        ],
        1,
        "models/bad_json",
        "model.json",
    ),
    case(
        MODEL,
        "model.safetensors cut short",
        &[
            "adapt",
            "--model",
            "models/cut_tensors",
            "--window",
            "window.csv",
            "--out",
            "o.json",
        ],
        1,
        "models/cut_tensors",
        "safetensors",
    ),
    case(
        MODEL,
        "model.safetensors missing",
        &[
            "adapt",
            "--model",
            "models/no_tensors",
            "--window",
            "window.csv",
            "--out",
            "o.json",
        ],
        1,
        "models/no_tensors",
        "safetensors",
    ),
    case(
        MODEL,
        "a dataset file given as the model",
        &[
            "predict",
            "--model",
            "rec.csv",
            "--weights",
            "w.json",
            "--input",
            "rec.csv",
            "--out",
            "o.csv",
        ],
        1,
        "rec.csv",
        "",
    ),
    // ---- mechanism file (leap wrist --mechanism)
    case(
        MECH,
        "file does not exist",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--mechanism",
            "missing.toml",
            "--weights",
            "ww.json",
            "--data",
            "wrist.csv",
        ],
        1,
        "missing.toml",
        "",
    ),
    case(
        MECH,
        "an endless file (/dev/zero)",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--mechanism",
            "/dev/zero",
            "--weights",
            "ww.json",
            "--data",
            "wrist.csv",
        ],
        1,
        "/dev/zero",
        "larger than 16 MiB",
    ),
    case(
        MECH,
        "TOML syntax error",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--mechanism",
            "mech/syntax.toml",
            "--weights",
            "ww.json",
            "--data",
            "wrist.csv",
        ],
        1,
        "mech/syntax.toml",
        "",
    ),
    case(
        MECH,
        "unknown key",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--mechanism",
            "mech/unknown_key.toml",
            "--weights",
            "ww.json",
            "--data",
            "wrist.csv",
        ],
        1,
        "mech/unknown_key.toml",
        "stiffnes",
    ),
    case(
        MECH,
        "a NaN in a transform",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--mechanism",
            "mech/nan.toml",
            "--weights",
            "ww.json",
            "--data",
            "wrist.csv",
        ],
        1,
        "mech/nan.toml",
        "",
    ),
    // ---- wrist CSV (leap wrist eval / predict)
    case(
        WRIST,
        "a single-HSA recording",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "ww.json",
            "--data",
            "rec.csv",
        ],
        1,
        "rec.csv",
        "servo0_rad",
    ),
    case(
        WRIST,
        "a label column missing (hsa2_damage)",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "ww.json",
            "--data",
            "wristcsv/no_label.csv",
        ],
        1,
        "wristcsv/no_label.csv",
        "hsa2_damage",
    ),
    case(
        WRIST,
        "NaN in a servo column",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "ww.json",
            "--data",
            "wristcsv/nan.csv",
        ],
        1,
        "wristcsv/nan.csv",
        "servo",
    ),
    case(
        WRIST,
        "time goes backwards",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "ww.json",
            "--data",
            "wristcsv/backwards.csv",
        ],
        1,
        "wristcsv/backwards.csv",
        "time",
    ),
    case(
        WRIST,
        "five servo slots for the six-slot wrist",
        &[
            "wrist",
            "predict",
            "--model",
            "model",
            "--weights",
            "ww.json",
            "--input",
            "wristcsv/five_slots.csv",
            "--out",
            "o.csv",
        ],
        1,
        "wristcsv/five_slots.csv",
        "5",
    ),
    case(
        WRIST,
        "header only, no rows",
        &[
            "wrist",
            "eval",
            "--model",
            "model",
            "--weights",
            "ww.json",
            "--data",
            "wristcsv/header_only.csv",
        ],
        1,
        "wristcsv/header_only.csv",
        "no samples",
    ),
    // ---- catalogue file (leap sim campaign --catalogue)
    case(
        CATALOGUE,
        "file does not exist",
        &[
            "sim",
            "campaign",
            "--catalogue",
            "missing.json",
            "--out",
            "camp",
        ],
        1,
        "missing.json",
        "",
    ),
    case(
        CATALOGUE,
        "not JSON",
        &[
            "sim",
            "campaign",
            "--catalogue",
            "cat/text.json",
            "--out",
            "camp",
        ],
        1,
        "cat/text.json",
        "not valid JSON",
    ),
    case(
        CATALOGUE,
        "no rows",
        &[
            "sim",
            "campaign",
            "--catalogue",
            "cat/no_rows.json",
            "--out",
            "camp",
        ],
        1,
        "cat/no_rows.json",
        "no rows",
    ),
    case(
        CATALOGUE,
        "a damage out of range in row 2",
        &[
            "sim",
            "campaign",
            "--catalogue",
            "cat/bad_damage.json",
            "--out",
            "camp",
        ],
        1,
        "cat/bad_damage.json",
        "row 2",
    ),
    case(
        CATALOGUE,
        "a row without damages",
        &[
            "sim",
            "campaign",
            "--catalogue",
            "cat/no_damages.json",
            "--out",
            "camp",
        ],
        1,
        "cat/no_damages.json",
        "damages",
    ),
    case(
        CATALOGUE,
        "the same HSA number twice",
        &[
            "sim",
            "campaign",
            "--catalogue",
            "cat/duplicate.json",
            "--out",
            "camp",
        ],
        1,
        "cat/duplicate.json",
        "already row",
    ),
    // ---- CLI arguments
    case(
        ARGS,
        "unknown subcommand",
        &["simulate"],
        2,
        "simulate",
        "unrecognized subcommand",
    ),
    case(
        ARGS,
        "a word for a number (--seconds ten)",
        &["sim", "record", "--seconds", "ten", "--out", "o.csv"],
        2,
        "ten",
        "--seconds",
    ),
    case(
        ARGS,
        "--seconds 0",
        &["sim", "record", "--seconds", "0", "--out", "o.csv"],
        1,
        "--seconds",
        "",
    ),
    case(
        ARGS,
        "--seconds NaN",
        &["sim", "record", "--seconds", "NaN", "--out", "o.csv"],
        1,
        "--seconds",
        "",
    ),
    case(
        ARGS,
        "--scale -1",
        &["demo", "--scale=-1", "--out", "r"],
        1,
        "--scale",
        "",
    ),
    case(
        ARGS,
        "--scale beyond 10",
        &["sim", "campaign", "--scale", "11", "--out", "camp"],
        1,
        "--scale",
        "(0, 10]",
    ),
    case(
        ARGS,
        "--specimens 0",
        &["sim", "characterize", "--specimens", "0"],
        1,
        "--specimens",
        "",
    ),
    case(
        ARGS,
        "wrist-rom --reference-pose-hz 0",
        &["sim", "wrist-rom", "--reference-pose-hz", "0"],
        1,
        "--reference-pose-hz",
        "(0, 100]",
    ),
    case(
        ARGS,
        "wrist-rom --reference-seconds NaN",
        &["sim", "wrist-rom", "--reference-seconds", "NaN"],
        1,
        "--reference-seconds",
        "finite",
    ),
    case(
        ARGS,
        "wrist-rom --reference-load 0,0,-3",
        &["sim", "wrist-rom", "--reference-load", "0,0,-3"],
        1,
        "--reference-load",
        "six",
    ),
    case(
        ARGS,
        "wrist-rom --reference-load-steps 0",
        &[
            "sim",
            "wrist-rom",
            "--reference-load",
            "0,0,-1,0,0,0",
            "--reference-load-steps",
            "0",
        ],
        1,
        "--reference-load-steps",
        "1 to",
    ),
    case(
        ARGS,
        "--epochs 0",
        &["train", "--data", "rec.csv", "--out", "m", "--epochs", "0"],
        1,
        "epochs",
        "",
    ),
    case(
        ARGS,
        "--ensemble-k 0",
        &[
            "train",
            "--data",
            "rec.csv",
            "--out",
            "m",
            "--ensemble-k",
            "0",
        ],
        1,
        "k",
        "",
    ),
    case(
        ARGS,
        "--top 0",
        &[
            "diagnose",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--top",
            "0",
        ],
        1,
        "--top",
        "",
    ),
    case(
        ARGS,
        "--export without --weights",
        &[
            "export", "--input", "rec.csv", "--out", "o.mcap", "--model", "model",
        ],
        2,
        "--weights",
        "required",
    ),
    case(
        ARGS,
        "output inside a file (rec.csv/o.csv)",
        &["sim", "record", "--seconds", "1", "--out", "rec.csv/o.csv"],
        1,
        "rec.csv",
        "",
    ),
    case(
        ARGS,
        "output onto an existing folder",
        &["sim", "record", "--seconds", "1", "--out", "emptydir"],
        1,
        "emptydir",
        "",
    ),
    case(
        ARGS,
        "model output onto an existing file",
        &[
            "train",
            "--data",
            "rec.csv",
            "--out",
            "rec.leapbin",
            "--epochs",
            "1",
        ],
        1,
        "rec.leapbin",
        "",
    ),
    // ---- adaptation windows (leap adapt / diagnose)
    case(
        WINDOW,
        "too short (two samples)",
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "win/two.csv",
            "--out",
            "o.json",
        ],
        1,
        "win/two.csv",
        "insufficient_excitation",
    ),
    case(
        WINDOW,
        "constant (the HSA never moves)",
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "win/constant.csv",
            "--out",
            "o.json",
        ],
        1,
        "win/constant.csv",
        "",
    ),
    case(
        WINDOW,
        "one motion only (a pure z ramp)",
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "win/one_motion.csv",
            "--out",
            "o.json",
        ],
        1,
        "win/one_motion.csv",
        "",
    ),
    case(
        WINDOW,
        "a row of NaN",
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "win/nan_row.csv",
            "--out",
            "o.json",
        ],
        1,
        "win/nan_row.csv",
        "not finite",
    ),
    case(
        WINDOW,
        "--seconds 0",
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--seconds",
            "0",
            "--out",
            "o.json",
        ],
        1,
        "--seconds",
        "positive",
    ),
    case(
        WINDOW,
        "too short for diagnose",
        &["diagnose", "--model", "model", "--window", "win/two.csv"],
        1,
        "win/two.csv",
        "",
    ),
];

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(p, bytes).unwrap();
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap()
}

/// The first `n` lines of a CSV text (header included), each ending in a newline.
fn head(text: &str, n: usize) -> String {
    text.lines().take(n).map(|l| format!("{l}\n")).collect()
}

/// `text` with field `col` (by header name) of data line `line` (1 = first row) set to `value`.
fn set_field(text: &str, line: usize, col: &str, value: &str) -> String {
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let c = header
        .iter()
        .position(|h| *h == col)
        .unwrap_or_else(|| panic!("no column {col} in {header:?}"));
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == line {
                let mut f: Vec<&str> = l.split(',').collect();
                f[c] = value;
                f.join(",") + "\n"
            } else {
                format!("{l}\n")
            }
        })
        .collect()
}

/// `text` without column `col`.
fn drop_column(text: &str, col: &str) -> String {
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == col).unwrap();
    text.lines()
        .map(|l| {
            let f: Vec<&str> = l
                .split(',')
                .enumerate()
                .filter(|(i, _)| *i != c)
                .map(|(_, v)| v)
                .collect();
            f.join(",") + "\n"
        })
        .collect()
}

/// Writes every file the rows name into `p`: the valid ones with `leap` itself,
/// the bad ones from the valid ones, one fault each.
fn fixtures(p: &Path) {
    std::fs::create_dir_all(p.join("train")).unwrap();
    std::fs::create_dir_all(p.join("emptydir")).unwrap();
    let record = |damage: &str, seed: &str, secs: &str, out: &str| {
        ok(
            &[
                "sim",
                "record",
                "--damage",
                damage,
                "--specimen-seed",
                seed,
                "--seconds",
                secs,
                "--seed",
                seed,
                "--out",
                out,
            ],
            p,
        );
    };
    record("", "1", "3", "train/a.csv");
    record("VC A1", "2", "3", "train/b.leapbin");
    record("VC C3", "3", "8", "window.csv");
    record("", "4", "1", "rec.csv");
    record("", "4", "1", "rec.leapbin");
    ok(
        &[
            "train",
            "--data",
            "train",
            "--out",
            "model",
            "--epochs",
            "1",
            "--ensemble-samples",
            "200",
            "--ensemble-k",
            "5",
            "--seed",
            "1",
        ],
        p,
    );
    ok(
        &[
            "adapt",
            "--model",
            "model",
            "--window",
            "window.csv",
            "--out",
            "w.json",
            "--force",
        ],
        p,
    );
    ok(
        &[
            "sim",
            "wrist-record",
            "--seconds",
            "1",
            "--seed",
            "2",
            "--out",
            "wrist.csv",
        ],
        p,
    );
    ok(
        &[
            "wrist",
            "adapt",
            "--model",
            "model",
            "--window",
            "wrist.csv",
            "--out",
            "ww.json",
            "--samples",
            "100",
        ],
        p,
    );
    ok(
        &["export", "--input", "rec.csv", "--out", "bag/rec.mcap"],
        p,
    );

    // Dataset CSV.
    let rec = read(p, "rec.csv");
    write(p, "csv/empty.csv", "");
    write(p, "csv/header_only.csv", head(&rec, 1));
    let rows = head(&rec, 6);
    write(p, "csv/no_fz.csv", drop_column(&rows, "fz_n"));
    write(p, "csv/nan.csv", set_field(&rows, 2, "fy_n", "NaN"));
    write(p, "csv/word.csv", set_field(&rows, 3, "px_m", "abc"));
    write(p, "csv/quat.csv", set_field(&rows, 2, "qw", "2"));
    write(p, "csv/backwards.csv", set_field(&rows, 3, "t_s", "0"));
    let mut short: Vec<String> = rows.lines().map(|l| l.to_string()).collect();
    short[2] = short[2].rsplit_once(',').unwrap().0.to_string();
    write(p, "csv/short_row.csv", short.join("\n") + "\n");
    write(
        p,
        "csv/badlabel.csv",
        set_field(&rows, 1, "damage", "VC Q1"),
    );
    write(
        p,
        "csv/garbage.csv",
        (0..=255u8).cycle().take(600).collect::<Vec<u8>>(),
    );
    write(
        p,
        "csv/poses_nan.csv",
        "t_s,px_m,py_m,pz_m,qw,qx,qy,qz\n0,0,0,0.068,1,0,0,0\n0.01,0,NaN,0.068,1,0,0,0\n",
    );

    // .leapbin.
    let bin = std::fs::read(p.join("rec.leapbin")).unwrap();
    write(p, "bin/cut.leapbin", &bin[..bin.len() / 2]);
    let mut flipped = bin.clone();
    flipped[bin.len() / 2] ^= 0x40;
    write(p, "bin/flipped.leapbin", flipped);
    write(p, "bin/magic_only.leapbin", &bin[..8]);
    write(p, "bin/csv_inside.leapbin", &rows);

    // Bags and topics.
    let bag = std::fs::read(p.join("bag/rec.mcap")).unwrap();
    write(p, "bag/text.mcap", "this is not a bag\n");
    write(p, "bag/empty.mcap", "");
    write(p, "bag/header_cut.mcap", &bag[..12]);
    let topics =
        "[pose]\nparent = \"hsa_base\"\nchild = \"hsa_top\"\n[wrench]\ntopic = \"/leap/wrench\"\n";
    write(p, "topics.toml", topics);
    write(
        p,
        "topics/wrong_topic.toml",
        topics.replace("/leap/wrench", "/no/such/wrench"),
    );
    write(
        p,
        "topics/syntax.toml",
        topics.replace("child = ", "child "),
    );
    write(
        p,
        "topics/unknown_key.toml",
        format!("{topics}colour = \"red\"\n"),
    );
    write(
        p,
        "topics/no_pose.toml",
        "[wrench]\ntopic = \"/leap/wrench\"\n",
    );

    // Node configurations, from the examples.
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../leap-ros2/examples");
    let node = std::fs::read_to_string(examples.join("node.toml")).unwrap();
    let wrist = std::fs::read_to_string(examples.join("wrist.toml")).unwrap();
    write(p, "node/empty.toml", "node_name = \"leap\"\n");
    let wrist_table = wrist.split_once("[wrist]").unwrap().1;
    write(p, "node/both.toml", format!("{node}\n[wrist]{wrist_table}"));
    write(
        p,
        "node/domain.toml",
        node.replacen("domain_id = 0", "domain_id = 300", 1),
    );
    write(
        p,
        "node/topic.toml",
        node.replacen("output_topic = \"", "output_topic = \"bad name ", 1),
    );
    write(
        p,
        "node/wrist_joints.toml",
        wrist.replace(", \"servo5\"", ""),
    );
    write(
        p,
        "node/wrist_mech.toml",
        wrist.replace(
            "# mechanism = \"my_wrist.toml\"",
            "mechanism = \"no_such_wrist.toml\"",
        ),
    );
    write(
        p,
        "node/online_forgetting.toml",
        format!("{node}\n[online]\nforgetting = 1.5\n"),
    );
    write(
        p,
        "node/online_pending.toml",
        format!("{wrist}\n[online]\npending = 0\n"),
    );
    write(
        p,
        "node/online_key.toml",
        format!("{node}\n[online]\ntreshold = 8.0\n"),
    );

    // Weights.
    let w = read(p, "w.json");
    write(p, "weights/text.json", "weights: 1, 2, 3\n");
    let v: serde_json::Value = serde_json::from_str(&w).unwrap();
    let mut short_w = v.clone();
    short_w["weights"].as_array_mut().unwrap().pop();
    write(
        p,
        "weights/short.json",
        serde_json::to_string_pretty(&short_w).unwrap(),
    );

    // The first weight written as 1e999: JSON allows the literal, f64 does not hold it.
    let at = w.find("\"weights\"").unwrap();
    let num = at
        + w[at..]
            .find(|ch: char| ch == '-' || ch.is_ascii_digit())
            .unwrap();
    let end = num + w[num..].find([',', '\n', ']']).unwrap();
    write(
        p,
        "weights/overflow.json",
        format!("{}1e999{}", &w[..num], &w[end..]),
    );

    // Model bundles.
    let model = p.join("model");
    for (name, skip) in [
        ("bad_json", ""),
        ("cut_tensors", ""),
        ("no_tensors", "model.safetensors"),
    ] {
        let dst = p.join("models").join(name);
        std::fs::create_dir_all(&dst).unwrap();
        for f in std::fs::read_dir(&model).unwrap() {
            let f = f.unwrap().path();
            let n = f.file_name().unwrap().to_str().unwrap().to_string();
            if n != skip {
                std::fs::copy(&f, dst.join(&n)).unwrap();
            }
        }
    }
    write(p, "models/bad_json/model.json", "{ \"model_config\": ");
    let t = std::fs::read(model.join("model.safetensors")).unwrap();
    write(p, "models/cut_tensors/model.safetensors", &t[..t.len() / 2]);

    // Mechanism files, from the paper's wrist.
    let mech_example =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../leap-mechanism/examples/paper_wrist.toml");
    let mech = std::fs::read_to_string(mech_example).unwrap();
    write(p, "mech/syntax.toml", mech.replacen(" = ", " ", 1));
    write(p, "mech/unknown_key.toml", format!("stiffnes = 3\n{mech}"));
    write(p, "mech/nan.toml", mech.replacen("0.0", "nan", 1));

    // Wrist CSV.
    let wr = read(p, "wrist.csv");
    let wrows = head(&wr, 6);
    write(
        p,
        "wristcsv/no_label.csv",
        drop_column(&wrows, "hsa2_damage"),
    );
    write(
        p,
        "wristcsv/nan.csv",
        set_field(&wrows, 2, "servo3_rad", "NaN"),
    );
    write(
        p,
        "wristcsv/backwards.csv",
        set_field(&wrows, 3, "t_s", "0"),
    );
    write(p, "wristcsv/header_only.csv", head(&wr, 1));
    let five = ["servo5_rad", "hsa5_specimen", "hsa5_damage", "hsa5_repairs"]
        .iter()
        .fold(wrows.clone(), |t, c| drop_column(&t, c));
    write(p, "wristcsv/five_slots.csv", five);

    // Catalogue files.
    write(p, "cat/text.json", "HSA 1: VC A1\n");
    write(p, "cat/no_rows.json", "{\"rows\": []}\n");
    write(
        p,
        "cat/bad_damage.json",
        r#"[{"hsa": 1, "damages": ["VC A1"]}, {"hsa": 2, "damages": ["VC A9"]}]"#,
    );
    write(
        p,
        "cat/no_damages.json",
        r#"{"rows": [{"hsa": 1, "repaired": false}]}"#,
    );
    write(
        p,
        "cat/duplicate.json",
        r#"[{"hsa": 3, "damages": ["VC A1"]}, {"hsa": 3, "damages": ["B C2"]}]"#,
    );

    // Adaptation windows, from the recorded one.
    let win = read(p, "window.csv");
    write(p, "win/two.csv", head(&win, 3));
    let first_row = win.lines().nth(1).unwrap();
    let header = win.lines().next().unwrap();
    let t_col = header.split(',').position(|h| h == "t_s").unwrap();
    let mut constant = format!("{header}\n");
    for i in 0..600 {
        let mut f: Vec<String> = first_row.split(',').map(|s| s.to_string()).collect();
        f[t_col] = format!("{}", i as f64 / 100.0);
        constant += &(f.join(",") + "\n");
    }
    write(p, "win/constant.csv", &constant);
    let pz = header.split(',').position(|h| h == "pz_m").unwrap();
    let fz = header.split(',').position(|h| h == "fz_n").unwrap();
    let mut ramp = format!("{header}\n");
    for (i, l) in constant.lines().skip(1).enumerate() {
        let mut f: Vec<String> = l.split(',').map(|s| s.to_string()).collect();
        let z: f64 = f[pz].parse().unwrap();
        f[pz] = format!("{}", z + 1e-5 * i as f64);
        f[fz] = format!("{}", -0.01 * i as f64);
        ramp += &(f.join(",") + "\n");
    }
    write(p, "win/one_motion.csv", ramp);
    let nan_row: String = win
        .lines()
        .enumerate()
        .take(400)
        .map(|(i, l)| {
            if i == 200 {
                // Every number of the row but its time.
                let mut g: Vec<String> = l.split(',').map(|s| s.to_string()).collect();
                for v in g.iter_mut().take(14).skip(1) {
                    *v = "NaN".into();
                }
                g.join(",") + "\n"
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    write(p, "win/nan_row.csv", nan_row);
}

/// Every path under `dir`, relative to it.
fn tree(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.insert(p.strip_prefix(dir).unwrap().to_path_buf());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out
}

/// What a row gave back.
struct Seen {
    code: Option<i32>,
    first_line: String,
}

fn shell_word(a: &str) -> String {
    if !a.is_empty()
        && a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:".contains(c))
    {
        a.to_string()
    } else {
        format!("\"{a}\"")
    }
}

/// A table cell: pipes escaped, inside a code span that survives backticks.
fn cell_code(s: &str) -> String {
    format!("`` {} ``", s.replace('|', "\\|"))
}

fn render(seen: &[Seen]) -> String {
    let mut md = String::from(
        "# Bad inputs and what the user sees\n\n\
         Every bad input the tests feed to `leap`, by component, with the exit status and the\n\
         first line of the error as the binary printed it. Generated by\n\
         `crates/leap-cli/tests/bad_input_catalogue.rs`, which runs each row and fails when this\n\
         file differs from what it saw; rewrite it with\n\
         `LEAP_UPDATE_CATALOGUE=1 cargo test -p leap-cli --test bad_input_catalogue`.\n\
         Each row is also checked to exit without a panic, to name the input and to leave no file\n\
         behind (no half-written output, no temporary file). The input files are written by\n\
         `leap` itself and then damaged one way each (see `fixtures` in the test). Exit status 2\n\
         is a command-line error found by the argument parser, 1 any other error.\n\n\
         | Component | Bad input | Command | Exit | What the user sees |\n\
         |---|---|---|---|---|\n",
    );
    for (c, s) in CASES.iter().zip(seen) {
        let cmd = std::iter::once("leap".to_string())
            .chain(c.args.iter().map(|a| shell_word(a)))
            .collect::<Vec<_>>()
            .join(" ");
        let code = s.code.map_or("signal".to_string(), |c| c.to_string());
        md += &format!(
            "| {} | {} | {} | {} | {} |\n",
            c.component,
            c.bad,
            cell_code(&cmd),
            code,
            cell_code(&s.first_line)
        );
    }
    md
}

fn check(c: &Case, out: &std::process::Output) -> Vec<String> {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let mut bad = Vec::new();
    let code = out.status.code();
    if code != Some(c.exit) {
        bad.push(format!("exit {code:?}, expected {}", c.exit));
    }
    for word in ["panicked", "RUST_BACKTRACE"] {
        if stderr.contains(word) {
            bad.push(format!("stderr contains {word:?}"));
        }
    }
    if stderr
        .chars()
        .any(|ch| ch.is_control() && ch != '\n' && ch != '\t')
    {
        bad.push("stderr carries raw control characters from the input".to_string());
    }
    if !stderr.contains(c.names) {
        bad.push(format!("the message does not name {:?}", c.names));
    }
    if !stderr.contains(c.says) {
        bad.push(format!("the message does not say {:?}", c.says));
    }
    bad.into_iter()
        .map(|b| {
            format!(
                "{} / {}: {b}\n    leap {:?}\n    stderr: {stderr}",
                c.component, c.bad, c.args
            )
        })
        .collect()
}

#[test]
fn every_bad_input_fails_cleanly_and_the_document_matches() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    fixtures(p);
    let before = tree(p);

    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Seen>>> = Mutex::new((0..CASES.len()).map(|_| None).collect());
    let failures = Mutex::new(Vec::new());
    let workers = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .clamp(2, 6);
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = CASES.get(i) else { break };
                let out = leap(c.args, p);
                failures.lock().unwrap().extend(check(c, &out));
                let stderr = String::from_utf8_lossy(&out.stderr);
                results.lock().unwrap()[i] = Some(Seen {
                    code: out.status.code(),
                    first_line: stderr.lines().next().unwrap_or("").to_string(),
                });
            });
        }
    });
    let after = tree(p);
    let mut failures = failures.into_inner().unwrap();
    let left: Vec<_> = after.difference(&before).collect();
    if !left.is_empty() {
        failures.push(format!("files left behind by the rows: {left:?}"));
    }
    let components: BTreeSet<&str> = CASES.iter().map(|c| c.component).collect();
    for want in [
        DATASET, LEAPBIN, BAG, TOPICS, NODE, DAMAGE, WEIGHTS, MODEL, MECH, WRIST, CATALOGUE, ARGS,
        WINDOW,
    ] {
        if !components.contains(want) {
            failures.push(format!("no row for component {want}"));
        }
    }
    assert!(
        failures.is_empty(),
        "{} problems:\n{}",
        failures.len(),
        failures.join("\n")
    );

    let seen: Vec<Seen> = results
        .into_inner()
        .unwrap()
        .into_iter()
        .map(|s| s.unwrap())
        .collect();
    let md = render(&seen);
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/bad-inputs.md");
    if std::env::var_os("LEAP_UPDATE_CATALOGUE").is_some() {
        let tmp = doc.with_extension("md.tmp");
        std::fs::write(&tmp, &md).unwrap();
        std::fs::rename(&tmp, &doc).unwrap();
        return;
    }
    let on_disk = std::fs::read_to_string(&doc).unwrap_or_default();
    if on_disk != md {
        let first = on_disk
            .lines()
            .zip(md.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(on_disk.lines().count().min(md.lines().count()));
        panic!(
            "docs/bad-inputs.md differs from what the rows give (first at line {}):\n  file: {:?}\n  runs: {:?}\n\
             rerun with LEAP_UPDATE_CATALOGUE=1 to rewrite it",
            first + 1,
            on_disk.lines().nth(first),
            md.lines().nth(first)
        );
    }
}
