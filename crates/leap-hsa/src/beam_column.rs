//! The column's axial load acting on its bending: the exact beam-column
//! (stability-function) stiffness of a clamped column under an axial load,
//! for the top end, as an increment over the unloaded beam.
//!
//! Why not the consistent first-order geometric stiffness
//! (`P/L [6/5, -L/10; -L/10, 2L^2/15]`): a pulled HSA carries 10-20 N against
//! a bending stiffness that makes `u = L sqrt(T/EI)` about 20, deep in the
//! string regime, where that expansion (valid for `u` of about 2) puts end
//! moments ten times too large on the top. The exact functions span both
//! regimes: a beam for small loads, a taut string (`T/L` sideways, boundary
//! layers of `sqrt(T EI)` at the clamps) for large tension, and the P-delta
//! softening in compression up to the buckling load.
//!
//! The production model uses it in compression only: a pulled lattice of
//! helices is not a solid column, and its end moments are a half to a
//! quarter of the boundary layers' (docs/twin.md section 17), so in tension
//! the model takes the reference's own tangent at the pull instead.
//!
//! One bending plane, top-end degrees of freedom `(v, theta)` with
//! `theta = dv/dz`, base clamped: the stiffness is
//! `[k_vv, -k_vt; -k_vt, k_tt]` with
//! `k_tt = s EI/L`, `k_vt = (s + s c) EI/L^2`, `k_vv = 2 (s + s c) EI/L^3 + P/L`
//! (`P > 0` tension), `s` and `s c` Livesley's stability functions.

/// Increments `(dk_vv [N/m], dk_vt [N], dk_tt [N m])` of the top-end
/// bending stiffness of a clamped column of length `length_m` and bending
/// stiffness `ei_nm2` under axial load `p_n` (tension > 0) over the same
/// column unloaded. In compression the load is held below 95% of the
/// column's own clamped Euler load (the caller caps the load at the
/// lattice's buckling load, which lies below it).
pub fn top_end_increment(p_n: f64, ei_nm2: f64, length_m: f64) -> (f64, f64, f64) {
    if !(ei_nm2 > 0.0 && length_m > 0.0) || p_n == 0.0 || !p_n.is_finite() {
        return (0.0, 0.0, 0.0);
    }
    let l = length_m;
    let max_u = 0.95 * 2.0 * std::f64::consts::PI;
    let u = (l * (p_n.abs() / ei_nm2).sqrt()).min(if p_n < 0.0 { max_u } else { f64::MAX });
    let (s, sc) = stability_functions(u, p_n > 0.0);
    // the load the functions were evaluated at (the compressive cap)
    let p = p_n.signum() * u * u * ei_nm2 / (l * l);
    let dk_tt = (s - 4.0) * ei_nm2 / l;
    let dk_vt = (s + sc - 6.0) * ei_nm2 / (l * l);
    let dk_vv = 2.0 * (s + sc - 6.0) * ei_nm2 / (l * l * l) + p / l;
    (dk_vv, dk_vt, dk_tt)
}

/// Livesley's `s` and `s c` at `u = L sqrt(|P|/EI)` (4 and 2 unloaded).
fn stability_functions(u: f64, tension: bool) -> (f64, f64) {
    let u2 = u * u;
    if u < 0.1 {
        // series: the closed forms cancel to nothing near zero load
        return if tension {
            (4.0 + 2.0 * u2 / 15.0, 2.0 - u2 / 30.0)
        } else {
            (4.0 - 2.0 * u2 / 15.0, 2.0 + u2 / 30.0)
        };
    }
    if tension {
        // divided through by cosh u, so that large u (a taut HSA) cannot overflow
        let (t, sech) = (u.tanh(), 1.0 / u.cosh());
        let den = 2.0 * sech - 2.0 + u * t;
        (u * (u - t) / den, u * (t - u * sech) / den)
    } else {
        let (sn, cs) = u.sin_cos();
        let den = 2.0 - 2.0 * cs - u * sn;
        (u * (sn - u * cs) / den, u * (u - sn) / den)
    }
}

