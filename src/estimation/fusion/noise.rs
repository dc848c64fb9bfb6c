//! The array's noise model in SI units, validated (`docs/MODELS.md`, "First level").
//!
//! Gyro i (i = 1..n) has white rate noise (ARW) `N_i` [rad/sqrt(s)] and bias rate random walk
//! (RRW) `K_i` [rad/s/sqrt(s)]. Across the array:
//!
//! ```text
//! R[i][j]   = C_n[i][j] N_i N_j      white-noise intensity   [rad^2/s]
//! Q_b[i][j] = C_b[i][j] K_i K_j      bias-drift intensity    [(rad/s)^2/s]
//! ```
//!
//! with correlation matrices `C_n`, `C_b` either uniform (`C = (1 - rho) I + rho 1 1'`) or given
//! in full. `R` must be positive definite (the filter whitens with its Cholesky factor), so a
//! uniform `rho_n` lies in the open interval (-1/(n-1), 1); `Q_b` need only be positive
//! semi-definite, so a uniform `rho_b` lies in [-1/(n-1), 1] (the lower end is the
//! zero-drift singular limit). The same model applies to each of the three axes; noise is
//! independent across axes.
//!
//! The rate model `d omega/dt = w_omega` has intensity `q_omega` [(rad/s)^2/s], given directly
//! or derived from a tracking bandwidth ([`RateModel`]; resolved in `riccati.rs`).

use super::error::FusionError;
use super::matrix::Mat;
use crate::estimation::units;

/// Largest supported array (the stacked filter then has 3 * 16 + 3 = 51 states).
pub const MAX_GYROS: usize = 16;

/// Tolerance for symmetry / unit diagonal of a correlation matrix and for its eigenvalues.
const CORR_TOL: f64 = 1e-12;

/// Cross-gyro correlation of one noise term.
#[derive(Debug, Clone, PartialEq)]
pub enum Correlation {
    /// The same coefficient `rho` for every pair.
    Uniform(f64),
    /// Full `n x n` correlation matrix, row-major: symmetric, unit diagonal.
    Matrix(Vec<f64>),
}

/// Validated noise model of an array of `n` gyros (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayNoise {
    n: usize,
    arw: Vec<f64>,
    rrw: Vec<f64>,
    c_n: Mat,
    c_b: Mat,
    r: Mat,
    q_b: Mat,
}

/// How the rate process noise `q_omega` is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RateModel {
    /// `q_omega` in (rad/s)^2/s directly.
    QOmega(f64),
    /// The -3 dB bandwidth of the fused output, in Hz; `q_omega` is solved for it
    /// (`RateModel::resolve` in `riccati.rs`).
    BandwidthHz(f64),
}

