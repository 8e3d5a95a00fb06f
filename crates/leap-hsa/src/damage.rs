//! The paper's discrete damage coordinates of an HSA and damage states built from them.
//!
//! LEAP sees damage only as a sparse binary vector. This module fixes what each
//! of its 54 entries means, so that the simulator, the dataset files and a trained
//! model all speak about the same lattice members.
//!
//! # Coordinates
//! * Vertical cut `VC {A,B,C}{0..7}`: one of the 8 links of reinforced strut A, B
//!   or C, counted from the base (height 0) to the top (height 7).
//! * Horizontal cut `HC {A,B,C}{0..6}`: one of the links at the 7 levels between
//!   links of the struts; `HC A3` joins strut A to its neighbour at level 3.
//! * Burn `B {A,B,C}{0..2}`: one of the 3 zones (lower, middle, upper) of a strut.
//!
//! # Index order of the damage vector (fixed; models and datasets depend on it)
//! | index   | coordinates                         |
//! |---------|-------------------------------------|
//! | 0..8    | VC A0 .. VC A7                      |
//! | 8..16   | VC B0 .. VC B7                      |
//! | 16..24  | VC C0 .. VC C7                      |
//! | 24..31  | HC A0 .. HC A6                      |
//! | 31..38  | HC B0 .. HC B6                      |
//! | 38..45  | HC C0 .. HC C6                      |
//! | 45..48  | B A0 .. B A2                        |
//! | 48..51  | B B0 .. B B2                        |
//! | 51..54  | B C0 .. B C2                        |
//!
//! # Notation
//! The canonical form is the paper's: kind code, a space, strut letter and level,
//! e.g. `"VC A1"`, `"HC B3"`, `"B C0"`; a damage state is a comma-separated list
//! in the order the damages were applied, e.g. `"VC A1, HC B3"`, and the intact
//! state prints as the empty string. Parsing is forgiving in form but strict in
//! meaning: case does not matter, and the code may be joined to the strut by
//! spaces, `-`, `_` or nothing (`"vc a1"`, `"VC-A1"`, `"vca1"`); `""`, `"intact"`
//! and `"none"` mean intact. Levels must be in range and there are no duplicates
//! and at most [`MAX_DAMAGES`] damages.
//!
//! # Burn zones in the paper's catalogue
//! Canonical burn zones are 0-2, as the method defines 3 zones per strut. The
//! paper's table of 45 HSAs prints burn zones 1-3 for its nine burn specimens
//! (HSAs 37-45: `B A1`..`B C3`) and once zone 0 (`B C0`, HSA 4). For that table
//! only ([`DamageCoordinate::parse_catalogue`], [`DamageState::parse_catalogue`])
//! printed zones 1, 2, 3 map to zones 0, 1, 2 and printed zone 0 maps to zone 0
//! (the lowest zone, which is what "0" can only mean on a 1-based scale). So
//! catalogue `B A3` is canonical `B A2`, catalogue `B C0` and `B C1` are both
//! canonical `B C0`. Cut heights are printed 0-based in the table and unchanged.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use thiserror::Error;

/// Length of the HSA damage vector.
pub const DAMAGE_DIM: usize = 54;
/// The paper never applies more than 3 damages to one HSA.
pub const MAX_DAMAGES: usize = 3;
/// Links per reinforced strut, i.e. vertical-cut heights 0..=7.
pub const VERTICAL_CUT_HEIGHTS: u8 = 8;
/// Levels of horizontal links, i.e. horizontal-cut heights 0..=6.
pub const HORIZONTAL_CUT_HEIGHTS: u8 = 7;
/// Burn zones per strut, 0..=2.
pub const BURN_ZONES: u8 = 3;

/// One of the three reinforced struts of the HSA.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Strut {
    A,
    B,
    C,
}

impl Strut {
    /// All struts in index order.
    pub const ALL: [Strut; 3] = [Strut::A, Strut::B, Strut::C];

    /// Position of the strut in the index order (A=0, B=1, C=2); also its
    /// angular slot around the cylinder axis in the lattice model.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Inverse of [`Strut::index`].
    pub fn from_index(i: usize) -> Option<Strut> {
        Strut::ALL.get(i).copied()
    }