/// Below this half load parameter the bowing is summed from its series in
/// `h^2`: ten terms meet the closed form to 1e-15 there, where the closed
/// form itself is good to 2.4e-13 (both against 50-digit arithmetic).
const BOWING_SERIES_BELOW: f64 = 0.5;
/// `(2 / (s^2 L)) x` the S part's bowing, `sum c_i h^(2i)`, as `(num, den)`
/// (the series of the closed form below, by computer algebra).
const BOWING_S_SERIES: [(f64, f64); 10] = [
    (1.0, 5.0),
    (-2.0, 175.0),
    (2.0, 2625.0),
    (-148.0, 3031875.0),
    (118.0, 39414375.0),
    (-11012.0, 62077640625.0),
    (3308.0, 323057109375.0),
    (-67091672.0, 115794974998828125.0),
    (56067454.0, 1736924624982421875.0),
    (-58118091532.0, 32718449160793880859375.0),
];
/// The same for the arch part, `(2 / (d^2 L)) x` its bowing.
const BOWING_ARCH_SERIES: [(f64, f64); 10] = [
    (1.0, 3.0),
    (-2.0, 45.0),
    (2.0, 315.0),
    (-4.0, 4725.0),
    (2.0, 18711.0),
    (-2764.0, 212837625.0),
    (4.0, 2606175.0),
    (-28936.0, 162820783125.0),
    (87734.0, 4331032831125.0),
    (-698444.0, 306265893058125.0),
];

/// How much longer than its chord the clamped column's centreline is
/// [m] (its bowing, `1/2 int w'^2`), when its ends leave the chord at
/// `theta_base` and `theta_top` [rad] in one bending plane, under the axial
/// load `p_n` (tension > 0; a compressive or zero load is taken as none).
///
/// Why: a top moved sideways on the circle of its chord, or tilted, bends
/// the column, and a bent column is longer than its chord, so at a given
/// chord the lattice is stretched and pulls (the reference's intact lattice
/// swung 10 mm at constant chord pulls with 0.38 N; docs/twin.md section
/// 19). Under tension the bend gathers into boundary layers at the clamps
/// and the bowing falls, which keeps the pull it causes bounded; the shape
/// is the exact one of the tensioned beam (`EI w'''' = P w''`), in closed
/// form.
pub fn bowing_m(theta_base: f64, theta_top: f64, p_n: f64, ei_nm2: f64, length_m: f64) -> f64 {
    let l = length_m;
    // the part with equal end slopes (an S about the chord's midpoint) and
    // the part with opposite ones (an arch): by parity they do not mix
    let (s, d) = (
        0.5 * (theta_base + theta_top),
        0.5 * (theta_base - theta_top),
    );
    let cubic = l / 30.0 * (3.0 * s * s + 5.0 * d * d);
    if !(ei_nm2 > 0.0 && l > 0.0 && p_n.is_finite() && p_n > 0.0) {
        return cubic;
    }
    let k = (p_n / ei_nm2).sqrt();
    // half the load parameter, on x in [-L/2, L/2]; beyond 300 the bend
    // lives in boundary layers far thinner than the column
    let h = (0.5 * k * l).min(300.0);
    if h < BOWING_SERIES_BELOW {
        // the closed form's terms grow as h^-6 and cancel to the O(1)
        // bowing: at h = 1e-3 (0.24 uN on an HSA) it is off by a factor of
        // four, so a nearly unloaded HSA read noise of 0.3 N
        let x = h * h;
        let series = |c: &[(f64, f64)]| c.iter().rev().fold(0.0, |acc, (n, d)| acc * x + n / d);
        return 0.5 * l * (s * s * series(&BOWING_S_SERIES) + d * d * series(&BOWING_ARCH_SERIES));
    }
    let k = 2.0 * h / l;
    let e = h.exp();
    let (sh, ch) = (0.5 * (e - 1.0 / e), 0.5 * (e + 1.0 / e));
    // S: w = c1 x + c3 sinh(k x), w(L/2) = 0, w'(L/2) = s
    let c3 = s / (k * ch - 2.0 * sh / l);
    let c1 = -2.0 * c3 * sh / l;
    let s_part = c1 * c1 * l + 4.0 * c1 * c3 * sh + c3 * c3 * k * (h + sh * ch);
    // arch: w = c0 + c2 cosh(k x), w'(-L/2) = d, w'(L/2) = -d
    let c2 = -d / (k * sh);
    let d_part = c2 * c2 * k * (sh * ch - h);
    0.5 * (s_part + d_part)
}

