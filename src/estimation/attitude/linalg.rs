//! Fixed-size dense algebra of the 6-state filter: `Mat6` products and the small
//! symmetric positive-definite solve of an innovation covariance (Cholesky, M <= 3).
//! No allocation.
// Matrix code indexed as the equations are written (P[i][j], K[i][m] H[m][j]).
#![allow(clippy::needless_range_loop)]

/// 6x6 matrix, row major.
pub type Mat6 = [[f64; 6]; 6];

pub const ZERO6: Mat6 = [[0.0; 6]; 6];

pub fn identity6() -> Mat6 {
    let mut m = ZERO6;
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

/// `a b`.
pub fn mul6(a: &Mat6, b: &Mat6) -> Mat6 {
    let mut c = ZERO6;
    for i in 0..6 {
        for k in 0..6 {
            let aik = a[i][k];
            for j in 0..6 {
                c[i][j] += aik * b[k][j];
            }
        }
    }
    c
}

/// `a b'`.
pub fn mul6_t(a: &Mat6, b: &Mat6) -> Mat6 {
    let mut c = ZERO6;
    for i in 0..6 {
        for j in 0..6 {
            let mut s = 0.0;
            for k in 0..6 {
                s += a[i][k] * b[j][k];
            }
            c[i][j] = s;
        }
    }
    c
}

/// `(p + p') / 2`, in place.
pub fn symmetrize(p: &mut Mat6) {
    for i in 0..6 {
        for j in i + 1..6 {
            let v = 0.5 * (p[i][j] + p[j][i]);
            p[i][j] = v;
            p[j][i] = v;
        }
    }
}

/// Lower Cholesky factor of the symmetric `s` (`s = l l'`); `None` unless positive definite.
pub fn cholesky<const M: usize>(s: &[[f64; M]; M]) -> Option<[[f64; M]; M]> {
    let mut l = [[0.0; M]; M];
    for i in 0..M {
        for j in 0..=i {
            let mut v = s[i][j];
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(v > 0.0 && v.is_finite()) {
                    return None;
                }
                l[i][i] = v.sqrt();
            } else {
                l[i][j] = v / l[j][j];
            }
        }
    }
    Some(l)
}

/// `x = s^-1 b` from the Cholesky factor `l` of `s` (forward then back substitution).
pub fn chol_solve<const M: usize>(l: &[[f64; M]; M], b: &[f64; M]) -> [f64; M] {
    let mut y = [0.0; M];
    for i in 0..M {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i][k] * y[k];
        }
        y[i] = v / l[i][i];
    }
    let mut x = [0.0; M];
    for i in (0..M).rev() {
        let mut v = y[i];
        for k in i + 1..M {
            v -= l[k][i] * x[k];
        }
        x[i] = v / l[i][i];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_hand_system() {
        // s = [[4, 2, 0], [2, 5, 1], [0, 1, 3]], s [1, 2, 3]' = [8, 15, 11]'.
        let s = [[4.0, 2.0, 0.0], [2.0, 5.0, 1.0], [0.0, 1.0, 3.0]];
        let l = cholesky(&s).unwrap();
        let x = chol_solve(&l, &[8.0, 15.0, 11.0]);
        for (k, v) in x.iter().enumerate() {
            assert!((v - (k + 1) as f64).abs() < 1e-14);
        }
        assert!(cholesky(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
        assert!(cholesky(&[[f64::NAN]]).is_none());
    }

    #[test]
    fn products_match_hand_values() {
        let mut a = ZERO6;
        let mut b = ZERO6;
        for i in 0..6 {
            for j in 0..6 {
                a[i][j] = (i * 6 + j) as f64;
                b[i][j] = if i == j { 2.0 } else { 0.0 };
            }
        }
        b[0][5] = 1.0;
        let c = mul6(&a, &b);
        assert_eq!(c[1][1], 14.0);
        // Row 2 of a times column 5 of b: a[2][0] * 1 + a[2][5] * 2 = 12 + 34.
        assert_eq!(c[2][5], 46.0);
        let d = mul6_t(&a, &b);
        // (a b')[2][0] = sum_k a[2][k] b[0][k] = 12 * 2 + 17 * 1.
        assert_eq!(d[2][0], 41.0);
        assert_eq!(mul6(&a, &identity6()), a);
    }
}
