//! The paper's catalogue of the 45 real HSAs and their damages.
//!
//! The simulator's campaign follows this table (which coordinates were cut or
//! burned, in which order, which HSAs were repaired and therefore held out of
//! training), so it must load exactly as printed. The printed table numbers burn
//! zones 1-3 (and once 0); rows are read with
//! [`DamageState::parse_catalogue`], whose mapping onto the canonical zones 0-2
//! is documented in [`crate::damage`].
//!
//! A verbatim copy of the table is embedded ([`embedded_catalogue`]) so that the
//! crate needs no files at run time; [`load_catalogue`] reads the same table from
//! `measurements.json` (or a file holding just the catalogue object or its rows).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::damage::{DamageError, DamageState};

/// The embedded copy of `seed_paper.hsa_catalogue` from `measurements.json`.
pub const EMBEDDED_CATALOGUE_JSON: &str = include_str!("../data/catalogue.json");

/// One HSA of the paper's table.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CatalogueEntry {
    /// The paper's HSA number (1-45).
    pub hsa: u32,
    /// Damages in the order they were applied, in canonical coordinates.
    pub damages: DamageState,
    /// Glued back together after damage; the paper keeps these out of training
    /// because the damage vector cannot see a repair.
    pub repaired: bool,
}

/// Why the catalogue could not be loaded; names the file and, for a bad row,
/// the row and HSA.
#[derive(Debug, Error)]
pub enum CatalogueError {
    #[error("cannot read HSA catalogue {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("HSA catalogue {path} is not valid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error(
        "HSA catalogue {path}: no rows found (expected seed_paper.hsa_catalogue.rows, rows, or an array of rows)"
    )]
    NoRows { path: PathBuf },
    #[error("HSA catalogue {path}, row {row}: {message}")]
    BadRow {
        path: PathBuf,
        /// 1-based position in the rows array.
        row: usize,
        message: String,
    },
    #[error("HSA catalogue {path}, row {row} (HSA {hsa}): {source}")]
    BadDamage {
        path: PathBuf,
        row: usize,
        hsa: u32,
        #[source]
        source: DamageError,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRow {
    hsa: u32,
    damages: Vec<String>,
    #[serde(default)]
    repaired: bool,
}

/// Read the catalogue from `measurements.json`, from a file with the catalogue
/// object, or from a bare JSON array of rows.
pub fn load_catalogue(path: &Path) -> Result<Vec<CatalogueEntry>, CatalogueError> {
    let text =
        leap_data::read_text_capped(path, 64 << 20).map_err(|source| CatalogueError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    parse_catalogue_json(&text, path)
}

/// As [`load_catalogue`], from text already in memory; errors name `<string>`.
pub fn catalogue_from_json_str(json: &str) -> Result<Vec<CatalogueEntry>, CatalogueError> {
    parse_catalogue_json(json, Path::new("<string>"))
}

/// The table embedded in the crate. It is checked by the crate's tests, so it
/// cannot fail to parse in a released build.
pub fn embedded_catalogue() -> Vec<CatalogueEntry> {
    parse_catalogue_json(
        EMBEDDED_CATALOGUE_JSON,
        Path::new("<embedded catalogue.json>"),
    )
    .expect("the embedded catalogue is checked by the crate's tests")
}

/// The rows as a catalogue file (`{"rows": [...]}`) in the printed numbering, as
/// the paper's table and [`load_catalogue`] have it: reads back to `entries`.
pub fn catalogue_to_json(entries: &[CatalogueEntry]) -> String {
    let rows: Vec<serde_json::Value> = entries
        .iter()
        .map(|e| {
            serde_json::json!({
                "hsa": e.hsa,
                "damages": e.damages.iter().map(|c| c.catalogue_notation()).collect::<Vec<_>>(),
                "repaired": e.repaired,
            })
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&serde_json::json!({ "rows": rows }))
        .expect("a JSON value always serialises");
    text.push('\n');
    text
}

fn parse_catalogue_json(text: &str, path: &Path) -> Result<Vec<CatalogueEntry>, CatalogueError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|source| CatalogueError::Json {
            path: path.to_path_buf(),
            source,
        })?;
    let rows = value
        .pointer("/seed_paper/hsa_catalogue/rows")
        .or_else(|| value.get("rows"))
        .or(Some(&value))
        .and_then(|v| v.as_array())
        .filter(|rows| !rows.is_empty())
        .ok_or_else(|| CatalogueError::NoRows {
            path: path.to_path_buf(),
        })?;
    let mut out = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let raw: RawRow =
            serde_json::from_value(row.clone()).map_err(|e| CatalogueError::BadRow {
                path: path.to_path_buf(),
                row: i + 1,
                message: e.to_string(),
            })?;
        let damages = DamageState::parse_catalogue(&raw.damages.join(", ")).map_err(|source| {
            CatalogueError::BadDamage {
                path: path.to_path_buf(),
                row: i + 1,
                hsa: raw.hsa,
                source,
            }
        })?;
        // The campaign names recordings after the catalogue's HSA, so a number
        // used twice would make two physical HSAs one.
        if let Some(first) = out.iter().position(|e: &CatalogueEntry| e.hsa == raw.hsa) {
            return Err(CatalogueError::BadRow {
                path: path.to_path_buf(),
                row: i + 1,
                message: format!("HSA {} is already row {}", raw.hsa, first + 1),
            });
        }
        out.push(CatalogueEntry {
            hsa: raw.hsa,
            damages,
            repaired: raw.repaired,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::damage::{DamageCoordinate, DamageKind};

    fn shared_measurements() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/calibration/measurements.json")
    }

    fn check_table(cat: &[CatalogueEntry]) {
        assert_eq!(cat.len(), 45);
        for (i, e) in cat.iter().enumerate() {
            assert_eq!(e.hsa as usize, i + 1);
            assert!(!e.damages.is_intact());
        }
        let hsa4: Vec<String> = cat[3]
            .damages
            .coordinates()
            .iter()
            .map(|c| c.to_string())
            .collect();
        assert_eq!(hsa4, ["B C0", "VC B3", "VC A7"]);
        let repaired: Vec<u32> = cat.iter().filter(|e| e.repaired).map(|e| e.hsa).collect();
        assert_eq!(repaired, [13, 20, 23, 35]);
        // HSAs 37-45 are the nine burn locations, printed B A1..B C3.
        let burns: Vec<DamageCoordinate> = cat[36..]
            .iter()
            .map(|e| {
                assert_eq!(e.damages.len(), 1);
                e.damages.coordinates()[0]
            })
            .collect();
        assert_eq!(burns, DamageCoordinate::burns());
        assert_eq!(cat[38].damages.to_string(), "B A2"); // printed "B A3"
        assert_eq!(
            cat[0].damages.to_string(),
            "VC A1, HC B3, VC B4",
            "order as applied"
        );
        // Every vertical-cut coordinate appears somewhere in the table.
        for vc in DamageCoordinate::vertical_cuts() {
            assert!(cat.iter().any(|e| e.damages.contains(vc)), "{vc}");
        }
        assert!(cat
            .iter()
            .flat_map(|e| e.damages.iter())
            .any(|c| c.kind == DamageKind::HorizontalCut));
    }

    #[test]
    fn embedded_table_parses_as_printed() {
        check_table(&embedded_catalogue());
    }

    #[test]
    fn embedded_copy_equals_shared_file() {
        let path = shared_measurements();
        if !path.exists() {
            eprintln!("{} not present; skipping the comparison", path.display());
            return;
        }
        let shared = load_catalogue(&path).unwrap();
        check_table(&shared);
        assert_eq!(shared, embedded_catalogue());
        // And the JSON rows themselves are identical, not just their parse.
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let b: serde_json::Value = serde_json::from_str(EMBEDDED_CATALOGUE_JSON).unwrap();
        assert_eq!(a.pointer("/seed_paper/hsa_catalogue/rows"), b.get("rows"));
    }

    #[test]
    fn written_catalogue_reads_back_the_same() {
        let table = embedded_catalogue();
        let text = catalogue_to_json(&table);
        assert_eq!(catalogue_from_json_str(&text).unwrap(), table);
        // Printed numbering: canonical burn zone 2 of strut A is printed "B A3".
        assert!(text.contains("\"B A3\""), "{text}");
    }

    #[test]
    fn bad_rows_name_file_and_row() {
        let e = catalogue_from_json_str(
            r#"[{"hsa": 1, "damages": ["VC A1"]}, {"hsa": 2, "damages": ["VC A9"]}]"#,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("<string>") && e.contains("row 2") && e.contains("HSA 2"),
            "{e}"
        );
        assert!(e.contains("`VC A9`"), "{e}");
        let e = catalogue_from_json_str(r#"{"rows": [{"hsa": 1}]}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 1") && e.contains("damages"), "{e}");
        let e = catalogue_from_json_str("{").unwrap_err().to_string();
        assert!(e.contains("not valid JSON"), "{e}");
        let e = catalogue_from_json_str(r#"{"x": 1}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no rows"), "{e}");
        let e = catalogue_from_json_str(r#"{"rows": []}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no rows"), "{e}");
        let e = catalogue_from_json_str(
            r#"[{"hsa": 3, "damages": ["VC A1"]}, {"hsa": 3, "damages": ["VC A2"]}]"#,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("row 2") && e.contains("HSA 3 is already row 1"),
            "{e}"
        );
        let e = load_catalogue(Path::new("/nonexistent/measurements.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/measurements.json"), "{e}");
    }
}
