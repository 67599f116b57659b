//! Segmentation scores (ours beside the seed's): purity, misclassification after Hungarian
//! matching, adjusted Rand index, parts found, and the main body's precision and recall.

use crate::matching::{PartMatching, match_parts};
use asfm_types::{GroundTruth, PointIdx, Segmentation};

/// The points of every segment, in increasing order (one pass over the labels).
pub fn groups(seg: &Segmentation) -> Vec<Vec<PointIdx>> {
    let n = seg
        .labels
        .iter()
        .flatten()
        .map(|s| s + 1)
        .max()
        .unwrap_or(0)
        .max(seg.segments);
    let mut out = vec![Vec::new(); n];
    for (p, l) in seg.labels.iter().enumerate() {
        if let Some(s) = l {
            out[*s].push(p);
        }
    }
    out
}

/// Purity: Σ over segments of the size of its largest true part ÷ the number of labelled
/// points. 1 when no segment mixes parts (an over-segmentation is still pure). `None` when no
/// point is labelled.
pub fn purity(seg: &Segmentation, truth: &GroundTruth) -> Option<f64> {
    let m = match_parts(&groups(seg), truth);
    let labelled: usize = m.shared.iter().map(|r| r.iter().sum::<usize>()).sum();
    if labelled == 0 {
        return None;
    }
    let best: usize = m
        .shared
        .iter()
        .map(|r| r.iter().copied().max().unwrap_or(0))
        .sum();
    Some(best as f64 / labelled as f64)
}

/// n choose 2 as f64.
fn c2(n: usize) -> f64 {
    let n = n as f64;
    n * (n - 1.0) / 2.0
}

/// Adjusted Rand index (Hubert & Arabie) of two labellings of the same items, from their
/// contingency table: `(Σ C(n_ij,2) − E) / (½(Σ C(a_i,2) + Σ C(b_j,2)) − E)` with
/// `E = Σ C(a_i,2) Σ C(b_j,2) / C(n,2)`. 1 for identical partitions, about 0 for chance.
/// When the denominator vanishes (both trivial), 1 if the partitions agree, else 0.
pub fn adjusted_rand_index(a: &[usize], b: &[usize]) -> f64 {
    let n = a.len().min(b.len());
    let na = a.iter().take(n).map(|x| x + 1).max().unwrap_or(0);
    let nb = b.iter().take(n).map(|x| x + 1).max().unwrap_or(0);
    let mut table = vec![0usize; na * nb];
    let mut rows = vec![0usize; na];
    let mut cols = vec![0usize; nb];
    for i in 0..n {
        table[a[i] * nb + b[i]] += 1;
        rows[a[i]] += 1;
        cols[b[i]] += 1;
    }
    let index: f64 = table.iter().map(|&x| c2(x)).sum();
    let sa: f64 = rows.iter().map(|&x| c2(x)).sum();
    let sb: f64 = cols.iter().map(|&x| c2(x)).sum();
    let total = c2(n);
    if total <= 0.0 {
        return 1.0;
    }
    let expected = sa * sb / total;
    let max = 0.5 * (sa + sb);
    if (max - expected).abs() < 1e-12 {
        return if (index - max).abs() < 1e-12 {
            1.0
        } else {
            0.0
        };
    }
    (index - expected) / (max - expected)
}

/// All segmentation scores of one segmentation against the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentationScores {
    /// Number of labelled points.
    pub points: usize,
    /// Fraction of labelled points outside the true part their segment is matched to
    /// (points of unmatched segments count as misclassified).
    pub misclassification: f64,
    /// Adjusted Rand index over the labelled points.
    pub ari: f64,
    /// Non-empty segments.
    pub parts_found: usize,
    /// The truth's effective parts.
    pub parts_truth: usize,
    /// Fraction of the found main body's points that are on the true root part (`None` when
    /// no main body was found).
    pub main_body_precision: Option<f64>,
    /// Fraction of the true root part's seen points that the found main body holds.
    pub main_body_recall: Option<f64>,
    /// The matching used.
    pub matching: PartMatching,
}

/// Scores `seg` against the truth. `seen[p]` says whether point `p` was seen at all (the
/// main body's recall counts only seen root points; pass all `true` to count every point).
pub fn scores(seg: &Segmentation, truth: &GroundTruth, seen: &[bool]) -> SegmentationScores {
    let g = groups(seg);
    let matching = match_parts(&g, truth);
    let mut found_labels = Vec::new();
    let mut true_labels = Vec::new();
    let mut wrong = 0usize;
    for (p, l) in seg.labels.iter().enumerate() {
        let (Some(s), Some(&t)) = (l, truth.point_part.get(p)) else {
            continue;
        };
        found_labels.push(*s);
        true_labels.push(t);
        if matching.found_to_truth.get(*s).copied().flatten() != Some(t) {
            wrong += 1;
        }
    }
    let points = found_labels.len();
    let root = truth.root_part;
    let main = seg
        .main_body
        .or_else(|| matching.truth_to_found.get(root).copied().flatten());
    let (precision, recall) = match main {
        Some(mb) if mb < g.len() => {
            let members = &g[mb];
            let on_root = members
                .iter()
                .filter(|&&p| truth.point_part.get(p) == Some(&root))
                .count();
            let root_seen = (0..truth.points())
                .filter(|&p| truth.point_part[p] == root && seen.get(p).copied().unwrap_or(true))
                .count();
            let found_seen = members
                .iter()
                .filter(|&&p| {
                    truth.point_part.get(p) == Some(&root) && seen.get(p).copied().unwrap_or(true)
                })
                .count();
            (
                (!members.is_empty()).then(|| on_root as f64 / members.len() as f64),
                (root_seen > 0).then(|| found_seen as f64 / root_seen as f64),
            )
        }
        _ => (None, None),
    };
    SegmentationScores {
        points,
        misclassification: if points > 0 {
            wrong as f64 / points as f64
        } else {
            0.0
        },
        ari: adjusted_rand_index(&found_labels, &true_labels),
        parts_found: g.iter().filter(|m| !m.is_empty()).count(),
        parts_truth: truth.parts.len(),
        main_body_precision: precision,
        main_body_recall: recall,
        matching,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ari_of_a_split_cluster_is_four_sevenths() {
        // Hand computation: table n = {(0,0):2, (1,1):1, (1,2):1}; Σ C(nij,2) = 1,
        // Σ C(a,2) = 2, Σ C(b,2) = 1, C(4,2) = 6, E = 1/3, max = 3/2: (2/3)/(7/6) = 4/7.
        let ari = adjusted_rand_index(&[0, 0, 1, 1], &[0, 0, 1, 2]);
        assert!((ari - 4.0 / 7.0).abs() < 1e-12, "ari {ari}");
        assert_eq!(adjusted_rand_index(&[0, 0, 1, 1], &[5, 5, 2, 2]), 1.0);
    }
}
