//! Geometry and members of the HSA lattice at one twist on its auxetic path,
//! with a specimen's manufacturing deviations and the damages applied.
//!
//! # Geometry
//! Three reinforced struts A, B, C start 120 deg apart on the base (A on +x) and
//! wind as helices of one full turn on the mid-wall cylinder (radius 5.625 mm,
//! halfway between the 10 mm and 12.5 mm diameters). Each strut has 9 node
//! levels (0 = base, 8 = top) and 8 straight links between them (`VC X0..X7`,
//! link k joins levels k and k+1). At the 7 interior levels a horizontal link
//! `HC Xh` (level h+1) joins strut X to the next strut (A->B, B->C, C->A) along
//! the cylinder: two straight elements through a node at the middle of the
//! 120 deg arc, each attached to its strut through a living hinge (a short,
//! narrow segment) where the lattice of a printed HSA flexes.
//!
//! # Auxetic path
//! Twisting the top in the handed direction unwinds the helices. With links of
//! fixed length (they are far stiffer axially than in bending) the helix pitch
//! must grow: link k spans an angle a/8 around the axis, and its height is
//! `sqrt(c^2 - (2 r sin(a/16))^2)` for link length c. One turn (a = 2 pi) and
//! 68 mm give about 0.05 mm/deg at first and 6.2 mm over 180 deg, the
//! twist-extension coupling of HSAs (wrist: 7.2 mm over 180 deg). The model
//! rebuilds this geometry, stress-free, at each twist of a grid.
//!
//! # Damage -> members
//! A cut removes exactly the members of its link (one element for `VC`, two
//! elements and their hinges for `HC`). A burn of zone z on strut X fuses that
//! third of the strut: vertical links 0-2, 3-4 or 5-7 and the hinges of the
//! horizontal links meeting X at levels 1-2, 3-5 or 6-7. Fused hinges stop
//! hinging (they take the full link width), and all melted members lose
//! modulus (factor [`BURN_MELT_MODULUS`]). A glued repair restores the members
//! of a cut link with a per-specimen random stiffness factor.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::calibration;
use crate::damage::{DamageCoordinate, DamageKind, Strut};
use crate::spec::{HsaSpec, Specimen};

/// Mid-wall radius of the cylinder on which the nodes lie [m].
pub const MID_RADIUS_M: f64 = 5.625e-3;
/// Rest length of the HSA at zero twist (wrist table) [m].
pub const REST_LENGTH_M: f64 = 68.0e-3;
/// How far each strut winds around the axis over the full length at rest [rad].
pub const HELIX_TURN_RAD: f64 = 2.0 * std::f64::consts::PI;
/// Node levels per strut (base and top included).
pub const NODE_LEVELS: usize = 9;
/// Reinforced strut link section: radial depth (14.5 mm - 10 mm)/2, in-surface width.
pub const VERTICAL_DEPTH_M: f64 = 2.25e-3;
pub const VERTICAL_WIDTH_M: f64 = 1.6e-3;
/// Horizontal link section: radial depth (12.5 mm - 10 mm)/2, in-surface width.
pub const HORIZONTAL_DEPTH_M: f64 = 1.25e-3;
pub const HORIZONTAL_WIDTH_M: f64 = 1.2e-3;
/// Living hinge between a horizontal link and its strut: narrower, short.
pub const HINGE_WIDTH_M: f64 = 0.6e-3;
pub const HINGE_LENGTH_M: f64 = 0.6e-3;
/// Poisson's ratio of polypropylene.
pub const POISSON: f64 = 0.42;
/// Modulus factor of material melted by a burn (PP re-solidified without the
/// print's orientation, with voids): an assumption, not measured.
pub const BURN_MELT_MODULUS: f64 = 0.6;

/// Manufacturing deviations of one printed specimen (all 1.0 / 0.0 for `Ideal`).
#[derive(Clone, Debug)]
pub struct Deviations {
    pub modulus: f64,
    /// In-surface width factor of each of the 45 links (damage-index order).
    pub link_width: [f64; 45],
    /// Width factor of the two hinges of each horizontal link (21 x 2).
    pub hinge_width: [[f64; 2]; 21],
    /// Width factor of the 24 unreinforced wall links.
    pub wall_width: [f64; 24],
    /// Angular offset of each strut on the base [rad].
    pub strut_phase: [f64; 3],
    pub radius: f64,
    pub length: f64,
    pub seed: u64,
}

