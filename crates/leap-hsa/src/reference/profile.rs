//! Symmetric profile (skyline) matrix and its LDL^T factorisation.
//!
//! The reference's tangent has a few hundred to a thousand DOF, numbered
//! level by level (as frame.rs numbers its nodes), so each row reaches back
//! only about two levels: storing and factorising only the envelope costs
//! `n b^2` instead of `n^3`. LDL^T rather than Cholesky because a tangent
//! past a bifurcation is indefinite; the count of negative pivots says so.

// Envelope arithmetic indexes two rows at once; index loops read clearest.
#![allow(clippy::needless_range_loop)]

/// Lower triangle of a symmetric matrix, row `i` stored from column `first[i]`.
#[derive(Clone, Debug)]
pub struct ProfileMatrix {
    n: usize,
    first: Vec<usize>,
    start: Vec<usize>,
    data: Vec<f64>,
}

/// A pivot that vanished: the tangent is singular there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZeroPivot {
    pub row: usize,
    pub value: f64,
}

impl ProfileMatrix {
    /// An all-zero matrix whose row `i` may hold columns `first[i]..=i`.
    pub fn new(first: Vec<usize>) -> ProfileMatrix {
        let n = first.len();
        let mut start = Vec::with_capacity(n + 1);
        let mut at = 0;
        for (i, &f) in first.iter().enumerate() {
            assert!(f <= i, "profile row {i} starts after its diagonal");
            start.push(at);
            at += i - f + 1;
        }
        start.push(at);
        ProfileMatrix {
            n,
            first,
            start,
            data: vec![0.0; at],
        }
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    pub fn clear(&mut self) {
        self.data.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Add `v` at (i, j) (either triangle; both mean the same entry).
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if j > i { (j, i) } else { (i, j) };
        debug_assert!(j >= self.first[i], "entry ({i}, {j}) outside the profile");
        self.data[self.start[i] + j - self.first[i]] += v;
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if j > i { (j, i) } else { (i, j) };
        if j < self.first[i] {
            0.0
        } else {
            self.data[self.start[i] + j - self.first[i]]
        }
    }

    /// `y = A x` with the symmetric matrix as stored (before
    /// [`ProfileMatrix::factor`], which overwrites it): the buckling
    /// eigenproblem needs products with both tangents, never their inverse
    /// but one.
    pub fn mul_vec(&self, x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.n, "vector length against matrix order");
        let mut y = vec![0.0; self.n];
        for i in 0..self.n {
            let fi = self.first[i];
            let si = self.start[i];
            let mut acc = 0.0;
            for j in fi..i {
                let v = self.data[si + j - fi];
                acc += v * x[j];
                y[j] += v * x[i];
            }
            y[i] += acc + self.data[si + i - fi] * x[i];
        }
        y
    }

    /// Factorise in place into L D L^T; returns the number of negative
    /// pivots, or the first pivot below `1e-13` of the largest diagonal.
    pub fn factor(&mut self) -> Result<usize, ZeroPivot> {
        let scale = (0..self.n)
            .map(|i| self.get(i, i).abs())
            .fold(0.0, f64::max)
            .max(1e-300);
        let mut negative = 0;
        for i in 0..self.n {
            let fi = self.first[i];
            let si = self.start[i];
            // g_ij = a_ij - sum_k g_ik l_jk over the overlap of the two rows
            for j in fi..i {
                let fj = self.first[j];
                let sj = self.start[j];
                let k0 = fi.max(fj);
                let s = if k0 < j {
                    dot(
                        &self.data[si + k0 - fi..si + j - fi],
                        &self.data[sj + k0 - fj..sj + j - fj],
                    )
                } else {
                    0.0
                };
                self.data[si + j - fi] -= s;
            }
            let mut d = self.data[si + i - fi];
            for k in fi..i {
                let g = self.data[si + k - fi];
                let dk = self.data[self.start[k] + k - self.first[k]];
                let l = g / dk;
                d -= g * l;
                self.data[si + k - fi] = l;
            }
            if !d.is_finite() || d.abs() < 1e-13 * scale {
                return Err(ZeroPivot { row: i, value: d });
            }
            if d < 0.0 {
                negative += 1;
            }
            self.data[si + i - fi] = d;
        }
        Ok(negative)
    }

    /// Solve with the factorised matrix (after [`ProfileMatrix::factor`]).
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let fi = self.first[i];
            let si = self.start[i];
            let mut s = b[i];
            for k in fi..i {
                s -= self.data[si + k - fi] * b[k];
            }
            b[i] = s;
        }
        for i in 0..n {
            b[i] /= self.data[self.start[i] + i - self.first[i]];
        }
        for i in (0..n).rev() {
            let fi = self.first[i];
            let si = self.start[i];
            let x = b[i];
            for k in fi..i {
                b[k] -= self.data[si + k - fi] * x;
            }
        }
    }
}

/// Dot product over four interleaved sums: the factorisation's inner loop,
/// where one running sum waits on each addition's latency (the four sums
/// let the compiler keep a vector register busy; with one, the builds'
/// reference solves spent 40% of their time here).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_an_indefinite_banded_system_and_counts_its_negative_pivots() {
        let n = 9;
        let first: Vec<usize> = (0..n).map(|i: usize| i.saturating_sub(2)).collect();
        let mut m = ProfileMatrix::new(first);
        let mut dense = nalgebra::DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for j in i.saturating_sub(2)..=i {
                let v = if i == j {
                    if i == 4 {
                        -3.0
                    } else {
                        4.0 + i as f64
                    }
                } else {
                    0.5 + 0.1 * (i + j) as f64
                };
                m.add(i, j, v);
                dense[(i, j)] = v;
                dense[(j, i)] = v;
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| dense[(i, j)] * x[j]).sum())
            .collect();
        let y = m.mul_vec(&x);
        for i in 0..n {
            let want: f64 = (0..n).map(|j| dense[(i, j)] * x[j]).sum();
            assert!(
                (y[i] - want).abs() < 1e-12,
                "product row {i}: {} vs {want}",
                y[i]
            );
        }
        let neg = m.factor().unwrap();
        let eig = dense.symmetric_eigenvalues();
        assert_eq!(neg, eig.iter().filter(|v| **v < 0.0).count());
        m.solve(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12, "{i}: {} vs {}", b[i], x[i]);
        }
    }

    #[test]
    fn a_wide_ragged_profile_solves_as_a_dense_factorisation_does() {
        // rows reaching back 0 to 13 columns: the dot products' four-way
        // sums and their tails of every length
        let n = 40;
        let first: Vec<usize> = (0..n)
            .map(|i: usize| i.saturating_sub(i * 7 % 14))
            .collect();
        let mut m = ProfileMatrix::new(first.clone());
        let mut dense = nalgebra::DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for j in first[i]..=i {
                let v = if i == j {
                    20.0 + (i % 5) as f64
                } else {
                    ((i * 31 + j * 17) % 11) as f64 / 11.0 - 0.5
                };
                m.add(i, j, v);
                dense[(i, j)] = v;
                dense[(j, i)] = v;
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).cos()).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| dense[(i, j)] * x[j]).sum())
            .collect();
        assert_eq!(m.factor().unwrap(), 0);
        m.solve(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12, "{i}: {} vs {}", b[i], x[i]);
        }
    }

    #[test]
    fn a_singular_matrix_is_an_error() {
        let mut m = ProfileMatrix::new(vec![0, 0]);
        m.add(0, 0, 1.0);
        m.add(1, 0, 1.0);
        m.add(1, 1, 1.0);
        assert_eq!(m.factor().unwrap_err().row, 1);
    }
}
