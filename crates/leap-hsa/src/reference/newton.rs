//! Equilibrium of the corotational structure: assembly of the residual and
//! tangent, Newton iterations, and displacement (and load) stepping from the
//! current state to a prescribed top pose with step cutting.
//!
//! A step moves the top nodes to the next pose on the straight path (position
//! linear, rotation along the shortest arc) and lets Newton find the
//! interior; the first iteration of each step is then the tangent predictor.
//! A step whose Newton does not converge (too many iterations, a singular
//! tangent, an increment turning a node by more than [`MAX_SPIN_RAD`]) is
//! undone and halved; below [`MIN_STEP`] of the path it is an error, never a
//! wrench. Steps that converge quickly grow again, so a warm start along a
//! trajectory usually takes one step per pose.
//!
//! Newton finds any equilibrium, stable or not. A lattice as symmetric as an
//! intact HSA stays on its straight (fundamental) path when compressed past
//! its buckling load unless something breaks the symmetry, and answers with
//! a compressive force several times the buckling load, which no real HSA
//! carries. So every converged step is checked for stability (the free
//! tangent's negative pivots, with the top prescribed) and an unstable one is
//! moved to a stable branch: nudged along its weakest mode, both ways, with
//! growing amplitude, and re-solved ([`stabilise`]). An equilibrium that
//! cannot be made stable is an error, never a wrench.

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

use super::corotational::{exp_spin, EndState};
use super::profile::ProfileMatrix;
use super::structure::{NodeKind, State, Structure};
use crate::frame;

/// Largest rotation a Newton increment may give a node [rad].
pub const MAX_SPIN_RAD: f64 = 0.5;
/// A Newton whose residual grows past this multiple of its first one has
/// diverged: the step is cut at once instead of iterating on.
pub const DIVERGENCE_FACTOR: f64 = 1e3;
/// Smallest step, as a fraction of the path to the target.
pub const MIN_STEP: f64 = 1.0 / 8192.0;
/// Nudges along the weakest mode tried when leaving an unstable equilibrium:
/// the mode scaled so that its largest node translation is this fraction of
/// the structure's height (or its largest node rotation this many radians).
pub const NUDGE_AMPLITUDES: [f64; 5] = [0.002, 0.006, 0.02, 0.06, 0.15];
/// Rounds of nudging (each removes at least one unstable mode).
pub const MAX_STABILISE_ROUNDS: usize = 6;

/// Tolerances and limits of the solve.
#[derive(Clone, Copy, Debug)]
pub struct NewtonOptions {
    /// Residual force [N] (moments count divided by `moment_length_m`).
    pub tol_n: f64,
    pub moment_length_m: f64,
    pub max_iterations: usize,
    /// First step as a fraction of the path (1: try the whole way at once).
    pub first_step: f64,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tol_n: 1e-7,
            moment_length_m: 1e-3,
            max_iterations: 16,
            first_step: 1.0,
        }
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveStats {
    pub steps: usize,
    pub cuts: usize,
    pub iterations: usize,
    /// Negative pivots of the tangent at the final equilibrium (0: stable;
    /// a solve that ends unstable is an error, so this is 0 after `Ok`).
    pub negative_pivots: usize,
    /// Times an unstable equilibrium was left for a stable branch.
    pub branch_switches: usize,
}

/// Why a solve failed.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveFailure {
    /// How far along the path the last converged step got.
    pub reached: f64,
    pub residual_n: f64,
    pub reason: String,
}

/// Residual (internal minus external force on the free DOF), the wrench on
/// the base (about the base origin, lattice frame) and optionally the tangent.
pub struct Assembly {
    pub residual: Vec<f64>,
    pub base_wrench: Vector6<f64>,
    pub tangent: Option<ProfileMatrix>,
}

/// Where a node's 6 DOF go: free rows, or the top master through the rigid
/// link (only when the master is a DOF), or nowhere.
enum Map {
    Rows(usize),
    Master(usize, Box<Matrix6<f64>>),
    None,
}