/// Relative standard deviations of the specimen deviations (a few per cent,
/// as FDM prints of one plate differ). Their proportions are assumed; their
/// common scale [`crate::calibration::SPREAD_SCALE`] is fitted so that the
/// spread of the intact spring constant over specimens matches the paper's
/// five HSAs (0.33-0.36 N/mm, sd 3.6% of the mean).
pub const SD_MODULUS: f64 = 0.025;
pub const SD_LINK_WIDTH: f64 = 0.03;
pub const SD_HINGE_WIDTH: f64 = 0.05;
pub const SD_STRUT_PHASE_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;
pub const SD_RADIUS: f64 = 0.01;
pub const SD_LENGTH: f64 = 0.005;

const IDEAL_GLUE_SEED: u64 = 0x1DEA_1C1E;

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    z.clamp(-3.0, 3.0)
}

impl Deviations {
    pub fn of(specimen: Specimen) -> Deviations {
        Deviations::with_spread(specimen, calibration::SPREAD_SCALE)
    }

    /// Deviations drawn with every standard deviation times `scale` (the
    /// calibration's knob; `of` uses the fitted scale).
    pub fn with_spread(specimen: Specimen, scale: f64) -> Deviations {
        let sd = |v: f64| v * scale;
        match specimen {
            Specimen::Ideal => Deviations {
                modulus: 1.0,
                link_width: [1.0; 45],
                hinge_width: [[1.0; 2]; 21],
                wall_width: [1.0; 24],
                strut_phase: [0.0; 3],
                radius: 1.0,
                length: 1.0,
                seed: IDEAL_GLUE_SEED,
            },
            Specimen::Seeded(seed) => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0005_EED0_F4A5_u64);
                let modulus = 1.0 + sd(SD_MODULUS) * normal(&mut rng);
                let mut link_width = [1.0; 45];
                for w in link_width.iter_mut() {
                    *w = 1.0 + sd(SD_LINK_WIDTH) * normal(&mut rng);
                }
                let mut hinge_width = [[1.0; 2]; 21];
                for h in hinge_width.iter_mut() {
                    for w in h.iter_mut() {
                        *w = 1.0 + sd(SD_HINGE_WIDTH) * normal(&mut rng);
                    }
                }
                let mut wall_width = [1.0; 24];
                for w in wall_width.iter_mut() {
                    *w = 1.0 + sd(SD_LINK_WIDTH) * normal(&mut rng);
                }
                let mut strut_phase = [0.0; 3];
                for p in strut_phase.iter_mut() {
                    *p = sd(SD_STRUT_PHASE_RAD) * normal(&mut rng);
                }
                let radius = 1.0 + sd(SD_RADIUS) * normal(&mut rng);
                let length = 1.0 + sd(SD_LENGTH) * normal(&mut rng);
                Deviations {
                    modulus,
                    link_width,
                    hinge_width,
                    wall_width,
                    strut_phase,
                    radius,
                    length,
                    seed,
                }
            }
        }
    }
}

/// Stiffness factor of the glue joint that restores `coordinate` on the
/// specimen of `seed`: log-normal, its own stream per (specimen, coordinate).
pub fn glue_factor_for(seed: u64, coordinate: DamageCoordinate, log_mean: f64, log_sd: f64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (0x61_0E00 + coordinate.index() as u64),
    );
    let z = normal(&mut rng);
    (log_mean + log_sd * z).exp()
}

/// How far the glue of a repair spreads beyond the re-joined link, in lattice
/// levels on each side (a blob bonds the hinges and fills the wall cells it
/// reaches): the amount of glue a hand applies varies from repair to repair.
#[derive(Clone, Copy, Debug)]
pub enum GlueExtent {
    /// Every repair spreads this many levels (calibration tables).
    Fixed(usize),
    /// 0, 1 or 2 levels with probabilities `1 - p`, `p (1 - p)`, `p^2`.
    Geometric(f64),
}

/// Largest spread of a glue blob [levels each side].
pub const MAX_GLUE_EXTENT: usize = 2;

/// Probability of each extent 0..=MAX_GLUE_EXTENT under `Geometric(p)`.
pub fn glue_extent_weights(p: f64) -> [f64; MAX_GLUE_EXTENT + 1] {
    [1.0 - p, p * (1.0 - p), p * p]
}

