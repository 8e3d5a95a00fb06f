//! Checks for the dataset readers of leap-data: CSV, `.leapbin` and the wrist CSV.

use std::path::Path;

use leap_data::wrist::{read_wrist_csv, read_wrist_csv_bytes, write_wrist_csv};
use leap_data::{read_dataset, read_dataset_bytes, write_segments, Format, Segment};

use crate::alloc::bounded;
use crate::{input_hash, scratch_path};

/// What a dataset read may allocate at once: a row in memory (pose, wrench,
/// time, ~112 bytes) can come from a CSV line of ~30 bytes, and vectors double.
fn dataset_limit(len: usize) -> usize {
    (1 << 20) + 32 * len
}

fn read_bounded(data: &[u8], name: &str) -> Result<Vec<Segment>, leap_data::DataError> {
    bounded(name, data.len(), dataset_limit(data.len()), || {
        read_dataset_bytes(data, Path::new(name))
    })
}

/// Writes `segments` in `format` and reads them back: the same segments, bit
/// for bit (the schema promises bit-identical floats in both forms).
fn assert_round_trip(segments: &[Segment], format: Format, what: &str) {
    if segments.iter().all(|s| s.is_empty()) {
        return;
    }
    let path = scratch_path(&format!("round-trip.{}", format.extension()));
    write_segments(&path, format, segments)
        .unwrap_or_else(|e| panic!("{what}: accepted on read, refused on write: {e}"));
    let back = read_dataset(&path)
        .unwrap_or_else(|e| panic!("{what}: written as {format:?}, not readable back: {e}"));
    let _ = std::fs::remove_file(&path);
    assert_eq!(
        back, segments,
        "{what}: written as {format:?} and read back, the segments differ"
    );
}

/// Any bytes as a CSV dataset: no panic, bounded allocation; what reads writes
/// back (as CSV and as `.leapbin`) to the same segments.
pub fn dataset_csv(data: &[u8]) {
    if data.starts_with(b"LEAPBIN\0") {
        return; // the leapbin target's input
    }
    if let Ok(segments) = read_bounded(data, "fuzz.csv") {
        assert_round_trip(&segments, Format::Csv, "CSV");
        assert_round_trip(&segments, Format::Binary, "CSV as .leapbin");
    }
}

/// Any bytes as a `.leapbin`: no panic, bounded allocation; a file that reads
/// writes back to the same segments, and the same file cut short at any byte
/// or with any one byte changed is refused (the byte is chosen by the input's
/// hash, so the fuzzer and the replay cover many positions).
pub fn dataset_leapbin(data: &[u8]) {
    let Ok(segments) = read_bounded(data, "fuzz.leapbin") else {
        return;
    };
    assert_round_trip(&segments, Format::Binary, ".leapbin");
    leapbin_damage_is_refused(data, input_hash(data));
}

/// The truncation and corruption property of a `.leapbin` that reads, at the
/// positions `seed` picks.
pub fn leapbin_damage_is_refused(data: &[u8], seed: u64) {
    if data.is_empty() {
        return;
    }
    let cut = (seed % data.len() as u64) as usize;
    let r = read_bounded(&data[..cut], "fuzz-cut.leapbin");
    assert!(
        r.is_err(),
        ".leapbin cut at byte {cut} of {} read without an error",
        data.len()
    );
    let at = ((seed >> 20) % data.len() as u64) as usize;
    let mut bad = data.to_vec();
    bad[at] ^= 1 + ((seed >> 40) % 255) as u8;
    if bad == data {
        return;
    }
    let r = read_bounded(&bad, "fuzz-flipped.leapbin");
    assert!(
        r.is_err(),
        ".leapbin with byte {at} of {} changed read without an error",
        data.len()
    );
}

/// Any bytes as a wrist CSV (`leap_data::wrist`): no panic, bounded allocation;
/// what reads writes back (`write_wrist_csv`) and reads again to the same
/// segments, bit for bit (the writer prints the shortest round-tripping floats).
pub fn wrist_csv(data: &[u8]) {
    let Ok(segments) = bounded("wrist CSV", data.len(), dataset_limit(data.len()), || {
        read_wrist_csv_bytes(data, Path::new("fuzz-wrist.csv"))
    }) else {
        return;
    };
    if segments.is_empty() {
        return; // a header alone: nothing to write back
    }
    let path = scratch_path("round-trip-wrist.csv");
    write_wrist_csv(&path, &segments)
        .unwrap_or_else(|e| panic!("wrist CSV: accepted on read, refused on write: {e}"));
    let back = read_wrist_csv(&path)
        .unwrap_or_else(|e| panic!("wrist CSV: written, not readable back: {e}"));
    let _ = std::fs::remove_file(&path);
    assert_eq!(
        back, segments,
        "wrist CSV: written and read back, the segments differ"
    );
}
