//! The least-squares kit of the fit: a slope with intercept, and weighted
//! normal equations whose columns can be chosen per solve, solved with
//! nalgebra.

use nalgebra::{DMatrix, DVector};

/// Least-squares slope with intercept: the normal equations of the columns
/// (1, x).
#[derive(Clone, Debug, Default)]
pub(super) struct SlopeFit(Normal<2>);

impl SlopeFit {
    pub fn push(&mut self, x: f64, y: f64) {
        self.0.push([1.0, x], y, 1.0);
    }

    /// (slope, standard error); `None` below three points or when x does
    /// not vary.
    pub fn solve(&self) -> Option<(f64, Option<f64>)> {
        let n = self.0.rows;
        if n < 3 {
            return None;
        }
        let s = self.0.solve(&[0, 1])?;
        let rss = self.0.residual(&[0, 1], s.beta.as_slice());
        let se = (rss / (n - 2) as f64 * s.cov[(1, 1)]).max(0.0).sqrt();
        Some((s.beta[1], Some(se)))
    }
}

/// Weighted least-squares normal equations `A beta = b` over `N` columns.
#[derive(Clone, Debug)]
pub(super) struct Normal<const N: usize> {
    /// sum(w x x^T).
    pub a: [[f64; N]; N],
    /// sum(w x y).
    pub b: [f64; N],
    /// sum(w y^2).
    pub yy: f64,
    pub rows: usize,
}

/// A solve of the sub-system of some columns.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Solution {
    /// Coefficients, in the order of the columns asked for.
    pub beta: DVector<f64>,
    /// Inverse of the sub-system's matrix: the coefficients' covariance over
    /// the residual variance.
    pub cov: DMatrix<f64>,
}

impl<const N: usize> Default for Normal<N> {
    fn default() -> Self {
        Normal {
            a: [[0.0; N]; N],
            b: [0.0; N],
            yy: 0.0,
            rows: 0,
        }
    }
}

impl<const N: usize> Normal<N> {
    pub fn push(&mut self, x: [f64; N], y: f64, w: f64) {
        for i in 0..N {
            for j in 0..N {
                self.a[i][j] += w * x[i] * x[j];
            }
            self.b[i] += w * x[i] * y;
        }
        self.yy += w * y * y;
        self.rows += 1;
    }

    /// Solves the sub-system of columns `cols` by Cholesky; `None` when it
    /// is not positive definite (a column the others determine).
    pub fn solve(&self, cols: &[usize]) -> Option<Solution> {
        let n = cols.len();
        let a = DMatrix::from_fn(n, n, |i, j| self.a[cols[i]][cols[j]]);
        let b = DVector::from_fn(n, |i, _| self.b[cols[i]]);
        let chol = a.cholesky()?;
        Some(Solution {
            beta: chol.solve(&b),
            cov: chol.inverse(),
        })
    }

    /// The weighted residual sum of squares of a solution over `cols`.
    pub fn residual(&self, cols: &[usize], beta: &[f64]) -> f64 {
        let bz: f64 = cols.iter().zip(beta).map(|(&c, b)| b * self.b[c]).sum();
        (self.yy - bz).max(0.0)
    }