/// The spread of the glue of the repair of `coordinate` on the specimen of
/// `seed`: its own stream per (specimen, coordinate).
pub fn glue_extent_for(seed: u64, coordinate: DamageCoordinate, extent: GlueExtent) -> usize {
    match extent {
        GlueExtent::Fixed(e) => e.min(MAX_GLUE_EXTENT),
        GlueExtent::Geometric(p) => {
            let mut rng = ChaCha8Rng::seed_from_u64(
                seed.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ (0x6E_7E00 + coordinate.index() as u64),
            );
            let u: f64 = rng.random_range(0.0..1.0);
            let w = glue_extent_weights(p);
            if u < w[0] {
                0
            } else if u < w[0] + w[1] {
                1
            } else {
                2
            }
        }
    }
}

/// How glue joints are drawn.
#[derive(Clone, Copy, Debug)]
pub enum Glue {
    /// Every glued link gets this stiffness factor (calibration).
    Fixed(f64),
    LogNormal {
        log_mean: f64,
        log_sd: f64,
    },
}

/// Material constants of a build (the calibrated ones by default).
#[derive(Clone, Copy, Debug)]
pub struct Params {
    pub modulus_pa: f64,
    pub wall_ratio: f64,
    pub glue: Glue,
    pub glue_extent: GlueExtent,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            modulus_pa: calibration::MODULUS_PA,
            wall_ratio: calibration::WALL_RATIO,
            glue: Glue::LogNormal {
                log_mean: calibration::GLUE_LOG_MEAN,
                log_sd: calibration::GLUE_LOG_SD,
            },
            glue_extent: GlueExtent::Geometric(calibration::GLUE_EXTENT_P),
        }
    }
}

/// Which damageable link a member belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    Vertical {
        strut: usize,
        k: usize,
    },
    Horizontal {
        strut: usize,
        h: usize,
    },
    /// Unreinforced wall strut between `strut` and the next one (not damageable).
    Wall {
        strut: usize,
        k: usize,
    },
}

impl Link {
    /// Index of the link in damage-vector order (VC 0..24, HC 24..45).
    pub fn index(self) -> usize {
        match self {
            Link::Vertical { strut, k } => strut * 8 + k,
            Link::Horizontal { strut, h } => 24 + strut * 7 + h,
            Link::Wall { strut, k } => 45 + strut * 8 + k,
        }
    }
}

/// Rectangular section: `depth` along the radius, `width` in the cylinder
/// surface perpendicular to the member axis.
#[derive(Clone, Copy, Debug)]
pub struct Section {
    pub depth: f64,
    pub width: f64,
    /// Young's modulus [Pa].
    pub modulus: f64,
}

#[derive(Clone, Copy, Debug)]
pub struct Hinge {
    pub section: Section,
    pub length: f64,
}

/// One beam element of the lattice.
#[derive(Clone, Copy, Debug)]
pub struct Member {
    pub a: usize,
    pub b: usize,
    pub section: Section,
    /// Hinge at node `a` (true) or `b` (false), if any.
    pub hinge: Option<(bool, Hinge)>,
    pub link: Link,
}

/// How a node's 6 DOF enter the condensed problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeRole {
    /// Tied to the fixed base cap.
    Base,
    /// Tied rigidly to the top cap's master node.
    Top,
    Interior,
}

/// The lattice at one twist: nodes, members, the top master point.
#[derive(Clone, Debug)]
pub struct Lattice {
    pub nodes: Vec<Vector3<f64>>,
    pub roles: Vec<NodeRole>,
    pub members: Vec<Member>,
    pub top_master: Vector3<f64>,
}

/// Node index of strut `s` at level `k`, ordered by level (keeps the band narrow):
/// each level holds the 3 reinforced-strut nodes, then the 3 nodes midway
/// between struts (ring middles at interior levels, unreinforced-strut ends at
/// base and top).
fn strut_node(s: usize, k: usize) -> usize {
    6 * k + s
}

/// The node midway between strut `s` and the next strut at level `k`.
fn mid_node(s: usize, k: usize) -> usize {
    6 * k + 3 + s
}

const N_NODES: usize = 6 * NODE_LEVELS;

/// Height of one link at handed twist `twist_h` (twist in the extending
/// direction) for link length `chord` on radius `r`: fixed-length links on the
/// unwinding helix.
pub fn link_height(chord: f64, r: f64, twist_h: f64) -> f64 {
    let wind = HELIX_TURN_RAD - twist_h;
    let s = 2.0 * r * (wind / 16.0).sin();
    (chord * chord - s * s).max(1e-12).sqrt()
}

/// Nominal link length from the rest length and radius.
pub fn link_chord(length: f64, r: f64) -> f64 {
    let s = 2.0 * r * (HELIX_TURN_RAD / 16.0).sin();
    ((length / 8.0).powi(2) + s * s).sqrt()
}

