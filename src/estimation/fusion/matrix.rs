//! Small dense linear algebra for the fusion module: a row-major `Mat` used at construction
//! and in the Riccati analysis (allocation allowed there; its Cholesky, inverse and
//! eigenvalues are nalgebra's on `DMatrix`), plus the two slice kernels of the per-sample
//! whitening (`seqkf.rs`, `olc.rs`) on preallocated buffers (no allocation).
//!
//! The whitening kernels stay hand-written: the factor is `m x m` with `m` (the valid
//! channels, 1..=16) known only at run time. nalgebra's stack-only route for a run-time
//! size, a `SMatrix<f64, 16, 16>` padded with the identity, `Cholesky::new`, then
//! `solve_lower_triangular_mut` on the identity, is 2x to 60x slower; even at the exact
//! compile-time size (which would need a dispatch over 16 sizes) it is no faster, and 1.8x
//! slower at m = 16 (`cargo bench -p vgyro-bench -- nalgebra`, release build, branch h/math
//! on 9bd4a4a, 2026-12-18, 2-core VM under load ~5 from other builds, median of 5 runs of
//! 200,000 calls, ns per factor and inverse, three runs' range):
//!
//! | m | hand (these kernels) | nalgebra, padded 16 x 16 | nalgebra, exact `SMatrix<m, m>` |
//! | --- | --- | --- | --- |
//! | 3 | 76-131 | 4400-4860 | 129-136 |
//! | 8 | 487-515 | 4460-4740 | 516-547 |
//! | 16 | 2550-2620 | 4720-4960 | 4525-4570 |

use nalgebra::{Cholesky, Complex, DMatrix, DVector, SymmetricEigen};

/// Row-major dense matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Mat {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Mat {
    /// `rows x cols` zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// `n x n` identity.
    pub fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n, n);
        for i in 0..n {
            m[(i, i)] = 1.0;
        }
        m
    }

    /// From row-major data; `None` if the length does not match.
    pub fn from_rows(rows: usize, cols: usize, data: &[f64]) -> Option<Self> {
        (data.len() == rows * cols).then(|| Self {
            rows,
            cols,
            data: data.to_vec(),
        })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Row-major data.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// `self * other`.
    pub fn mul(&self, other: &Mat) -> Mat {
        assert_eq!(self.cols, other.rows, "matrix product shape");
        let mut out = Mat::zeros(self.rows, other.cols);
        for i in 0..self.rows {
            for k in 0..self.cols {
                let a = self[(i, k)];
                if a == 0.0 {
                    continue;
                }
                for j in 0..other.cols {
                    out[(i, j)] += a * other[(k, j)];
                }
            }
        }
        out
    }

    /// `self'`.
    pub fn transpose(&self) -> Mat {
        let mut out = Mat::zeros(self.cols, self.rows);
        for i in 0..self.rows {
            for j in 0..self.cols {
                out[(j, i)] = self[(i, j)];
            }
        }
        out
    }

    /// `self + s * other`.
    pub fn add_scaled(&self, s: f64, other: &Mat) -> Mat {
        assert_eq!((self.rows, self.cols), (other.rows, other.cols));
        let mut out = self.clone();
        for (o, b) in out.data.iter_mut().zip(&other.data) {
            *o += s * b;
        }
        out
    }

    /// `s * self`.
    pub fn scaled(&self, s: f64) -> Mat {
        let mut out = self.clone();
        out.data.iter_mut().for_each(|v| *v *= s);
        out
    }

    /// `(self + self') / 2`.
    pub fn symmetrized(&self) -> Mat {
        let mut out = self.clone();
        for i in 0..self.rows {
            for j in 0..i {
                let v = 0.5 * (self[(i, j)] + self[(j, i)]);
                out[(i, j)] = v;
                out[(j, i)] = v;
            }
        }
        out
    }

    /// The quadratic form `c' M c` (square M, `c` of its size).
    pub fn quad(&self, c: &[f64]) -> f64 {
        let n = c.len();
        (0..n)
            .map(|i| (0..n).map(|j| c[i] * self[(i, j)] * c[j]).sum::<f64>())
            .sum()
    }

    /// Trace.
    pub fn trace(&self) -> f64 {
        (0..self.rows.min(self.cols)).map(|i| self[(i, i)]).sum()
    }

    /// Largest absolute entry.
    pub fn max_abs(&self) -> f64 {
        self.data.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// As nalgebra's (column-major) dynamic matrix.
    pub fn to_na(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.rows, self.cols, &self.data)
    }

    /// From nalgebra's dynamic matrix.
    pub fn from_na(m: &DMatrix<f64>) -> Mat {
        let mut out = Mat::zeros(m.nrows(), m.ncols());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                out[(i, j)] = m[(i, j)];
            }
        }
        out
    }

    /// Lower Cholesky factor `L` with `self = L L'` (nalgebra's `Cholesky`, which reads the
    /// lower triangle), or `None` if not positive definite.
    pub fn cholesky(&self) -> Option<Mat> {
        Cholesky::new(self.to_na()).map(|c| Mat::from_na(&c.l()))
    }

    /// Inverse by nalgebra's LU with partial pivoting; `None` if singular or not finite.
    ///
    /// Not `DMatrix::try_inverse`: up to 4 x 4 that is the adjugate over the determinant,
    /// which is not backward stable; on the doubling steps of `riccati.rs` (`I + G H` with
    /// `G = R_d^-1` large) it loses enough that `config/attitude/static.toml` (N = 4,
    /// 40 Hz at 200 Hz) reached only 20.3 Hz, where pivoting reaches 40.0 Hz.
    pub fn inverse(&self) -> Option<Mat> {
        assert_eq!(self.rows, self.cols, "inverse of a non-square matrix");
        self.to_na()
            .lu()
            .try_inverse()
            .filter(|i| i.iter().all(|v| v.is_finite()))
            .map(|i| Mat::from_na(&i))
    }

    /// Eigenvalues of the symmetric part `(self + self') / 2` (nalgebra's
    /// `SymmetricEigen`), ascending; all NaN if the iteration does not converge (a
    /// non-finite entry).
    pub fn sym_eigenvalues(&self) -> Vec<f64> {
        let mut ev: Vec<f64> = match sym_eigen(self.symmetrized().to_na()) {
            Some(e) => e.eigenvalues.iter().copied().collect(),
            None => vec![f64::NAN; self.rows],
        };
        ev.sort_by(f64::total_cmp);
        ev
    }
}