    /// The share of column `j`'s weighted sum of squares that the columns
    /// `given` do not explain (1: independent, 0: collinear).
    pub fn independence(&self, given: &[usize], j: usize) -> f64 {
        let ajj = self.a[j][j];
        if ajj <= 0.0 {
            return 0.0;
        }
        if given.is_empty() {
            return 1.0;
        }
        let mut cols = given.to_vec();
        cols.push(j);
        match self.solve(&cols) {
            // The last diagonal of the inverse is 1 / Schur complement.
            Some(s) => {
                let last = cols.len() - 1;
                let d = s.cov[(last, last)];
                if d > 0.0 {
                    (1.0 / d / ajj).min(1.0)
                } else {
                    0.0
                }
            }
            None => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    #[test]
    fn a_slope_through_exact_points_is_found_with_zero_error() {
        let mut f = SlopeFit::default();
        for x in [-2.0, 0.5, 1.0, 3.0, 7.0] {
            f.push(x, 0.25 * x - 1.5);
        }
        let (b, se) = f.solve().unwrap();
        assert!(close(b, 0.25, 1e-12), "{b}");
        assert!(se.unwrap() < 1e-6);
    }

    #[test]
    fn a_slope_has_the_textbook_standard_error() {
        // By hand: sxy 3 and sxx 5 about the means, slope 0.6, rss
        // 5 - 0.6 * 3 = 3.2, se sqrt(3.2 / 2 / 5).
        let mut f = SlopeFit::default();
        for (x, y) in [(1.0, 2.0), (2.0, 1.0), (3.0, 4.0), (4.0, 3.0)] {
            f.push(x, y);
        }
        let (b, se) = f.solve().unwrap();
        assert!(close(b, 0.6, 1e-12), "{b}");
        assert!(close(se.unwrap(), (3.2f64 / 2.0 / 5.0).sqrt(), 1e-12));
    }

    #[test]
    fn a_slope_needs_three_points_and_a_varying_x() {
        let mut f = SlopeFit::default();
        f.push(1.0, 1.0);
        f.push(2.0, 2.0);
        assert!(f.solve().is_none());
        let mut g = SlopeFit::default();
        for y in [1.0, 2.0, 3.0] {
            g.push(5.0, y);
        }
        assert!(g.solve().is_none());
    }

    /// Rows of y = 2 + 3 x1 - x2 with weights, and an unused third column.
    fn known_system() -> Normal<3> {
        let mut n = Normal::<3>::default();
        for (k, (x1, x2)) in [(0.0, 1.0), (1.0, 0.0), (2.0, 5.0), (3.0, 1.0), (-1.0, 2.0)]
            .into_iter()
            .enumerate()
        {
            n.push([1.0, x1, x2], 2.0 + 3.0 * x1 - x2, 1.0 + k as f64);
        }
        n
    }

    #[test]
    fn the_normal_equations_give_back_a_known_solution() {
        let n = known_system();
        let s = n.solve(&[0, 1, 2]).unwrap();
        for (got, want) in s.beta.iter().zip([2.0, 3.0, -1.0]) {
            assert!(close(*got, want, 1e-12), "{got} vs {want}");
        }
        assert!(n.residual(&[0, 1, 2], s.beta.as_slice()) < 1e-9);
        assert_eq!(n.rows, 5);
    }

    #[test]
    fn the_inverse_times_the_matrix_is_the_identity() {
        let n = known_system();
        let s = n.solve(&[0, 1, 2]).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| s.cov[(i, k)] * n.a[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((p - want).abs() < 1e-12, "({i},{j}) {p}");
            }
        }
    }

    #[test]
    fn a_sub_system_solves_only_its_columns_in_their_order() {
        // y = 4 x exactly, with a constant column left out.
        let mut n = Normal::<2>::default();
        for x in [1.0, 2.0, 3.0] {
            n.push([1.0, x], 4.0 * x, 1.0);
        }
        let s = n.solve(&[1]).unwrap();
        assert_eq!(s.beta.len(), 1);
        assert!(close(s.beta[0], 4.0, 1e-12));
        let both = n.solve(&[1, 0]).unwrap();
        assert!(close(both.beta[0], 4.0, 1e-12) && both.beta[1].abs() < 1e-12);
    }

    #[test]
    fn a_collinear_column_has_no_independence_and_a_free_one_all() {
        let mut n = Normal::<3>::default();
        for x in [1.0, 2.0, 3.0, 4.0] {
            // Column 2 is twice column 1; column 0 is the constant.
            n.push([1.0, x, 2.0 * x], x, 1.0);
        }
        assert!(n.independence(&[1], 2) < 1e-9);
        assert_eq!(n.independence(&[], 2), 1.0);
        assert!(n.independence(&[0], 1) > 0.1 && n.independence(&[0], 1) < 1.0);
        assert!(n.solve(&[1, 2]).is_none() || n.independence(&[1], 2) < 1e-9);
    }

    #[test]
    fn an_empty_column_has_no_independence() {
        let mut n = Normal::<2>::default();
        n.push([1.0, 0.0], 1.0, 1.0);
        assert_eq!(n.independence(&[0], 1), 0.0);
    }
}