impl ArrayNoise {
    /// From SI values: `arw[i]` = N_i [rad/sqrt(s)] (> 0), `rrw[i]` = K_i [rad/s/sqrt(s)] (>= 0).
    pub fn new(
        arw: &[f64],
        rrw: &[f64],
        rho_n: &Correlation,
        rho_b: &Correlation,
    ) -> Result<Self, FusionError> {
        let n = arw.len();
        if n == 0 || n > MAX_GYROS {
            return Err(FusionError::GyroCount { n, max: MAX_GYROS });
        }
        if rrw.len() != n {
            return Err(FusionError::Length {
                param: "rrw",
                expected: n,
                got: rrw.len(),
            });
        }
        check_values("arw", arw, true)?;
        check_values("rrw", rrw, false)?;
        let c_n = correlation_matrix("rho_n", rho_n, n, true)?;
        let c_b = correlation_matrix("rho_b", rho_b, n, false)?;
        let mut r = Mat::zeros(n, n);
        let mut q_b = Mat::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                r[(i, j)] = c_n[(i, j)] * arw[i] * arw[j];
                q_b[(i, j)] = c_b[(i, j)] * rrw[i] * rrw[j];
            }
        }
        Ok(Self {
            n,
            arw: arw.to_vec(),
            rrw: rrw.to_vec(),
            c_n,
            c_b,
            r,
            q_b,
        })
    }

    /// From datasheet units: ARW in deg/sqrt(h), RRW in deg/h/sqrt(h).
    pub fn from_datasheet(
        arw_deg_per_sqrt_h: &[f64],
        rrw_deg_per_h_per_sqrt_h: &[f64],
        rho_n: &Correlation,
        rho_b: &Correlation,
    ) -> Result<Self, FusionError> {
        let arw: Vec<f64> = arw_deg_per_sqrt_h
            .iter()
            .map(|v| v * units::DEG_PER_SQRT_H)
            .collect();
        let rrw: Vec<f64> = rrw_deg_per_h_per_sqrt_h
            .iter()
            .map(|v| v * units::DEG_PER_H_PER_SQRT_H)
            .collect();
        Self::new(&arw, &rrw, rho_n, rho_b)
    }

    /// `n` identical gyros with uniform correlations (SI units).
    pub fn identical(
        n: usize,
        arw: f64,
        rrw: f64,
        rho_n: f64,
        rho_b: f64,
    ) -> Result<Self, FusionError> {
        Self::new(
            &vec![arw; n],
            &vec![rrw; n],
            &Correlation::Uniform(rho_n),
            &Correlation::Uniform(rho_b),
        )
    }

    /// Number of gyros.
    pub fn n(&self) -> usize {
        self.n
    }

    /// N_i [rad/sqrt(s)].
    pub fn arw(&self) -> &[f64] {
        &self.arw
    }

    /// K_i [rad/s/sqrt(s)].
    pub fn rrw(&self) -> &[f64] {
        &self.rrw
    }

    /// White-noise intensity matrix `R` [rad^2/s]; per sample `R_d = R / dt`.
    pub fn r(&self) -> &Mat {
        &self.r
    }

    /// Bias-drift intensity matrix `Q_b` [(rad/s)^2/s]; per sample `dt * Q_b`.
    pub fn q_b(&self) -> &Mat {
        &self.q_b
    }

    /// White-noise correlation matrix `C_n`.
    pub fn corr_n(&self) -> &Mat {
        &self.c_n
    }

    /// Drift correlation matrix `C_b`.
    pub fn corr_b(&self) -> &Mat {
        &self.c_b
    }

    /// `Some((N, K, rho_n, rho_b))` when all gyros are identical and equicorrelated (the
    /// closed-form case of the notes), else `None`.
    pub fn equicorrelated(&self) -> Option<(f64, f64, f64, f64)> {
        let n = self.n;
        let same = |v: &[f64]| v.iter().all(|x| (x - v[0]).abs() <= 1e-12 * v[0].abs());
        if !same(&self.arw) || !same(&self.rrw) {
            return None;
        }
        let off = |c: &Mat| -> Option<f64> {
            if n == 1 {
                return Some(0.0);
            }
            let r0 = c[(0, 1)];
            let all = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .filter(|(i, j)| i != j)
                .all(|(i, j)| (c[(i, j)] - r0).abs() <= 1e-12);
            all.then_some(r0)
        };
        Some((self.arw[0], self.rrw[0], off(&self.c_n)?, off(&self.c_b)?))
    }
}

fn check_values(
    param: &'static str,
    v: &[f64],
    strictly_positive: bool,
) -> Result<(), FusionError> {
    for (index, &value) in v.iter().enumerate() {
        if !value.is_finite() {
            return Err(FusionError::NonFinite {
                param,
                index,
                value,
            });
        }
        let ok = if strictly_positive {
            value > 0.0
        } else {
            value >= 0.0
        };
        if !ok {
            return Err(FusionError::OutOfRange {
                param,
                index,
                value,
                requirement: if strictly_positive { "> 0" } else { ">= 0" },
            });
        }
    }
    Ok(())
}