fn node_map(st: &Structure, s: &State, i: usize, with_master: bool) -> Map {
    match st.kind[i] {
        NodeKind::Free(r) => Map::Rows(r),
        NodeKind::Top if with_master => Map::Master(
            st.n_free,
            Box::new(frame::rigid_link(&(s.x[i] - s.top.translation.vector))),
        ),
        _ => Map::None,
    }
}

/// Assemble at state `s`. With `with_master` the top master's 6 DOF follow
/// the free DOF (linearised rigid link: for the condensed stiffness and the
/// buckling problem at rest).
pub fn assemble(st: &Structure, s: &State, tangent: bool, with_master: bool) -> Assembly {
    let kind = if tangent {
        TangentKind::Full
    } else {
        TangentKind::None
    };
    assemble_with(st, s, kind, with_master)
}

/// Which tangent an assembly builds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TangentKind {
    None,
    /// Material and stress parts: the consistent tangent.
    Full,
    /// The material part and the axial force's string stiffness, without
    /// the rest of the stress part
    /// ([`super::corotational::CoElement::force_and_material_tangent`]).
    Material,
}

/// [`assemble`] with a choice of tangent.
pub fn assemble_with(st: &Structure, s: &State, kind: TangentKind, with_master: bool) -> Assembly {
    let tangent = kind != TangentKind::None;
    let n = st.n_free + if with_master { 6 } else { 0 };
    let mut residual = vec![0.0; n];
    let mut k = tangent.then(|| {
        ProfileMatrix::new(if with_master {
            st.profile_with_master.clone()
        } else {
            st.profile.clone()
        })
    });
    let mut base_wrench = Vector6::zeros();
    for el in &st.elements {
        let es = EndState {
            xa: s.x[el.a],
            xb: s.x[el.b],
            ra: s.r[el.a],
            rb: s.r[el.b],
        };
        let (fg, kt) = match kind {
            TangentKind::Material => {
                let (f, k) = el.force_and_material_tangent(&es);
                (f, Some(k))
            }
            _ => el.force_and_tangent(&es, tangent),
        };
        let maps = [
            node_map(st, s, el.a, with_master),
            node_map(st, s, el.b, with_master),
        ];
        for (bi, node) in [el.a, el.b].into_iter().enumerate() {
            let f6 = fg.fixed_rows::<6>(6 * bi).into_owned();
            if st.kind[node] == NodeKind::Base {
                // the element needs f6 from the support: it loads the base with -f6
                let f = Vector3::new(f6[0], f6[1], f6[2]);
                let t = Vector3::new(f6[3], f6[4], f6[5]) + s.x[node].cross(&f);
                for c in 0..3 {
                    base_wrench[c] -= f[c];
                    base_wrench[3 + c] -= t[c];
                }
            }
            match &maps[bi] {
                Map::Rows(r) => {
                    for c in 0..6 {
                        residual[r + c] += f6[c];
                    }
                }
                Map::Master(r, t) => {
                    let g = t.transpose() * f6;
                    for c in 0..6 {
                        residual[r + c] += g[c];
                    }
                }
                Map::None => {}
            }
        }
        if let (Some(k), Some(kt)) = (k.as_mut(), kt) {
            for bi in 0..2 {
                for bj in 0..2 {
                    let (ri, ti) = match &maps[bi] {
                        Map::Rows(r) => (*r, None),
                        Map::Master(r, t) => (*r, Some(&**t)),
                        Map::None => continue,
                    };
                    let (rj, tj) = match &maps[bj] {
                        Map::Rows(r) => (*r, None),
                        Map::Master(r, t) => (*r, Some(&**t)),
                        Map::None => continue,
                    };
                    let mut blk: Matrix6<f64> = kt.fixed_view::<6, 6>(6 * bi, 6 * bj).into_owned();
                    if let Some(t) = ti {
                        blk = t.transpose() * blk;
                    }
                    if let Some(t) = tj {
                        blk *= t;
                    }
                    for r in 0..6 {
                        for c in 0..6 {
                            // the profile holds the lower triangle; (i, j) and
                            // (j, i) are one entry, so each block gives its lower part
                            if ri + r >= rj + c {
                                k.add(ri + r, rj + c, blk[(r, c)]);
                            }
                        }
                    }
                }
            }
        }
    }
    for (node, load) in &st.loads {
        if let NodeKind::Free(r) = st.kind[*node] {
            for c in 0..6 {
                residual[r + c] -= s.load_factor * load[c];
            }
        }
    }
    Assembly {
        residual,
        base_wrench,
        tangent: k,
    }
}