#[cfg(test)]
mod tests {
    /// The bowing is half the integral of the slope squared of the exact
    /// shape: the unloaded cubic's closed form, and under tension a
    /// finite-difference minimum of the beam's energy `int EI w''^2 + P w'^2`
    /// solved apart.
    #[test]
    fn bowing_meets_the_cubic_unloaded_and_a_finite_difference_solve_under_tension() {
        let (l, ei) = (0.068, 2.8e-4);
        for (a, b) in [(-0.15, -0.15), (-0.15, 0.15), (0.0, 0.2), (0.1, -0.05)] {
            let cubic = l / 30.0 * (2.0 * a * a - a * b + 2.0 * b * b);
            assert!((bowing_m(a, b, 0.0, ei, l) - cubic).abs() < 1e-15);
            assert!((bowing_m(a, b, 1e-9, ei, l) / cubic - 1.0).abs() < 1e-4);
            for p in [1e-6, 1e-4, 1e-2, 0.06, 0.1, 1.0, 10.0, 100.0] {
                let fd = bowing_by_finite_differences(a, b, p, ei, l, 2000);
                let got = bowing_m(a, b, p, ei, l);
                assert!(
                    (got / fd - 1.0).abs() < 5e-3,
                    "({a}, {b}) at {p} N: {got} vs {fd}"
                );
                // tension gathers the bend at the clamps: less bowing
                assert!(
                    got < cubic,
                    "({a}, {b}) at {p} N: {got} vs unloaded {cubic}"
                );
            }
        }
    }

    /// Between no load and a taut string the bowing falls with every
    /// increment of tension and by no more than the increment explains
    /// (`dB/dP` is bounded by its value at zero load, `-L^3/(420 EI)` per
    /// unit squared slope for the S part): rounding in the closed form
    /// near zero load once made a nearly unloaded HSA's reading jump by
    /// 0.3 N, which stalled the wrist's Newton solve.
    #[test]
    fn bowing_falls_smoothly_from_no_load_to_a_taut_string() {
        let (l, ei) = (0.068, 2.8e-4);
        for (a, b) in [(-0.15, -0.15), (-0.15, 0.15), (0.0, 0.2), (0.1, -0.05)] {
            let (s, d) = (0.5 * (a + b), 0.5 * (a - b));
            // |dB/dP| at P = 0: the series' second terms, d(h^2)/dP = L^2 / (4 EI)
            let max_rate =
                0.5 * l * (s * s * 2.0 / 175.0 + d * d * 2.0 / 45.0) * l * l / (4.0 * ei);
            let mut p_prev = 0.0;
            let mut prev = bowing_m(a, b, 0.0, ei, l);
            for i in 0..=2000 {
                let p = 1e-9 * 10f64.powf(11.0 * i as f64 / 2000.0);
                let got = bowing_m(a, b, p, ei, l);
                assert!(
                    got <= prev,
                    "({a}, {b}): rises from {prev} to {got} at {p} N"
                );
                assert!(
                    prev - got <= max_rate * (p - p_prev) * (1.0 + 1e-9) + 1e-18,
                    "({a}, {b}): falls by {} from {p_prev} to {p} N, at most {} explained",
                    prev - got,
                    max_rate * (p - p_prev)
                );
                (p_prev, prev) = (p, got);
            }
        }
    }

    /// `w` at n + 1 nodes with `w_0 = w_n = 0` and the end slopes held
    /// through ghost nodes; the discrete energy's minimum by a dense solve.
    fn bowing_by_finite_differences(a: f64, b: f64, p: f64, ei: f64, l: f64, n: usize) -> f64 {
        let h = l / n as f64;
        let m = n - 1;
        let mut k = nalgebra::DMatrix::<f64>::zeros(m, m);
        let mut f = nalgebra::DVector::<f64>::zeros(m);
        let idx =
            |j: isize| -> Option<usize> { (j >= 1 && j <= m as isize).then(|| j as usize - 1) };
        // adds weight (sum_j c_j w_j + constant)^2 to the energy
        let mut add_sq = |terms: &[(isize, f64)], constant: f64, weight: f64| {
            for &(j1, c1) in terms {
                if let Some(r) = idx(j1) {
                    for &(j2, c2) in terms {
                        if let Some(c) = idx(j2) {
                            k[(r, c)] += weight * c1 * c2;
                        }
                    }
                    f[r] -= weight * c1 * constant;
                }
            }
        };
        let last = n as isize;
        for i in 0..=last {
            // curvature at node i; ghosts w_-1 = w_1 - 2 h a, w_n+1 = w_n-1 + 2 h b
            let (terms, constant, w) = if i == 0 {
                (vec![(1, 2.0)], -2.0 * h * a, 0.5)
            } else if i == last {
                (vec![(last - 1, 2.0)], 2.0 * h * b, 0.5)
            } else {
                (vec![(i - 1, 1.0), (i, -2.0), (i + 1, 1.0)], 0.0, 1.0)
            };
            add_sq(&terms, constant, w * ei / (h * h * h));
        }
        for i in 0..last {
            add_sq(&[(i, -1.0), (i + 1, 1.0)], 0.0, p / h);
        }
        let w = k.cholesky().unwrap().solve(&f);
        let at = |j: usize| if j == 0 || j == n { 0.0 } else { w[j - 1] };
        (0..n)
            .map(|j| {
                let s = (at(j + 1) - at(j)) / h;
                0.5 * s * s * h
            })
            .sum()
    }