/// The melt zone a strut-node level or link belongs to.
fn zone_of_vertical_link(k: usize) -> usize {
    match k {
        0..=2 => 0,
        3..=4 => 1,
        _ => 2,
    }
}
fn zone_of_level(level: usize) -> usize {
    match level {
        0..=2 => 0,
        3..=5 => 1,
        _ => 2,
    }
}

/// Mechanical state of each of the 45 links after damages and repairs.
#[derive(Clone, Copy, Debug, PartialEq)]
enum LinkState {
    Intact,
    Cut,
    Glued(f64),
}

/// Build the lattice of `spec` at handed twist `twist_h` [rad] with modulus `e_pa`
/// and modulus factor `rho` of the unreinforced wall struts relative to the reinforced ones.
pub fn build_lattice(spec: &HsaSpec, dev: &Deviations, twist_h: f64, params: &Params) -> Lattice {
    let (e_pa, rho) = (params.modulus_pa, params.wall_ratio);
    let hand = spec.handedness.sign();
    let r = MID_RADIUS_M * dev.radius;
    let length0 = REST_LENGTH_M * dev.length;
    let chord = link_chord(length0, r);
    let dz = link_height(chord, r, twist_h);
    let wind = HELIX_TURN_RAD - twist_h;

    let mut nodes = vec![Vector3::zeros(); N_NODES];
    let mut roles = vec![NodeRole::Interior; N_NODES];
    let strut_angle = |s: usize, k: usize| -> f64 {
        let base = s as f64 * 2.0 * std::f64::consts::PI / 3.0 + dev.strut_phase[s];
        base - hand * wind * k as f64 / 8.0
    };
    for s in 0..3 {
        for k in 0..NODE_LEVELS {
            let phi = strut_angle(s, k);
            let n = strut_node(s, k);
            nodes[n] = Vector3::new(r * phi.cos(), r * phi.sin(), dz * k as f64);
            roles[n] = if k == 0 {
                NodeRole::Base
            } else if k == NODE_LEVELS - 1 {
                NodeRole::Top
            } else {
                NodeRole::Interior
            };
        }
    }
    for k in 0..NODE_LEVELS {
        for s in 0..3 {
            let a0 = strut_angle(s, k);
            let mut a1 = strut_angle((s + 1) % 3, k);
            while a1 < a0 {
                a1 += 2.0 * std::f64::consts::PI;
            }
            let mid = 0.5 * (a0 + a1);
            let n = mid_node(s, k);
            nodes[n] = Vector3::new(r * mid.cos(), r * mid.sin(), dz * k as f64);
            roles[n] = if k == 0 {
                NodeRole::Base
            } else if k == NODE_LEVELS - 1 {
                NodeRole::Top
            } else {
                NodeRole::Interior
            };
        }
    }

    // Link states from damages and repairs.
    let mut state = [LinkState::Intact; 45];
    let mut burned_vertical = [false; 24];
    let mut burned_hinge = [[false; 2]; 21]; // [hinge at strut s, hinge at strut s+1]
    let mut glued_hinge = [[false; 2]; 21];
    // stiffness factor of glue in the wall cells next to a repaired link (1 = none)
    let mut wall_glue = [1.0f64; 24];
    let glue_of = |c: &DamageCoordinate| match params.glue {
        Glue::Fixed(f) => f,
        Glue::LogNormal { log_mean, log_sd } => glue_factor_for(dev.seed, *c, log_mean, log_sd),
    };
    for c in spec.damage.iter() {
        match c.kind {
            DamageKind::VerticalCut | DamageKind::HorizontalCut => {
                let idx = c.index();
                if spec.repairs.contains(c) {
                    // The glue blob also bonds the joints at the ends of the
                    // link: their hinges stop hinging.
                    let s = c.strut.index();
                    let lv = c.level as usize;
                    let f = glue_of(c);
                    // ... as far as the blob spreads (extent levels each side)
                    let e = glue_extent_for(dev.seed, *c, params.glue_extent);
                    match c.kind {
                        DamageKind::VerticalCut => {
                            // ... and it fills the cells beside the link
                            for k in lv.saturating_sub(e)..=(lv + e).min(7) {
                                for w in [s * 8 + k, ((s + 2) % 3) * 8 + k] {
                                    wall_glue[w] = wall_glue[w].max(f);
                                }
                            }
                            for level in lv.saturating_sub(e)..=lv + 1 + e {
                                if (1..=7).contains(&level) {
                                    glued_hinge[s * 7 + level - 1][0] = true;
                                    glued_hinge[((s + 2) % 3) * 7 + level - 1][1] = true;
                                }
                            }
                        }
                        _ => {
                            for h in lv.saturating_sub(e)..=(lv + e).min(6) {
                                glued_hinge[s * 7 + h] = [true, true];
                            }
                            for k in lv.saturating_sub(e)..=(lv + 1 + e).min(7) {
                                wall_glue[s * 8 + k] = wall_glue[s * 8 + k].max(f);
                            }
                        }
                    }
                }
                state[idx] = if spec.repairs.contains(c) {
                    LinkState::Glued(glue_of(c))
                } else {
                    LinkState::Cut
                };
            }
            DamageKind::Burn => {
                let s = c.strut.index();
                let z = c.level as usize;
                for k in 0..8 {
                    if zone_of_vertical_link(k) == z {
                        burned_vertical[s * 8 + k] = true;
                    }
                }
                for h in 0..7 {
                    if zone_of_level(h + 1) == z {
                        burned_hinge[s * 7 + h][0] = true; // HC s h starts at s
                        let prev = (s + 2) % 3;
                        burned_hinge[prev * 7 + h][1] = true; // HC prev h ends at s
                    }
                }
            }
        }
    }

    let e = e_pa * dev.modulus;
    let mut members = Vec::with_capacity(24 + 42);
    for s in 0..3 {
        for k in 0..8 {
            let link = Link::Vertical { strut: s, k };
            let idx = link.index();
            let factor = match state[idx] {
                LinkState::Cut => continue,
                LinkState::Intact => 1.0,
                LinkState::Glued(f) => f,
            };
            let melt = if burned_vertical[idx] {
                BURN_MELT_MODULUS
            } else {
                1.0
            };
            members.push(Member {
                a: strut_node(s, k),
                b: strut_node(s, k + 1),
                section: Section {
                    depth: VERTICAL_DEPTH_M,
                    width: VERTICAL_WIDTH_M * dev.link_width[idx],
                    modulus: e * factor * melt,
                },
                hinge: None,
                link,
            });
        }
    }
    for s in 0..3 {
        for h in 0..7 {
            let link = Link::Horizontal { strut: s, h };
            let idx = link.index();
            let factor = match state[idx] {
                LinkState::Cut => continue,
                LinkState::Intact => 1.0,
                LinkState::Glued(f) => f,
            };
            let k = h + 1;
            let hi = s * 7 + h;
            let ends = [strut_node(s, k), strut_node((s + 1) % 3, k)];
            for (end, &strut_end) in ends.iter().enumerate() {
                let burned = burned_hinge[hi][end];
                let melt = if burned { BURN_MELT_MODULUS } else { 1.0 };
                let modulus = e * factor * melt;
                let width = HORIZONTAL_WIDTH_M * dev.link_width[idx];
                let hinge_width = if burned || glued_hinge[hi][end] {
                    width
                } else {
                    HINGE_WIDTH_M * dev.hinge_width[hi][end]
                };
                let hinge = Hinge {
                    section: Section {
                        depth: HORIZONTAL_DEPTH_M,
                        width: hinge_width,
                        modulus,
                    },
                    length: HINGE_LENGTH_M,
                };
                members.push(Member {
                    a: strut_end,
                    b: mid_node(s, k),
                    section: Section {
                        depth: HORIZONTAL_DEPTH_M,
                        width,
                        modulus,
                    },
                    hinge: Some((true, hinge)),
                    link,
                });
            }
        }
    }
    // Unreinforced struts: the wall between two reinforced struts, a helix
    // through the ring middles; not damageable, modulus factor `rho` (fitted).
    for s in 0..3 {
        for k in 0..8 {
            members.push(Member {
                a: mid_node(s, k),
                b: mid_node(s, k + 1),
                section: Section {
                    depth: HORIZONTAL_DEPTH_M,
                    width: VERTICAL_WIDTH_M * dev.wall_width[s * 8 + k],
                    modulus: e * rho * wall_glue[s * 8 + k],
                },
                hinge: None,
                link: Link::Wall { strut: s, k },
            });
        }
    }
    Lattice {
        nodes,
        roles,
        members,
        top_master: Vector3::new(0.0, 0.0, dz * 8.0),
    }
}

pub fn strut_index(s: Strut) -> usize {
    match s {
        Strut::A => 0,
        Strut::B => 1,
        Strut::C => 2,
    }
}
