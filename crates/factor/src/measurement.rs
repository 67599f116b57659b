//! Measurement matrices: a dense matrix with a mask of observed entries, and the stacking of
//! F × P tracks into the 2F × P matrix of the factorization literature.

use crate::Error;
use asfm_types::TrajectoryMatrix;
use nalgebra::DMatrix;

/// How the u and v rows of a 2F × P measurement matrix are ordered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Row `2f` is u of frame f, row `2f + 1` its v (our default everywhere in this crate).
    #[default]
    Interleaved,
    /// Rows `0..F` are the u of all frames, then rows `F..2F` the v (seed 000 eq. 1).
    Stacked,
}

/// A dense `rows × cols` matrix and the mask of its observed entries. Unobserved entries hold
/// 0 and are never read.
#[derive(Debug, Clone, PartialEq)]
pub struct MatrixWithMask {
    /// The values (unobserved entries are 0).
    pub values: DMatrix<f64>,
    /// `true` where the entry is observed.
    pub mask: DMatrix<bool>,
}

impl MatrixWithMask {
    /// A fully observed matrix.
    pub fn full(values: DMatrix<f64>) -> Self {
        let mask = DMatrix::from_element(values.nrows(), values.ncols(), true);
        Self { values, mask }
    }

    /// From a dense matrix in which NaN marks a missing entry (the loader-free form the CLI
    /// passes). Infinite entries are an error.
    pub fn from_nan(dense: &DMatrix<f64>) -> Result<Self, Error> {
        let mut values = dense.clone();
        let mut mask = DMatrix::from_element(dense.nrows(), dense.ncols(), true);
        for j in 0..dense.ncols() {
            for i in 0..dense.nrows() {
                let x = dense[(i, j)];
                if x.is_nan() {
                    mask[(i, j)] = false;
                    values[(i, j)] = 0.0;
                } else if !x.is_finite() {
                    return Err(Error::BadInput(format!(
                        "entry ({i}, {j}) is infinite; use NaN for a missing entry"
                    )));
                }
            }
        }
        Ok(Self { values, mask })
    }

    /// From row-major rows with `None` for missing entries; all rows must have equal length.
    pub fn from_rows(rows: &[Vec<Option<f64>>]) -> Result<Self, Error> {
        let m = rows.len();
        let n = rows.first().map_or(0, |r| r.len());
        if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
            return Err(Error::BadInput(format!(
                "row {i} has {} entries, row 0 has {n}",
                r.len()
            )));
        }
        let dense = DMatrix::from_fn(m, n, |i, j| rows[i][j].unwrap_or(f64::NAN));
        Self::from_nan(&dense)
    }

    /// The 2F × P matrix of a trajectory matrix (only the given point columns), in `layout`.
    pub fn from_tracks(tracks: &TrajectoryMatrix, points: &[usize], layout: Layout) -> Self {
        let f_count = tracks.frames();
        let mut values = DMatrix::zeros(2 * f_count, points.len());
        let mut mask = DMatrix::from_element(2 * f_count, points.len(), false);
        for f in 0..f_count {
            let (ru, rv) = row_pair(layout, f_count, f);
            for (j, &p) in points.iter().enumerate() {
                if let Some(uv) = tracks.get(f, p) {
                    values[(ru, j)] = uv[0];
                    values[(rv, j)] = uv[1];
                    mask[(ru, j)] = true;
                    mask[(rv, j)] = true;
                }
            }
        }
        Self { values, mask }
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.values.nrows()
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.values.ncols()
    }

    /// Number of observed entries.
    pub fn observed(&self) -> usize {
        self.mask.iter().filter(|m| **m).count()
    }

    /// Whether every entry is observed.
    pub fn is_full(&self) -> bool {
        self.mask.iter().all(|m| *m)
    }

    /// Checks the values are finite where observed and that the mask has the values' shape.
    pub fn check(&self) -> Result<(), Error> {
        if self.mask.shape() != self.values.shape() {
            return Err(Error::BadInput(format!(
                "mask is {:?} but values are {:?}",
                self.mask.shape(),
                self.values.shape()
            )));
        }
        for j in 0..self.ncols() {
            for i in 0..self.nrows() {
                if self.mask[(i, j)] && !self.values[(i, j)].is_finite() {
                    return Err(Error::BadInput(format!(
                        "observed entry ({i}, {j}) is not finite"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Converts to the interleaved layout when stored `Stacked` (a row permutation).
    pub fn to_interleaved(&self, layout: Layout) -> Result<Self, Error> {
        match layout {
            Layout::Interleaved => Ok(self.clone()),
            Layout::Stacked => {
                let m = self.nrows();
                if !m.is_multiple_of(2) {
                    return Err(Error::BadInput(format!(
                        "a stacked u/v matrix needs an even number of rows, has {m}"
                    )));
                }
                let f = m / 2;
                let src = |i: usize| {
                    if i.is_multiple_of(2) {
                        i / 2
                    } else {
                        f + i / 2
                    }
                };
                Ok(Self {
                    values: DMatrix::from_fn(m, self.ncols(), |i, j| self.values[(src(i), j)]),
                    mask: DMatrix::from_fn(m, self.ncols(), |i, j| self.mask[(src(i), j)]),
                })
            }
        }
    }
}

/// The (u row, v row) of frame `f` among `frames` frames in `layout`.
pub fn row_pair(layout: Layout, frames: usize, f: usize) -> (usize, usize) {
    match layout {
        Layout::Interleaved => (2 * f, 2 * f + 1),
        Layout::Stacked => (f, frames + f),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_marks_missing_and_infinity_is_refused() {
        let d = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 3.0, 4.0]);
        let m = MatrixWithMask::from_nan(&d).unwrap();
        assert_eq!(m.observed(), 3);
        assert!(!m.mask[(0, 1)]);
        let bad = DMatrix::from_row_slice(1, 2, &[1.0, f64::INFINITY]);
        assert!(MatrixWithMask::from_nan(&bad).is_err());
    }

    #[test]
    fn stacked_rows_become_interleaved() {
        let d = DMatrix::from_row_slice(4, 1, &[10.0, 11.0, 20.0, 21.0]); // u0 u1 v0 v1
        let m = MatrixWithMask::full(d)
            .to_interleaved(Layout::Stacked)
            .unwrap();
        assert_eq!(m.values.as_slice(), &[10.0, 20.0, 11.0, 21.0]);
    }
}