    /// The letter used in the paper's notation.
    pub fn letter(self) -> char {
        match self {
            Strut::A => 'A',
            Strut::B => 'B',
            Strut::C => 'C',
        }
    }

    /// Case-insensitive inverse of [`Strut::letter`].
    pub fn from_letter(c: char) -> Option<Strut> {
        match c.to_ascii_uppercase() {
            'A' => Some(Strut::A),
            'B' => Some(Strut::B),
            'C' => Some(Strut::C),
            _ => None,
        }
    }
}

impl fmt::Display for Strut {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.letter())
    }
}

/// What happened to the lattice at a coordinate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum DamageKind {
    /// A cut through one link of a reinforced strut.
    VerticalCut,
    /// A cut through one horizontal link.
    HorizontalCut,
    /// A burn that fuses the links of one zone of a strut.
    Burn,
}

impl DamageKind {
    /// All kinds in index order.
    pub const ALL: [DamageKind; 3] = [
        DamageKind::VerticalCut,
        DamageKind::HorizontalCut,
        DamageKind::Burn,
    ];

    /// The paper's code: `VC`, `HC` or `B`.
    pub fn code(self) -> &'static str {
        match self {
            DamageKind::VerticalCut => "VC",
            DamageKind::HorizontalCut => "HC",
            DamageKind::Burn => "B",
        }
    }

    /// Number of levels per strut (heights for cuts, zones for burns).
    pub fn levels(self) -> u8 {
        match self {
            DamageKind::VerticalCut => VERTICAL_CUT_HEIGHTS,
            DamageKind::HorizontalCut => HORIZONTAL_CUT_HEIGHTS,
            DamageKind::Burn => BURN_ZONES,
        }
    }

    /// Number of coordinates of this kind (3 struts times levels).
    pub fn count(self) -> usize {
        3 * self.levels() as usize
    }

    /// Index of the first coordinate of this kind in the damage vector.
    pub fn offset(self) -> usize {
        match self {
            DamageKind::VerticalCut => 0,
            DamageKind::HorizontalCut => DamageKind::VerticalCut.count(),
            DamageKind::Burn => DamageKind::VerticalCut.count() + DamageKind::HorizontalCut.count(),
        }
    }

    /// What a level of this kind is called in messages ("height" or "zone").
    pub fn level_name(self) -> &'static str {
        match self {
            DamageKind::VerticalCut | DamageKind::HorizontalCut => "height",
            DamageKind::Burn => "zone",
        }
    }

    /// Cuts remove a link and can be repaired by gluing it; burns cannot.
    pub fn is_cut(self) -> bool {
        matches!(self, DamageKind::VerticalCut | DamageKind::HorizontalCut)
    }

    /// Inverse of [`DamageKind::code`], case-insensitive.
    pub fn from_code(code: &str) -> Option<DamageKind> {
        match code.to_ascii_uppercase().as_str() {
            "VC" => Some(DamageKind::VerticalCut),
            "HC" => Some(DamageKind::HorizontalCut),
            "B" => Some(DamageKind::Burn),
            _ => None,
        }
    }
}

impl fmt::Display for DamageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DamageKind::VerticalCut => "vertical cut",
            DamageKind::HorizontalCut => "horizontal cut",
            DamageKind::Burn => "burn",
        })
    }
}