/// Builds and validates a correlation matrix. `definite`: positive definite (white noise)
/// rather than semi-definite (drift).
fn correlation_matrix(
    param: &'static str,
    spec: &Correlation,
    n: usize,
    definite: bool,
) -> Result<Mat, FusionError> {
    let c = match spec {
        Correlation::Uniform(rho) => {
            let rho = *rho;
            let lo = if n > 1 { -1.0 / (n as f64 - 1.0) } else { -1.0 };
            let ok = rho.is_finite()
                && if definite && n > 1 {
                    rho > lo && rho < 1.0
                } else {
                    rho >= lo && rho <= 1.0
                };
            if !ok {
                return Err(FusionError::Correlation {
                    param,
                    value: rho,
                    lo,
                    hi: 1.0,
                    n,
                    why: if definite {
                        "white-noise covariance must be positive definite: open interval"
                    } else {
                        "drift covariance must be positive semi-definite"
                    },
                });
            }
            let mut c = Mat::zeros(n, n);
            for i in 0..n {
                for j in 0..n {
                    c[(i, j)] = if i == j { 1.0 } else { rho };
                }
            }
            c
        }
        Correlation::Matrix(data) => {
            let c = Mat::from_rows(n, n, data).ok_or(FusionError::Length {
                param,
                expected: n * n,
                got: data.len(),
            })?;
            for i in 0..n {
                for j in 0..n {
                    let v = c[(i, j)];
                    let why = if !v.is_finite() {
                        Some("finiteness")
                    } else if i == j && (v - 1.0).abs() > CORR_TOL {
                        Some("the unit diagonal")
                    } else if v.abs() > 1.0 + CORR_TOL {
                        Some("|rho| <= 1")
                    } else if (v - c[(j, i)]).abs() > CORR_TOL {
                        Some("symmetry")
                    } else {
                        None
                    };
                    if let Some(why) = why {
                        return Err(FusionError::MatrixEntry {
                            param,
                            i,
                            j,
                            value: v,
                            why,
                        });
                    }
                }
            }
            let c = c.symmetrized();
            let min = c.sym_eigenvalues()[0];
            let ok = if definite {
                min > CORR_TOL
            } else {
                min >= -CORR_TOL
            };
            if !ok {
                return Err(FusionError::NotDefinite {
                    param,
                    kind: if definite {
                        "definite"
                    } else {
                        "semi-definite"
                    },
                    min_eigenvalue: min,
                });
            }
            c
        }
    };
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datasheet_units_convert_through_units_rs() {
        let a = ArrayNoise::from_datasheet(
            &[0.3, 0.6],
            &[10.0, 20.0],
            &Correlation::Uniform(0.5),
            &Correlation::Uniform(-0.5),
        )
        .unwrap();
        // 0.3 deg/sqrt(h) = 0.3 * pi/180/60 rad/sqrt(s) = 8.7266e-5
        assert!((a.arw()[0] - 0.3 * std::f64::consts::PI / 180.0 / 60.0).abs() < 1e-18);
        // R[0][1] = 0.5 * N0 * N1
        let want = 0.5 * a.arw()[0] * a.arw()[1];
        assert!((a.r()[(0, 1)] - want).abs() < 1e-22);
        // Q_b[0][1] = -0.5 K0 K1; K0 = 10 deg/h/sqrt(h)
        let k0 = 10.0 * std::f64::consts::PI / 180.0 / 3600.0 / 60.0;
        assert!((a.q_b()[(0, 1)] + 0.5 * k0 * 2.0 * k0).abs() < 1e-24);
    }

    #[test]
    fn rho_ranges_name_the_parameter() {
        // n = 3: rho_b may reach -1/2, rho_n may not.
        assert!(ArrayNoise::identical(3, 1e-4, 1e-6, 0.0, -0.5).is_ok());
        let e = ArrayNoise::identical(3, 1e-4, 1e-6, -0.5, 0.0).unwrap_err();
        assert!(
            matches!(e, FusionError::Correlation { param: "rho_n", .. }),
            "{e}"
        );
        let e = ArrayNoise::identical(3, 1e-4, 1e-6, 0.0, -0.51).unwrap_err();
        assert!(
            matches!(e, FusionError::Correlation { param: "rho_b", .. }),
            "{e}"
        );
        let e = ArrayNoise::new(
            &[1e-4, -1e-4],
            &[0.0, 0.0],
            &Correlation::Uniform(0.0),
            &Correlation::Uniform(0.0),
        )
        .unwrap_err();
        assert_eq!(
            e,
            FusionError::OutOfRange {
                param: "arw",
                index: 1,
                value: -1e-4,
                requirement: "> 0"
            }
        );
    }

    #[test]
    fn full_matrices_are_checked_for_psd_and_shape() {
        // Pairwise correlations each fine, but the matrix is indefinite:
        // [[1, .9, -.9], [.9, 1, .9], [-.9, .9, 1]] has a negative eigenvalue.
        #[rustfmt::skip]
        let bad = vec![ 1.0, 0.9, -0.9,
                        0.9, 1.0,  0.9,
                       -0.9, 0.9,  1.0];
        let e = ArrayNoise::new(
            &[1e-4; 3],
            &[1e-6; 3],
            &Correlation::Uniform(0.0),
            &Correlation::Matrix(bad),
        )
        .unwrap_err();
        assert!(
            matches!(e, FusionError::NotDefinite { param: "rho_b", .. }),
            "{e}"
        );
        let e = ArrayNoise::new(
            &[1e-4; 2],
            &[1e-6; 2],
            &Correlation::Matrix(vec![1.0, 0.2, 0.3, 1.0]),
            &Correlation::Uniform(0.0),
        )
        .unwrap_err();
        assert!(matches!(
            e,
            FusionError::MatrixEntry {
                param: "rho_n",
                why: "symmetry",
                ..
            }
        ));
        let e = ArrayNoise::new(
            &[1e-4; 2],
            &[1e-6; 2],
            &Correlation::Uniform(0.0),
            &Correlation::Matrix(vec![1.0; 3]),
        )
        .unwrap_err();
        assert!(matches!(
            e,
            FusionError::Length {
                param: "rho_b",
                expected: 4,
                got: 3
            }
        ));
    }

    #[test]
    fn equicorrelated_detection() {
        let a = ArrayNoise::identical(4, 2e-4, 3e-6, 0.1, -0.2).unwrap();
        assert_eq!(a.equicorrelated(), Some((2e-4, 3e-6, 0.1, -0.2)));
        let b = ArrayNoise::new(
            &[2e-4, 3e-4],
            &[3e-6; 2],
            &Correlation::Uniform(0.0),
            &Correlation::Uniform(0.0),
        )
        .unwrap();
        assert_eq!(b.equicorrelated(), None);
    }
}