fn residual_norm(st: &Structure, r: &[f64], opts: &NewtonOptions) -> f64 {
    let _ = st;
    r.iter()
        .enumerate()
        .map(|(i, v)| {
            if i % 6 < 3 {
                v.abs()
            } else {
                v.abs() / opts.moment_length_m
            }
        })
        .fold(0.0, f64::max)
}

/// The free tangent of `kind` at `s`, factorised; its negative pivots go
/// into `stats`. A singular one is an error carrying the residual `rn`.
fn factored_tangent(
    st: &Structure,
    s: &State,
    kind: TangentKind,
    rn: f64,
    stats: &mut SolveStats,
) -> Result<ProfileMatrix, (f64, String)> {
    let mut k = assemble_with(st, s, kind, false)
        .tangent
        .expect("asked for");
    let neg = k.factor().map_err(|z| {
        (
            rn,
            format!("singular tangent (pivot {} = {:e})", z.row, z.value),
        )
    })?;
    stats.negative_pivots = neg;
    Ok(k)
}

/// Newton iterations at fixed boundary; the number of iterations on success.
pub(crate) fn newton(
    st: &Structure,
    s: &mut State,
    opts: &NewtonOptions,
    stats: &mut SolveStats,
) -> Result<usize, (f64, String)> {
    let mut last = f64::INFINITY;
    let mut first = f64::INFINITY;
    for it in 0..=opts.max_iterations {
        let asm = assemble(st, s, false, false);
        let rn = residual_norm(st, &asm.residual, opts);
        if !rn.is_finite() {
            return Err((rn, "the residual is not finite".into()));
        }
        last = rn;
        if rn <= opts.tol_n {
            return Ok(it);
        }
        if it == 0 {
            first = rn;
        } else if rn > DIVERGENCE_FACTOR * first {
            return Err((rn, format!("Newton diverged (residual {rn:.2e} N)")));
        }
        if it == opts.max_iterations {
            break;
        }
        let k = factored_tangent(st, s, TangentKind::Full, rn, stats)?;
        let mut du: Vec<f64> = asm.residual.iter().map(|v| -v).collect();
        k.solve(&mut du);
        stats.iterations += 1;
        for (i, kind) in st.kind.iter().enumerate() {
            if let NodeKind::Free(r) = *kind {
                let w = Vector3::new(du[r + 3], du[r + 4], du[r + 5]);
                if w.norm().is_nan() || w.norm() > MAX_SPIN_RAD {
                    return Err((
                        rn,
                        format!("an increment turned a node by {:.2} rad", w.norm()),
                    ));
                }
                s.x[i] += Vector3::new(du[r], du[r + 1], du[r + 2]);
                s.r[i] = exp_spin(&w) * s.r[i];
            }
        }
    }
    Err((
        last,
        format!("no convergence in {} iterations", opts.max_iterations),
    ))
}

/// An iteration that leaves more than this fraction of the residual makes
/// [`chord`] refresh its tangent.
const CHORD_REFRESH_RATIO: f64 = 0.6;