/// What is wrong with a damage token, list or vector. Every variant names the
/// offending token as the user wrote it.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum DamageError {
    #[error(
        "unknown damage code in `{token}`: expected VC (vertical cut), HC (horizontal cut) or \
         B (burn), then strut A, B or C and a level, e.g. \"VC A1\", \"HC B3\", \"B C0\""
    )]
    UnknownCode { token: String },
    #[error("unknown strut in `{token}`: the reinforced struts are A, B and C")]
    UnknownStrut { token: String },
    #[error("missing or malformed level in `{token}`: expected a number after the strut letter, e.g. \"VC A1\"")]
    BadLevel { token: String },
    #[error(
        "`{token}`: {kind} {level_name} {level} is out of range, {kind} {level_name}s are 0-{max}{hint}"
    )]
    OutOfRange {
        token: String,
        kind: DamageKind,
        level_name: &'static str,
        level: u64,
        max: u8,
        hint: &'static str,
    },
    #[error("duplicate damage `{token}`: {coordinate} is already in the damage state")]
    Duplicate {
        token: String,
        coordinate: DamageCoordinate,
    },
    #[error("too many damages at `{token}`: an HSA carries at most {MAX_DAMAGES} damages")]
    TooMany { token: String },
    #[error("empty damage entry in `{list}`: entries are separated by single commas")]
    EmptyEntry { list: String },
    #[error("damage vector has length {len}, the HSA scheme has {DAMAGE_DIM} coordinates")]
    VectorLength { len: usize },
}

const CATALOGUE_HINT: &str = " (the paper's catalogue prints burn zones 1-3; \
                              read it with DamageState::parse_catalogue, which maps them to 0-2)";

/// One damageable place of the lattice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct DamageCoordinate {
    pub kind: DamageKind,
    pub strut: Strut,
    /// Height of a cut (0 = nearest the base) or zone of a burn.
    pub level: u8,
}

impl DamageCoordinate {
    /// Checked constructor; the `token` in an error is the canonical spelling.
    pub fn new(kind: DamageKind, strut: Strut, level: u8) -> Result<Self, DamageError> {
        if level >= kind.levels() {
            return Err(out_of_range(
                format!("{} {}{}", kind.code(), strut.letter(), level),
                kind,
                level as u64,
            ));
        }
        Ok(DamageCoordinate { kind, strut, level })
    }

    /// Position in the damage vector (see the module doc for the order).
    pub fn index(&self) -> usize {
        self.kind.offset() + self.strut.index() * self.kind.levels() as usize + self.level as usize
    }

    /// Inverse of [`DamageCoordinate::index`]; `None` for `i >= DAMAGE_DIM`.
    pub fn from_index(i: usize) -> Option<DamageCoordinate> {
        let kind = DamageKind::ALL
            .into_iter()
            .find(|k| i >= k.offset() && i < k.offset() + k.count())?;
        let within = i - kind.offset();
        let levels = kind.levels() as usize;
        Some(DamageCoordinate {
            kind,
            strut: Strut::from_index(within / levels)?,
            level: (within % levels) as u8,
        })
    }

    /// All 54 coordinates in index order.
    pub fn all() -> Vec<DamageCoordinate> {
        (0..DAMAGE_DIM)
            .filter_map(DamageCoordinate::from_index)
            .collect()
    }

    /// All coordinates of one kind, in index order.
    pub fn of_kind(kind: DamageKind) -> Vec<DamageCoordinate> {
        (kind.offset()..kind.offset() + kind.count())
            .filter_map(DamageCoordinate::from_index)
            .collect()
    }

    /// The 24 vertical cuts.
    pub fn vertical_cuts() -> Vec<DamageCoordinate> {
        Self::of_kind(DamageKind::VerticalCut)
    }

    /// The 21 horizontal cuts.
    pub fn horizontal_cuts() -> Vec<DamageCoordinate> {
        Self::of_kind(DamageKind::HorizontalCut)
    }

    /// The 9 burns.
    pub fn burns() -> Vec<DamageCoordinate> {
        Self::of_kind(DamageKind::Burn)
    }

    /// Parse one token in the numbering of the paper's HSA catalogue, where burn
    /// zones are printed 1-3 (and once 0); see the module doc for the mapping.
    pub fn parse_catalogue(token: &str) -> Result<DamageCoordinate, DamageError> {
        parse_token(token, Numbering::Catalogue)
    }

    /// The token in the catalogue's numbering (burn zones printed 1-3), so that
    /// [`DamageCoordinate::parse_catalogue`] reads it back as this coordinate.
    pub fn catalogue_notation(&self) -> String {
        let printed = match self.kind {
            DamageKind::Burn => self.level + 1,
            _ => self.level,
        };
        format!("{} {}{}", self.kind.code(), self.strut.letter(), printed)
    }
}

