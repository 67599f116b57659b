//! Multibody factorization (Costeira-Kanade): the shape interaction matrix and grouping.
//!
//! For N independently moving bodies the unregistered 2F × P matrix `W` has rank
//! `r = Σ r_k` (≤ 4 per body). With `W = U Σ Vᵀ` truncated to rank r, the shape interaction
//! matrix `Q = V_r V_rᵀ` (P × P) is zero between points of different bodies (seed 000 sec. 2):
//! it is invariant to the order of the points and to the motion, so permuting its rows and
//! columns makes it block diagonal. We group by the connected components of the graph
//! `|Q_ij| > τ · max |Q|` (exact on noise-free data; with noise, use the segment stage).

use crate::Error;
use crate::linalg::{numerical_rank, thin_svd};
use nalgebra::DMatrix;

/// Result of the multibody analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct MultibodyReport {
    /// All singular values of W.
    pub singular_values: Vec<f64>,
    /// The total rank r used for Q.
    pub rank: usize,
    /// The shape interaction matrix `Q = V_r V_rᵀ` (P × P).
    pub q: DMatrix<f64>,
    /// The groups (point columns, increasing), ordered by their smallest column.
    pub groups: Vec<Vec<usize>>,
    /// Numerical rank of each group's columns of W.
    pub group_ranks: Vec<usize>,
    /// Group of every column.
    pub labels: Vec<usize>,
}

/// Parameters of [`multibody`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultibodyParams {
    /// The total rank r; `None` estimates it as the number of `σ_i > rank_tol · σ_1`.
    pub rank: Option<usize>,
    /// Relative singular value threshold for ranks (default 1e-8).
    pub rank_tol: f64,
    /// Relative threshold τ on `|Q_ij|` for an edge (default 1e-6).
    pub q_threshold: f64,
}

impl Default for MultibodyParams {
    fn default() -> Self {
        Self {
            rank: None,
            rank_tol: 1e-8,
            q_threshold: 1e-6,
        }
    }
}

/// The shape interaction matrix of a full 2F × P matrix for a total rank.
pub fn shape_interaction(w: &DMatrix<f64>, rank: usize) -> Result<DMatrix<f64>, Error> {
    let svd = thin_svd(w)?;
    if rank == 0 || rank > svd.s.len() {
        return Err(Error::BadInput(format!(
            "rank {rank} is not in 1..={}",
            svd.s.len()
        )));
    }
    let v = svd.v.columns(0, rank);
    Ok(v * v.transpose())
}

/// Shape interaction matrix, grouping and the rank of every body.
pub fn multibody(w: &DMatrix<f64>, params: &MultibodyParams) -> Result<MultibodyReport, Error> {
    let p = w.ncols();
    if p == 0 || w.nrows() == 0 {
        return Err(Error::BadInput("empty measurement matrix".into()));
    }
    let svd = thin_svd(w)?;
    let rank = match params.rank {
        Some(r) if r >= 1 && r <= svd.s.len() => r,
        Some(r) => {
            return Err(Error::BadInput(format!(
                "rank {r} is not in 1..={}",
                svd.s.len()
            )));
        }
        None => numerical_rank(&svd.s, params.rank_tol),
    };
    if rank == 0 {
        return Err(Error::Degenerate("the measurement matrix is zero".into()));
    }
    let v = svd.v.columns(0, rank);
    let q = v * v.transpose();
    let qmax = q.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let thr = params.q_threshold * qmax;
    // connected components by union-find, deterministic
    let mut parent: Vec<usize> = (0..p).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for i in 0..p {
        for j in (i + 1)..p {
            if q[(i, j)].abs() > thr {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let mut labels = vec![usize::MAX; p];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut root_to_group = std::collections::BTreeMap::new();
    for i in 0..p {
        let r = find(&mut parent, i);
        let g = *root_to_group.entry(r).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(i);
        labels[i] = g;
    }
    let mut group_ranks = Vec::with_capacity(groups.len());
    for g in &groups {
        let sub = DMatrix::from_fn(w.nrows(), g.len(), |r, c| w[(r, g[c])]);
        let s = thin_svd(&sub)?.s;
        group_ranks.push(numerical_rank(&s, params.rank_tol));
    }
    Ok(MultibodyReport {
        singular_values: svd.s,
        rank,
        q,
        groups,
        group_ranks,
        labels,
    })
}
