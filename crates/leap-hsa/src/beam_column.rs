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

#[cfg(test)]
mod tests {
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