impl fmt::Display for DamageCoordinate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {}{}",
            self.kind.code(),
            self.strut.letter(),
            self.level
        )
    }
}

impl FromStr for DamageCoordinate {
    type Err = DamageError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_token(s, Numbering::Canonical)
    }
}

/// Serialised as its notation (`"VC A1"`), so files and model bundles stay readable.
impl Serialize for DamageCoordinate {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for DamageCoordinate {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Numbering {
    Canonical,
    Catalogue,
}

fn out_of_range(token: String, kind: DamageKind, level: u64) -> DamageError {
    DamageError::OutOfRange {
        token,
        kind,
        level_name: kind.level_name(),
        level,
        max: kind.levels() - 1,
        hint: "",
    }
}

fn parse_token(raw: &str, numbering: Numbering) -> Result<DamageCoordinate, DamageError> {
    let token = raw.trim();
    let upper = token.to_ascii_uppercase();
    let (kind, rest) = if let Some(r) = upper.strip_prefix("VC") {
        (DamageKind::VerticalCut, r)
    } else if let Some(r) = upper.strip_prefix("HC") {
        (DamageKind::HorizontalCut, r)
    } else if let Some(r) = upper.strip_prefix('B') {
        (DamageKind::Burn, r)
    } else {
        return Err(DamageError::UnknownCode {
            token: token.to_string(),
        });
    };
    // Separator between code and strut: spaces, '-', '_' or nothing.
    let rest = rest.trim_start_matches([' ', '\t', '-', '_']);
    let mut chars = rest.chars();
    let Some(strut_char) = chars.next() else {
        return Err(DamageError::UnknownStrut {
            token: token.to_string(),
        });
    };
    let Some(strut) = Strut::from_letter(strut_char) else {
        // A letter right after a non-strut letter ("BURN A1") means the
        // code itself is wrong; otherwise the strut is ("VC D1").
        if chars.next().is_some_and(|c| c.is_ascii_alphabetic()) {
            return Err(DamageError::UnknownCode {
                token: token.to_string(),
            });
        }
        return Err(DamageError::UnknownStrut {
            token: token.to_string(),
        });
    };
    let digits = chars.as_str().trim();
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) {
        return Err(DamageError::BadLevel {
            token: token.to_string(),
        });
    }
    let Ok(printed) = digits.parse::<u64>() else {
        // Only absurdly long digit strings fail here.
        return Err(out_of_range(token.to_string(), kind, u64::MAX));
    };
    let level = match (numbering, kind) {
        (Numbering::Catalogue, DamageKind::Burn) => {
            if printed > BURN_ZONES as u64 {
                return Err(DamageError::OutOfRange {
                    token: token.to_string(),
                    kind,
                    level_name: "printed catalogue zone",
                    level: printed,
                    max: BURN_ZONES,
                    hint: " (catalogue zones 1-3 are zones 0-2, catalogue zone 0 is zone 0)",
                });
            }
            printed.saturating_sub(1)
        }
        _ => printed,
    };
    if level >= kind.levels() as u64 {
        let mut e = out_of_range(token.to_string(), kind, level);
        if kind == DamageKind::Burn && level == BURN_ZONES as u64 {
            if let DamageError::OutOfRange { hint, .. } = &mut e {
                *hint = CATALOGUE_HINT;
            }
        }
        return Err(e);
    }
    Ok(DamageCoordinate {
        kind,
        strut,
        level: level as u8,
    })
}

/// The damages of one HSA, in the order they were applied.
///
/// The order is kept because sequential damage studies (cut, record, cut
/// again) need it; the damage vector itself forgets it. Invariants: at most
/// [`MAX_DAMAGES`] entries, no duplicates.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct DamageState {
    applied: Vec<DamageCoordinate>,
}

impl DamageState {
    /// No damage.
    pub fn intact() -> DamageState {
        DamageState::default()
    }