/// Chord (modified Newton) iterations at fixed boundary with a tangent of
/// `kind`: the factorised tangent is kept between iterations and refreshed
/// only when an iteration removes less than 40% of the residual. The full tangent's
/// assembly (second differences of every element) costs about six
/// residuals. The number of iterations on success; the negative pivots of the
/// last tangent factorised go into `stats` (of the material tangent, when
/// that is the kind: not a stability check).
pub(crate) fn chord(
    st: &Structure,
    s: &mut State,
    opts: &NewtonOptions,
    kind: TangentKind,
    stats: &mut SolveStats,
) -> Result<usize, (f64, String)> {
    let mut k: Option<ProfileMatrix> = None;
    let mut first = f64::INFINITY;
    let mut last = f64::INFINITY;
    let max_iterations = opts.max_iterations;
    for it in 0..=max_iterations {
        let asm = assemble(st, s, false, false);
        let rn = residual_norm(st, &asm.residual, opts);
        if !rn.is_finite() {
            return Err((rn, "the residual is not finite".into()));
        }
        if rn <= opts.tol_n {
            return Ok(it);
        }
        if it == 0 {
            first = rn;
        } else if rn > DIVERGENCE_FACTOR * first {
            return Err((
                rn,
                format!("the chord iterations diverged (residual {rn:.2e} N)"),
            ));
        }
        if it == max_iterations {
            break;
        }
        if k.is_none() || rn > CHORD_REFRESH_RATIO * last {
            k = Some(factored_tangent(st, s, kind, rn, stats)?);
        }
        last = rn;
        let mut du: Vec<f64> = asm.residual.iter().map(|v| -v).collect();
        k.as_ref().expect("set above").solve(&mut du);
        stats.iterations += 1;
        // an increment that would turn a node by more than MAX_SPIN_RAD is
        // shortened to it (damped), not refused: from a continuation's guess
        // a cut's free members may need to swing back a long way
        let spin = st
            .kind
            .iter()
            .filter_map(|k| match *k {
                NodeKind::Free(r) => Some(Vector3::new(du[r + 3], du[r + 4], du[r + 5]).norm()),
                _ => None,
            })
            .fold(0.0, f64::max);
        if !spin.is_finite() {
            return Err((rn, "the increment is not finite".into()));
        }
        let scale = if spin > MAX_SPIN_RAD {
            MAX_SPIN_RAD / spin
        } else {
            1.0
        };
        for (i, kind) in st.kind.iter().enumerate() {
            if let NodeKind::Free(r) = *kind {
                let w = scale * Vector3::new(du[r + 3], du[r + 4], du[r + 5]);
                s.x[i] += scale * Vector3::new(du[r], du[r + 1], du[r + 2]);
                s.r[i] = exp_spin(&w) * s.r[i];
            }
        }
    }
    Err((
        last,
        format!("no convergence in {max_iterations} chord iterations"),
    ))
}

/// The pose a fraction `t` of the way from `a` to `b`.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
    let p = a.translation.vector + (b.translation.vector - a.translation.vector) * t;
    let rel = (b.rotation * a.rotation.inverse()).scaled_axis();
    let q = UnitQuaternion::from_scaled_axis(rel * t) * a.rotation;
    Isometry3::from_parts(Translation3::from(p), q)
}

/// Move the structure from its current state to top pose `target` and load
/// factor `load_target`, in steps; on failure the state is the last
/// converged one.
pub fn solve_to(
    st: &Structure,
    s: &mut State,
    target: &Isometry3<f64>,
    load_target: f64,
    opts: &NewtonOptions,
) -> Result<SolveStats, SolveFailure> {
    let start = s.top;
    let load_start = s.load_factor;
    let mut stats = SolveStats::default();
    let mut done = 0.0;
    let mut ds = opts.first_step.clamp(MIN_STEP, 1.0);
    while done < 1.0 {
        let t = (done + ds).min(1.0);
        let saved = s.clone();
        st.set_top(s, &interpolate(&start, target, t));
        s.load_factor = load_start + (load_target - load_start) * t;
        match newton(st, s, opts, &mut stats).and_then(|it| {
            stabilise(st, s, opts, &mut stats)?;
            Ok(it)
        }) {
            Ok(it) => {
                stats.steps += 1;
                done = t;
                if it <= 4 {
                    ds = (2.0 * ds).min(1.0);
                }
            }
            Err((residual_n, reason)) => {
                *s = saved;
                stats.cuts += 1;
                ds *= 0.5;
                if ds < MIN_STEP {
                    return Err(SolveFailure {
                        reached: done,
                        residual_n,
                        reason,
                    });
                }
            }
        }
    }
    Ok(stats)
}