    use super::*;

    #[test]
    fn a_small_load_gives_the_consistent_geometric_stiffness() {
        let (ei, l) = (2e-4, 0.07);
        // u = 0.16 (closed forms) and 0.016 (series): the first-order
        // theory is right to O(u^2)
        for p in [1e-3, -1e-3, 1e-5, -1e-5] {
            let (vv, vt, tt) = top_end_increment(p, ei, l);
            // P/L [6/5, -L/10; -L/10, 2L^2/15], off-diagonal stored as -k_vt
            let want = (1.2 * p / l, 0.1 * p, 2.0 * p * l / 15.0);
            for (got, want) in [(vv, want.0), (vt, want.1), (tt, want.2)] {
                assert!((got / want - 1.0).abs() < 1e-3, "{p}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn the_closed_forms_meet_the_series_at_the_switch() {
        for tension in [true, false] {
            let (a, b) = (
                stability_functions(0.0999999, tension),
                stability_functions(0.1, tension),
            );
            assert!(
                (a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn a_taut_column_acts_as_a_string_with_clamp_boundary_layers() {
        let (ei, l, t) = (2e-4, 0.07, 2000.0);
        let (vv, _, tt) = top_end_increment(t, ei, l);
        let k = (t / ei).sqrt();
        // sideways: T/L plus the two boundary layers' 2 sqrt(T EI)/L^2
        let want_vv = t / l + 2.0 * (t * ei).sqrt() / (l * l) - 12.0 * ei / l.powi(3);
        assert!((vv / want_vv - 1.0).abs() < 0.02, "{vv} vs {want_vv}");
        // end rotation: the boundary layer sqrt(T EI), not 2 T L/15
        let want_tt = ei * k - 4.0 * ei / l;
        assert!((tt / want_tt - 1.0).abs() < 0.02, "{tt} vs {want_tt}");
        assert!(tt < 0.1 * 2.0 * t * l / 15.0);
    }

    #[test]
    fn compression_softens_towards_the_clamped_euler_load() {
        let (ei, l) = (2e-4, 0.07);
        let euler = 4.0 * std::f64::consts::PI.powi(2) * ei / (l * l);
        let mut last = 0.0;
        for f in [0.2, 0.5, 0.8, 0.9] {
            let (_, _, tt) = top_end_increment(-f * euler, ei, l);
            assert!(tt < last, "{f}: {tt} after {last}");
            last = tt;
        }
        // Two classical buckling loads, independent of the closed forms:
        // at P = pi^2 EI/L^2 (u = pi) the fixed-guided column buckles, so the
        // sideways stiffness with the end rotation held vanishes, and Livesley's
        // s is pi^2/4 there.
        let pi = std::f64::consts::PI;
        let (vv, _, tt) = top_end_increment(-pi * pi * ei / (l * l), ei, l);
        let k_lin_vv = 12.0 * ei / l.powi(3);
        assert!(((vv + k_lin_vv) / k_lin_vv).abs() < 1e-9, "{vv}");
        let want_tt = (pi * pi / 4.0 - 4.0) * ei / l;
        assert!((tt / want_tt - 1.0).abs() < 1e-9, "{tt} vs {want_tt}");
        // At P = pi^2 EI/(4 L^2) (u = pi/2) the cantilever (top free to turn
        // and sway) buckles: the top-end stiffness matrix is singular.
        let (vv, vt, tt) = top_end_increment(-pi * pi * ei / (4.0 * l * l), ei, l);
        let (kvv, kvt, ktt) = (k_lin_vv + vv, 6.0 * ei / (l * l) + vt, 4.0 * ei / l + tt);
        let det = kvv * ktt - kvt * kvt;
        assert!(
            det.abs() < 1e-9 * (k_lin_vv * 4.0 * ei / l),
            "det {det} (unloaded {})",
            k_lin_vv * 4.0 * ei / l
        );
        // the cap: beyond 95% of the Euler load nothing changes any more
        assert_eq!(
            top_end_increment(-0.99 * euler, ei, l),
            top_end_increment(-2.0 * euler, ei, l)
        );
    }
}