    /// Parse a comma-separated list in canonical notation (see the module doc).
    pub fn parse(list: &str) -> Result<DamageState, DamageError> {
        parse_list(list, Numbering::Canonical)
    }

    /// Parse a list in the numbering of the paper's HSA catalogue (burn zones
    /// printed 1-3, see the module doc).
    pub fn parse_catalogue(list: &str) -> Result<DamageState, DamageError> {
        parse_list(list, Numbering::Catalogue)
    }

    /// Build from coordinates in application order, checking the invariants.
    pub fn from_coordinates<I>(coords: I) -> Result<DamageState, DamageError>
    where
        I: IntoIterator<Item = DamageCoordinate>,
    {
        let mut s = DamageState::intact();
        for c in coords {
            s.push(c)?;
        }
        Ok(s)
    }

    /// Build from a binary damage vector; the application order is unknown
    /// there, so the coordinates come out in index order.
    pub fn from_vector(v: &[bool]) -> Result<DamageState, DamageError> {
        if v.len() != DAMAGE_DIM {
            return Err(DamageError::VectorLength { len: v.len() });
        }
        DamageState::from_coordinates(
            v.iter()
                .enumerate()
                .filter(|(_, &set)| set)
                .filter_map(|(i, _)| DamageCoordinate::from_index(i)),
        )
    }

    /// Apply one more damage.
    pub fn push(&mut self, c: DamageCoordinate) -> Result<(), DamageError> {
        self.push_token(c, c.to_string())
    }

    fn push_token(&mut self, c: DamageCoordinate, token: String) -> Result<(), DamageError> {
        if self.contains(c) {
            return Err(DamageError::Duplicate {
                token,
                coordinate: c,
            });
        }
        if self.applied.len() >= MAX_DAMAGES {
            return Err(DamageError::TooMany { token });
        }
        self.applied.push(c);
        Ok(())
    }

    /// Whether `c` is damaged.
    pub fn contains(&self, c: DamageCoordinate) -> bool {
        self.applied.contains(&c)
    }

    /// Number of damages.
    pub fn len(&self) -> usize {
        self.applied.len()
    }

    /// No damage at all.
    pub fn is_intact(&self) -> bool {
        self.applied.is_empty()
    }

    /// Same as [`DamageState::is_intact`], for collection-like use.
    pub fn is_empty(&self) -> bool {
        self.applied.is_empty()
    }

    /// The damages in application order.
    pub fn coordinates(&self) -> &[DamageCoordinate] {
        &self.applied
    }

    /// Iterate in application order.
    pub fn iter(&self) -> impl Iterator<Item = &DamageCoordinate> {
        self.applied.iter()
    }

    /// The binary damage vector LEAP sees (length [`DAMAGE_DIM`]).
    pub fn to_vector(&self) -> Vec<bool> {
        let mut v = vec![false; DAMAGE_DIM];
        for c in &self.applied {
            v[c.index()] = true;
        }
        v
    }

    /// The state with some coordinates removed, order otherwise kept. A repaired
    /// link is topologically intact, so the damage vector of a repaired HSA is
    /// `state.without(&repairs).to_vector()`. Coordinates not present are ignored.
    pub fn without(&self, removed: &[DamageCoordinate]) -> DamageState {
        DamageState {
            applied: self
                .applied
                .iter()
                .copied()
                .filter(|c| !removed.contains(c))
                .collect(),
        }
    }

    /// Same damages regardless of the order they were applied in.
    pub fn same_damages(&self, other: &DamageState) -> bool {
        self.len() == other.len() && self.applied.iter().all(|c| other.contains(*c))
    }
}

fn parse_list(list: &str, numbering: Numbering) -> Result<DamageState, DamageError> {
    let trimmed = list.trim();
    if trimmed.is_empty()
        || trimmed.eq_ignore_ascii_case("intact")
        || trimmed.eq_ignore_ascii_case("none")
    {
        return Ok(DamageState::intact());
    }
    let mut state = DamageState::intact();
    for token in trimmed.split(',') {
        let token = token.trim();
        if token.is_empty() {
            return Err(DamageError::EmptyEntry {
                list: list.to_string(),
            });
        }
        let c = parse_token(token, numbering)?;
        state.push_token(c, token.to_string())?;
    }
    Ok(state)
}

