//! The NMS's visiting order.

/// Fills `order` with the candidates scoring at least `min_score`, by score from high to low and by index among
/// equal scores: a counting sort (scores are at most the number of candidates), linear in their number.
pub(crate) fn order_by_score(
    counts: &[u32],
    min_score: u32,
    hist: &mut Vec<u32>,
    order: &mut Vec<u32>,
) {
    order.clear();
    let top = counts.iter().copied().max().unwrap_or(0);
    if top < min_score {
        return;
    }
    // Bucket k holds score `top - k`; `hist[k]` becomes the bucket's start.
    let buckets = (top - min_score) as usize + 1;
    hist.clear();
    hist.resize(buckets + 1, 0);
    for &c in counts {
        if c >= min_score {
            hist[(top - c) as usize + 1] += 1;
        }
    }
    for k in 0..buckets {
        hist[k + 1] += hist[k];
    }
    order.resize(hist[buckets] as usize, 0);
    for (i, &c) in counts.iter().enumerate() {
        if c >= min_score {
            let k = (top - c) as usize;
            order[hist[k] as usize] = i as u32;
            hist[k] += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn counting_order_matches_a_comparison_sort(counts in proptest::collection::vec(0u32..40, 0..300),
                                                    min_score in 0u32..12) {
            let (mut hist, mut order) = (Vec::new(), Vec::new());
            order_by_score(&counts, min_score, &mut hist, &mut order);
            let mut want: Vec<u32> = (0..counts.len() as u32).filter(|&i| counts[i as usize] >= min_score).collect();
            want.sort_by(|&a, &b| counts[b as usize].cmp(&counts[a as usize]).then(a.cmp(&b)));
            prop_assert_eq!(order, want);
        }
    }
}
