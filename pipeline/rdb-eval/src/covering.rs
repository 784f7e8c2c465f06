//! Which of a sampler's draws a forecast keeps when it draws more than it
//! delivers.

use crate::metrics::dist;

/// The mean distance between two paths' positions over their steps.
fn apart(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(p, q)| dist(*p, *q)).sum();
    sum / a.len().max(1) as f64
}

/// The indices of `keep` of `paths` that cover all of them best, in the
/// order chosen: the first path, then one at a time the path that most
/// lowers the summed distance ([`apart`]) from every path to its nearest
/// chosen one (the greedy build of k-medoids). If the truth is like one
/// more draw, that sum is what the kept paths' best-of-K error estimates,
/// so fewer paths score nearly as well as all of them; random draws of
/// the same number cluster where the sampler is densest. The first path
/// stays first so that a forecast's one stochastic rollout is still a
/// plain draw. Every index, in order, when `keep >= paths.len()`; ties go
/// to the earlier path, so the choice is deterministic.
pub fn covering(paths: &[Vec<[f64; 2]>], keep: usize) -> Vec<usize> {
    let n = paths.len();
    if keep >= n {
        return (0..n).collect();
    }
    if keep == 0 {
        return Vec::new();
    }
    let mut d = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let x = apart(&paths[i], &paths[j]);
            d[i * n + j] = x;
            d[j * n + i] = x;
        }
    }
    let mut chosen = vec![0];
    let mut taken = vec![false; n];
    taken[0] = true;
    // Each path's distance to its nearest chosen path.
    let mut nearest: Vec<f64> = d[..n].to_vec();
    while chosen.len() < keep {
        let gain = |c: usize| -> f64 {
            let row = &d[c * n..(c + 1) * n];
            nearest
                .iter()
                .zip(row)
                .map(|(&m, &x)| (m - x).max(0.0))
                .sum()
        };
        let mut best = (usize::MAX, f64::NEG_INFINITY);
        for c in (0..n).filter(|&c| !taken[c]) {
            let g = gain(c);
            if g > best.1 {
                best = (c, g);
            }
        }
        let c = best.0;
        chosen.push(c);
        taken[c] = true;
        for (m, &x) in nearest.iter_mut().zip(&d[c * n..(c + 1) * n]) {
            *m = m.min(x);
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-step path that ends at `end`, from the origin.
    fn path(end: [f64; 2]) -> Vec<[f64; 2]> {
        vec![[end[0] / 2.0, end[1] / 2.0], end]
    }

    #[test]
    fn keeps_the_first_draw_first_and_every_draw_when_it_may() {
        let paths: Vec<_> = (0..5).map(|i| path([i as f64, 0.0])).collect();
        assert_eq!(covering(&paths, 5), vec![0, 1, 2, 3, 4]);
        assert_eq!(covering(&paths, 9), vec![0, 1, 2, 3, 4]);
        assert_eq!(covering(&paths, 0), Vec::<usize>::new());
        let three = covering(&paths, 3);
        assert_eq!(three[0], 0);
        assert_eq!(three.len(), 3);
        let mut distinct = three.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), 3);
    }

    #[test]
    fn covers_a_rare_mode_that_the_first_draws_miss() {
        // Eighteen draws turn left, two turn right (the last two): the first
        // four drawn all turn left; the four kept include a right turn.
        let mut paths: Vec<_> = (0..18)
            .map(|i| path([1.0, 1.0 + 0.01 * i as f64]))
            .collect();
        paths.extend([path([1.0, -1.0]), path([1.0, -1.02])]);
        let kept = covering(&paths, 4);
        assert!(kept.iter().any(|&i| i >= 18), "{kept:?}");
        // So the nearest kept path to a right turn is far closer than the
        // nearest of the first four.
        let truth = path([1.0, -1.01]);
        let best = |idx: &[usize]| {
            idx.iter()
                .map(|&i| apart(&paths[i], &truth))
                .fold(f64::INFINITY, f64::min)
        };
        assert!(best(&kept) < 0.05 && best(&[0, 1, 2, 3]) > 1.0);
    }

    #[test]
    fn the_same_draws_give_the_same_choice() {
        let paths: Vec<_> = (0..30)
            .map(|i| path([(i as f64 * 0.7).sin(), (i as f64 * 1.3).cos()]))
            .collect();
        assert_eq!(covering(&paths, 7), covering(&paths, 7));
    }
}