impl fmt::Display for DamageState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, c) in self.applied.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{c}")?;
        }
        Ok(())
    }
}

impl FromStr for DamageState {
    type Err = DamageError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        DamageState::parse(s)
    }
}

/// Serialised as its notation (`"VC A1, HC B3"`, `""` when intact), the same
/// text that goes into the dataset's `damage` column.
impl Serialize for DamageState {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for DamageState {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        DamageState::parse(&s).map_err(serde::de::Error::custom)
    }
}

impl<'a> IntoIterator for &'a DamageState {
    type Item = &'a DamageCoordinate;
    type IntoIter = std::slice::Iter<'a, DamageCoordinate>;
    fn into_iter(self) -> Self::IntoIter {
        self.applied.iter()
    }
}

/// The HSA damage scheme as the generic method sees it.
pub fn damage_scheme() -> leap_method::DamageScheme {
    leap_method::DamageScheme {
        name: "hsa-54".to_string(),
        dim: DAMAGE_DIM,
        max_damages: MAX_DAMAGES,
        coordinate_names: DamageCoordinate::all()
            .iter()
            .map(|c| c.to_string())
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn c(s: &str) -> DamageCoordinate {
        s.parse().unwrap()
    }

    #[test]
    fn index_order_matches_the_documented_table() {
        let all = DamageCoordinate::all();
        assert_eq!(all.len(), DAMAGE_DIM);
        let names: Vec<String> = all.iter().map(|c| c.to_string()).collect();
        assert_eq!(names[0], "VC A0");
        assert_eq!(names[7], "VC A7");
        assert_eq!(names[8], "VC B0");
        assert_eq!(names[23], "VC C7");
        assert_eq!(names[24], "HC A0");
        assert_eq!(names[30], "HC A6");
        assert_eq!(names[31], "HC B0");
        assert_eq!(names[44], "HC C6");
        assert_eq!(names[45], "B A0");
        assert_eq!(names[48], "B B0");
        assert_eq!(names[53], "B C2");
        for (i, c) in all.iter().enumerate() {
            assert_eq!(c.index(), i);
        }
        assert_eq!(DamageCoordinate::from_index(DAMAGE_DIM), None);
        assert_eq!(DamageCoordinate::vertical_cuts().len(), 24);
        assert_eq!(DamageCoordinate::horizontal_cuts().len(), 21);
        assert_eq!(DamageCoordinate::burns().len(), 9);
        assert!(DamageCoordinate::burns()
            .iter()
            .all(|c| c.kind == DamageKind::Burn));
    }

    #[test]
    fn scheme_names_follow_index_order() {
        let s = damage_scheme();
        assert_eq!(s.name, "hsa-54");
        assert_eq!(s.dim, 54);
        assert_eq!(s.max_damages, 3);
        assert_eq!(s.coordinate_names.len(), 54);
        for (i, n) in s.coordinate_names.iter().enumerate() {
            assert_eq!(c(n).index(), i);
        }
    }

    #[test]
    fn flexible_spelling() {
        let want = DamageCoordinate {
            kind: DamageKind::VerticalCut,
            strut: Strut::A,
            level: 1,
        };
        for s in [
            "VC A1",
            "vc a1",
            "VC-A1",
            "vc_a1",
            "VCA1",
            "  VC   A1 ",
            "Vc A 1",
        ] {
            assert_eq!(c(s), want, "{s}");
        }
        assert_eq!(c("b c0").to_string(), "B C0");
        assert_eq!(c("hc-b3").to_string(), "HC B3");
    }

    #[test]
    fn errors_name_the_token_and_the_problem() {
        let cases: [(&str, &str); 8] = [
            ("XC A1", "unknown damage code"),
            ("VC D1", "unknown strut"),
            ("VC A", "missing or malformed level"),
            ("VC A1x", "missing or malformed level"),
            (
                "VC A8",
                "vertical cut height 8 is out of range, vertical cut heights are 0-7",
            ),
            (
                "HC B7",
                "horizontal cut height 7 is out of range, horizontal cut heights are 0-6",
            ),
            ("B C5", "burn zone 5 is out of range, burn zones are 0-2"),
            ("", "unknown damage code"),
        ];
        for (tok, msg) in cases {
            let e = tok.parse::<DamageCoordinate>().unwrap_err().to_string();
            assert!(e.contains(msg), "{tok}: {e}");
            assert!(e.contains(&format!("`{}`", tok.trim())), "{tok}: {e}");
        }
    }

    #[test]
    fn list_errors() {
        let e = DamageState::parse("VC A1, VC-A1").unwrap_err();
        assert!(matches!(&e, DamageError::Duplicate { token, .. } if token == "VC-A1"));
        assert!(e.to_string().contains("duplicate"));
        let e = DamageState::parse("VC A1, VC A2, VC A3, VC A4").unwrap_err();
        assert!(matches!(&e, DamageError::TooMany { token } if token == "VC A4"));
        assert!(e.to_string().contains("at most 3"));
        let e = DamageState::parse("VC A1,, HC B3").unwrap_err();
        assert!(matches!(e, DamageError::EmptyEntry { .. }));
        let e = DamageState::parse("VC A1, HC Q3").unwrap_err();
        assert!(e.to_string().contains("`HC Q3`"));
        // A duplicate is reported before "too many".
        assert!(matches!(
            DamageState::parse("VC A1, VC A2, VC A3, VC A1"),
            Err(DamageError::Duplicate { .. })
        ));
    }

    #[test]
    fn intact_spellings() {
        for s in ["", "  ", "intact", "NONE", "Intact"] {
            let st = DamageState::parse(s).unwrap();
            assert!(st.is_intact());
            assert_eq!(st.to_string(), "");
            assert_eq!(st.to_vector(), vec![false; DAMAGE_DIM]);
        }
    }

    #[test]
    fn state_keeps_application_order() {
        let s = DamageState::parse("HC B3, VC A1").unwrap();
        assert_eq!(s.to_string(), "HC B3, VC A1");
        assert_eq!(s.coordinates()[0], c("HC B3"));
        let t = DamageState::parse("VC A1, HC B3").unwrap();
        assert_ne!(s, t);
        assert!(s.same_damages(&t));
        assert_eq!(s.to_vector(), t.to_vector());
        let v = s.to_vector();
        assert_eq!(v.iter().filter(|&&b| b).count(), 2);
        assert!(v[1] && v[31 + 3]);
        let back = DamageState::from_vector(&v).unwrap();
        assert_eq!(back.to_string(), "VC A1, HC B3");
        assert!(matches!(
            DamageState::from_vector(&[true; 5]),
            Err(DamageError::VectorLength { len: 5 })
        ));
        let mut four = vec![false; DAMAGE_DIM];
        four[..4].iter_mut().for_each(|b| *b = true);
        assert!(matches!(
            DamageState::from_vector(&four),
            Err(DamageError::TooMany { .. })
        ));
    }

    #[test]
    fn without_removes_repaired_links() {
        let s = DamageState::parse("VC B7, VC C3, VC A3").unwrap();
        let r = s.without(&[c("VC C3"), c("HC A0")]);
        assert_eq!(r.to_string(), "VC B7, VC A3");
        assert!(!r.to_vector()[c("VC C3").index()]);
        assert!(s.without(s.coordinates()).is_intact());
    }

    #[test]
    fn catalogue_burn_numbering() {
        assert_eq!(
            DamageCoordinate::parse_catalogue("B A3").unwrap(),
            c("B A2")
        );
        assert_eq!(
            DamageCoordinate::parse_catalogue("B B1").unwrap(),
            c("B B0")
        );
        assert_eq!(
            DamageCoordinate::parse_catalogue("B C0").unwrap(),
            c("B C0")
        );
        // Cuts are unchanged by the catalogue numbering.
        assert_eq!(
            DamageCoordinate::parse_catalogue("VC A7").unwrap(),
            c("VC A7")
        );
        let e = DamageCoordinate::parse_catalogue("B A4")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`B A4`") && e.contains("1-3"), "{e}");
        let e = "B A3".parse::<DamageCoordinate>().unwrap_err().to_string();
        assert!(e.contains("0-2") && e.contains("catalogue"), "{e}");
        // Printed 0 and 1 are the same zone, so together they are a duplicate.
        assert!(matches!(
            DamageState::parse_catalogue("B C0, B C1"),
            Err(DamageError::Duplicate { .. })
        ));
        assert_eq!(
            DamageState::parse_catalogue("B C0, VC B3, VC A7")
                .unwrap()
                .to_string(),
            "B C0, VC B3, VC A7"
        );
    }

    #[test]
    fn serde_uses_the_notation() {
        let s = DamageState::parse("VC A1, B C2").unwrap();
        let j = serde_json::to_string(&s).unwrap();
        assert_eq!(j, "\"VC A1, B C2\"");
        assert_eq!(serde_json::from_str::<DamageState>(&j).unwrap(), s);
        assert!(serde_json::from_str::<DamageState>("\"VC A9\"").is_err());
        let j = serde_json::to_string(&c("HC C6")).unwrap();
        assert_eq!(j, "\"HC C6\"");
        assert_eq!(
            serde_json::from_str::<DamageCoordinate>(&j).unwrap(),
            c("HC C6")
        );
    }

    #[test]
    fn checked_constructor() {
        assert!(DamageCoordinate::new(DamageKind::HorizontalCut, Strut::C, 6).is_ok());
        let e = DamageCoordinate::new(DamageKind::HorizontalCut, Strut::C, 7).unwrap_err();
        assert!(e.to_string().contains("`HC C7`"));
    }

    fn any_state() -> impl Strategy<Value = DamageState> {
        proptest::sample::subsequence((0..DAMAGE_DIM).collect::<Vec<_>>(), 0..=MAX_DAMAGES)
            .prop_flat_map(|idx| Just(idx).prop_shuffle())
            .prop_map(|idx| {
                DamageState::from_coordinates(
                    idx.into_iter()
                        .map(|i| DamageCoordinate::from_index(i).unwrap()),
                )
                .unwrap()
            })
    }

    proptest! {
        #[test]
        fn index_bijection(i in 0usize..DAMAGE_DIM) {
            let c = DamageCoordinate::from_index(i).unwrap();
            prop_assert_eq!(c.index(), i);
            prop_assert!(c.level < c.kind.levels());
            prop_assert_eq!(c.to_string().parse::<DamageCoordinate>().unwrap(), c);
        }

        #[test]
        fn display_parse_round_trip(s in any_state()) {
            let text = s.to_string();
            let back = DamageState::parse(&text).unwrap();
            prop_assert_eq!(&back, &s);
            prop_assert_eq!(back.to_string(), text.clone());
            // Lower case and dashes parse to the same state.
            let sloppy = text.to_lowercase().replace(' ', "-").replace(",-", " , ");
            prop_assert_eq!(DamageState::parse(&sloppy).unwrap(), s.clone());
            let v = s.to_vector();
            prop_assert_eq!(v.iter().filter(|&&b| b).count(), s.len());
            prop_assert!(DamageState::from_vector(&v).unwrap().same_damages(&s));
        }

        #[test]
        fn arbitrary_text_never_panics(text in ".{0,24}") {
            let _ = DamageState::parse(&text);
            let _ = DamageState::parse_catalogue(&text);
        }

        #[test]
        fn out_of_range_levels_are_errors(k in 0usize..3, s in 0usize..3, extra in 0u8..50) {
            let kind = DamageKind::ALL[k];
            let level = kind.levels() as u32 + extra as u32;
            let tok = format!("{} {}{}", kind.code(), Strut::ALL[s].letter(), level);
            let e = tok.parse::<DamageCoordinate>().unwrap_err();
            let is_out_of_range = matches!(e, DamageError::OutOfRange { .. });
            prop_assert!(is_out_of_range);
            prop_assert!(e.to_string().contains(&tok));
        }
    }
}
