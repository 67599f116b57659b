//! Matching found parts to the truth's parts: a maximum-weight assignment (Hungarian /
//! Kuhn-Munkres, from the `pathfinding` crate) on the number of shared points.
//!
//! Every metric that compares a found part or joint with a true one goes through
//! [`match_parts`], so that all of them agree on which found part is which true part. A found
//! part sharing no point with its assigned true part counts as unmatched.

use asfm_types::{GroundTruth, PartIdx, PointIdx};
use pathfinding::prelude::{Matrix, kuhn_munkres};

/// The result of matching found parts (any grouping of points) to the truth's parts.
#[derive(Debug, Clone, PartialEq)]
pub struct PartMatching {
    /// For every found part, the true part it is matched to (`None`: unmatched).
    pub found_to_truth: Vec<Option<PartIdx>>,
    /// For every true part, the found part matched to it (`None`: unmatched).
    pub truth_to_found: Vec<Option<usize>>,
    /// `shared[found][truth]`: number of points the two have in common.
    pub shared: Vec<Vec<usize>>,
}

impl PartMatching {
    /// Number of matched pairs.
    pub fn matched(&self) -> usize {
        self.found_to_truth.iter().flatten().count()
    }

    /// Found parts with no true counterpart.
    pub fn unmatched_found(&self) -> Vec<usize> {
        (0..self.found_to_truth.len())
            .filter(|&i| self.found_to_truth[i].is_none())
            .collect()
    }

    /// True parts with no found counterpart.
    pub fn unmatched_truth(&self) -> Vec<PartIdx> {
        (0..self.truth_to_found.len())
            .filter(|&i| self.truth_to_found[i].is_none())
            .collect()
    }
}

/// Maximum-weight one-to-one assignment of rows to columns of a non-negative integer weight
/// matrix (`weights[row][col]`). Pairs of weight 0 are left unassigned. Works for any shape
/// (the smaller side is assigned fully by Kuhn-Munkres, then zero-weight pairs dropped).
pub fn assign_max(weights: &[Vec<usize>], columns: usize) -> Vec<Option<usize>> {
    let rows = weights.len();
    if rows == 0 || columns == 0 {
        return vec![None; rows];
    }
    let w = |r: usize, c: usize| weights[r].get(c).copied().unwrap_or(0) as i64;
    let mut out = vec![None; rows];
    if rows <= columns {
        let m = Matrix::from_fn(rows, columns, |(r, c)| w(r, c));
        let (_, cols) = kuhn_munkres(&m);
        for (r, &c) in cols.iter().enumerate() {
            if w(r, c) > 0 {
                out[r] = Some(c);
            }
        }
    } else {
        let m = Matrix::from_fn(columns, rows, |(c, r)| w(r, c));
        let (_, rows_of_col) = kuhn_munkres(&m);
        for (c, &r) in rows_of_col.iter().enumerate() {
            if w(r, c) > 0 {
                out[r] = Some(c);
            }
        }
    }
    out
}

/// Matches found parts (each a list of points) to the truth's effective parts by the number of
/// shared points. Points outside the truth's range are ignored.
pub fn match_parts(found: &[Vec<PointIdx>], truth: &GroundTruth) -> PartMatching {
    let nt = truth.parts.len();
    let shared: Vec<Vec<usize>> = found
        .iter()
        .map(|pts| {
            let mut row = vec![0usize; nt];
            for &p in pts {
                if let Some(&t) = truth.point_part.get(p)
                    && t < nt
                {
                    row[t] += 1;
                }
            }
            row
        })
        .collect();
    let found_to_truth = assign_max(&shared, nt);
    let mut truth_to_found = vec![None; nt];
    for (f, t) in found_to_truth.iter().enumerate() {
        if let Some(t) = t {
            truth_to_found[*t] = Some(f);
        }
    }
    PartMatching {
        found_to_truth,
        truth_to_found,
        shared,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignment_maximizes_total_weight_not_greedy() {
        // Greedy would take (0,0)=5 then (1,1)=1: total 6; the optimum is (0,1)+(1,0) = 4+4.
        let w = vec![vec![5, 4], vec![4, 1]];
        assert_eq!(assign_max(&w, 2), vec![Some(1), Some(0)]);
    }

    #[test]
    fn more_rows_than_columns_leaves_the_weakest_row_unmatched() {
        let w = vec![vec![3], vec![7], vec![1]];
        assert_eq!(assign_max(&w, 1), vec![None, Some(0), None]);
    }

    #[test]
    fn zero_weight_pairs_are_unmatched() {
        let w = vec![vec![0, 0], vec![0, 2]];
        assert_eq!(assign_max(&w, 2), vec![None, Some(1)]);
        assert_eq!(assign_max(&[], 3), Vec::<Option<usize>>::new());
        assert_eq!(assign_max(&[vec![]], 0), vec![None]);
    }
}