/// Negative pivots of the free tangent at `s` (top prescribed).
pub fn negative_pivots(st: &Structure, s: &State) -> Result<usize, String> {
    let mut k = assemble(st, s, true, false).tangent.expect("asked for");
    k.factor()
        .map_err(|z| format!("singular tangent (pivot {} = {:e})", z.row, z.value))
}

/// The free tangent's eigenvector of least eigenvalue, scaled so that its
/// largest node translation is the structure's height or its largest node
/// rotation 1 rad, whichever comes first.
fn weakest_mode(st: &Structure, s: &State) -> Vec<f64> {
    let n = st.n_free;
    let k = assemble(st, s, true, false).tangent.expect("asked for");
    let dense = nalgebra::DMatrix::from_fn(n, n, |i, j| k.get(i, j));
    let eig = dense.symmetric_eigen();
    let (imin, _) =
        eig.eigenvalues
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |(bi, bv), (i, &v)| {
                    if v < bv {
                        (i, v)
                    } else {
                        (bi, bv)
                    }
                },
            );
    let phi = eig.eigenvectors.column(imin);
    let height = st.top_master.z.abs().max(1e-9);
    let mut scale: f64 = 0.0;
    for r in (0..n).step_by(6) {
        let t = Vector3::new(phi[r], phi[r + 1], phi[r + 2]).norm() / height;
        let w = Vector3::new(phi[r + 3], phi[r + 4], phi[r + 5]).norm();
        scale = scale.max(t).max(w);
    }
    let scale = scale.max(1e-300);
    phi.iter().map(|v| v / scale).collect()
}

/// Move the free nodes of `s` by `a` times `mode`.
fn nudge(st: &Structure, s: &mut State, mode: &[f64], a: f64) {
    let height = st.top_master.z.abs();
    for (i, kind) in st.kind.iter().enumerate() {
        if let NodeKind::Free(r) = *kind {
            s.x[i] += a * height * Vector3::new(mode[r], mode[r + 1], mode[r + 2]);
            s.r[i] = exp_spin(&(a * Vector3::new(mode[r + 3], mode[r + 4], mode[r + 5]))) * s.r[i];
        }
    }
}

/// From a converged equilibrium `s` to a stable one at the same boundary: while
/// the free tangent has negative pivots, nudge along the weakest mode (both
/// signs, growing amplitude) and re-solve, keeping the first equilibrium with
/// fewer negative pivots. Fails when a round finds none.
pub fn stabilise(
    st: &Structure,
    s: &mut State,
    opts: &NewtonOptions,
    stats: &mut SolveStats,
) -> Result<(), (f64, String)> {
    let mut neg = negative_pivots(st, s).map_err(|e| (0.0, e))?;
    stats.negative_pivots = neg;
    let mut rounds = 0;
    while neg > 0 {
        if rounds == MAX_STABILISE_ROUNDS {
            return Err((
                0.0,
                format!("an unstable equilibrium ({neg} negative pivots) after {rounds} rounds of nudging along its weakest mode"),
            ));
        }
        rounds += 1;
        let mode = weakest_mode(st, s);
        let mut found = None;
        'search: for a in NUDGE_AMPLITUDES {
            for sign in [1.0, -1.0] {
                let mut trial = s.clone();
                nudge(st, &mut trial, &mode, sign * a);
                let mut trial_stats = SolveStats::default();
                if newton(st, &mut trial, opts, &mut trial_stats).is_err() {
                    continue;
                }
                stats.iterations += trial_stats.iterations;
                match negative_pivots(st, &trial) {
                    Ok(n) if n < neg => {
                        found = Some((trial, n));
                        break 'search;
                    }
                    _ => {}
                }
            }
        }
        match found {
            Some((trial, n)) => {
                *s = trial;
                neg = n;
                stats.branch_switches += 1;
            }
            None => {
                return Err((
                    0.0,
                    format!("an unstable equilibrium ({neg} negative pivots): no nudge along its weakest mode reached a stabler one"),
                ))
            }
        }
    }
    stats.negative_pivots = 0;
    Ok(())
}