/// nalgebra's symmetric eigen-decomposition (lower triangle read) with a bounded number of
/// implicit QR sweeps: `None` instead of iterating forever on a non-finite matrix.
pub fn sym_eigen(a: DMatrix<f64>) -> Option<SymmetricEigen<f64, nalgebra::Dyn>> {
    if !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    SymmetricEigen::try_new(a, f64::EPSILON, 10_000)
}

impl std::ops::Index<(usize, usize)> for Mat {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[i * self.cols + j]
    }
}

impl std::ops::IndexMut<(usize, usize)> for Mat {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        &mut self.data[i * self.cols + j]
    }
}

/// In-place lower Cholesky of the `n x n` row-major symmetric `a` (upper part zeroed).
/// Returns `false` (leaving `a` partly overwritten) if `a` is not positive definite.
/// Allocation-free: usable on the per-sample path.
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 || d.is_infinite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
        for k in j + 1..n {
            a[j * n + k] = 0.0;
        }
    }
    true
}

/// In-place inverse of the lower-triangular `n x n` row-major `l` (result lower-triangular).
/// Allocation-free. `l` must have a non-zero diagonal (true for a Cholesky factor).
pub fn lower_inverse_in_place(l: &mut [f64], n: usize) {
    for j in 0..n {
        l[j * n + j] = 1.0 / l[j * n + j];
        for i in j + 1..n {
            // (L^-1)[i][j] = -(sum_{k=j}^{i-1} L[i][k] (L^-1)[k][j]) / L[i][i]
            let mut s = 0.0;
            for k in j..i {
                s += l[i * n + k] * l[k * n + j];
            }
            l[i * n + j] = -s / l[i * n + i];
        }
    }
}

/// Solve the complex `n x n` system `a x = b` (`a` row-major) by nalgebra's LU with
/// partial pivoting; `None` if singular. The frequency responses use it (construction
/// time only).
pub fn complex_solve(
    a: &[Complex<f64>],
    b: &[Complex<f64>],
    n: usize,
) -> Option<Vec<Complex<f64>>> {
    let lu = DMatrix::from_row_slice(n, n, a).lu();
    let x = lu.solve(&DVector::from_column_slice(b))?;
    Some(x.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_and_inverse_of_a_hand_case() {
        #[rustfmt::skip]
        let a = Mat::from_rows(2, 2, &[4.0, 2.0,
                                       2.0, 5.0]).unwrap();
        let l = a.cholesky().unwrap();
        // 4 = l00^2 -> 2; l10 = 2/2 = 1; l11 = sqrt(5 - 1) = 2.
        assert_eq!(l.as_slice(), &[2.0, 0.0, 1.0, 2.0]);
        let inv = a.inverse().unwrap();
        // inverse of [[4,2],[2,5]] = [[5,-2],[-2,4]] / 16
        let want = [5.0 / 16.0, -2.0 / 16.0, -2.0 / 16.0, 4.0 / 16.0];
        for (g, w) in inv.as_slice().iter().zip(want) {
            assert!((g - w).abs() < 1e-15);
        }
        let mut li = l.as_slice().to_vec();
        lower_inverse_in_place(&mut li, 2);
        // [[2,0],[1,2]]^-1 = [[1/2,0],[-1/4,1/2]]
        assert_eq!(li, vec![0.5, 0.0, -0.25, 0.5]);
    }

    #[test]
    fn eigenvalues_of_equicorrelated_matrix() {
        // (1-rho) I + rho 11': eigenvalues 1-rho (n-1 times) and 1+(n-1)rho.
        let (n, rho) = (4, -0.25);
        let mut m = Mat::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = if i == j { 1.0 } else { rho };
            }
        }
        let ev = m.sym_eigenvalues();
        assert!((ev[0] - 0.25).abs() < 1e-12, "{ev:?}");
        for v in &ev[1..] {
            assert!((v - 1.25).abs() < 1e-12, "{ev:?}");
        }
    }

    #[test]
    fn complex_solve_hand_case() {
        // [[1, i],[0, 2]] x = [1, 2] -> x1 = 1, x0 = 1 - i
        let a = vec![
            Complex::new(1.0, 0.0),
            Complex::new(0.0, 1.0),
            Complex::new(0.0, 0.0),
            Complex::new(2.0, 0.0),
        ];
        let b = vec![Complex::new(1.0, 0.0), Complex::new(2.0, 0.0)];
        let x = complex_solve(&a, &b, 2).unwrap();
        assert_eq!(x[1], Complex::new(1.0, 0.0));
        assert_eq!(x[0], Complex::new(1.0, -1.0));
        // Singular: None.
        let z = vec![Complex::new(1.0, 0.0); 4];
        assert!(complex_solve(&z, &b, 2).is_none());
    }
}
