//! The statistics of a results table, as Agarwal et al. (2021), "Deep RL at the Edge of the
//! Statistical Precipice", define them: the interquartile mean (IQM), percentile confidence
//! intervals from a stratified bootstrap (runs resampled within each task), the probability of
//! improvement and performance profiles; beside them the papers' mean ± 2 standard deviations.
//!
//! A score table is one `Vec<f64>` of run scores per task; tasks may have different run counts.
//! Every resampling draws from a seeded ChaCha stream, so a report is reproducible.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mean of the values, NaN for none.
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (n − 1 in the denominator); 0 for a single value.
pub fn std_dev(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// Mean after removing `floor(fraction · n)` values from each end of the sorted values
/// (`scipy.stats.trim_mean`, which rliable's IQM calls with 0.25).
pub fn trimmed_mean(xs: &[f64], fraction: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = (fraction * v.len() as f64).floor() as usize;
    mean(&v[cut..v.len() - cut])
}

/// Interquartile mean: the mean of the middle 50% of the values (every task's runs pooled).
pub fn iqm(xs: &[f64]) -> f64 {
    trimmed_mean(xs, 0.25)
}

/// IQM of a score table: the runs of every task pooled, as rliable's aggregate IQM.
pub fn iqm_table(table: &[Vec<f64>]) -> f64 {
    iqm(&table.iter().flatten().copied().collect::<Vec<_>>())
}

/// A point estimate with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub point: f64,
    pub low: f64,
    pub high: f64,
}

/// Bootstrap settings: resamples, confidence level and the seed of the resampling stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bootstrap {
    pub resamples: usize,
    /// Two-sided confidence level, 0.95 for a 95% interval.
    pub confidence: f64,
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Self {
        Bootstrap {
            resamples: 5_000,
            confidence: 0.95,
            seed: 0,
        }
    }
}

/// The `q`-quantile of sorted values, linearly interpolated (numpy's default, which rliable's
/// percentile intervals use).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// One stratified resample: each task's runs drawn with replacement, as many as it has.
fn resample(table: &[Vec<f64>], rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    table
        .iter()
        .map(|runs| {
            (0..runs.len())
                .map(|_| runs[rng.random_range(0..runs.len())])
                .collect()
        })
        .collect()
}

/// Percentile interval of `statistic` over stratified bootstrap resamples of `tables` (several
/// tables are resampled independently: one per agent for a comparison). `point` is the
/// statistic of the data itself.
pub fn stratified_interval(
    tables: &[&[Vec<f64>]],
    b: Bootstrap,
    statistic: impl Fn(&[Vec<Vec<f64>>]) -> f64,
) -> Interval {
    let data: Vec<Vec<Vec<f64>>> = tables.iter().map(|t| t.to_vec()).collect();
    let point = statistic(&data);
    let mut rng = ChaCha8Rng::seed_from_u64(b.seed);
    let mut stats: Vec<f64> = (0..b.resamples)
        .map(|_| {
            let draw: Vec<Vec<Vec<f64>>> = tables.iter().map(|t| resample(t, &mut rng)).collect();
            statistic(&draw)
        })
        .filter(|s| s.is_finite())
        .collect();
    stats.sort_by(f64::total_cmp);
    let tail = (1.0 - b.confidence) / 2.0;
    Interval {
        point,
        low: quantile_sorted(&stats, tail),
        high: quantile_sorted(&stats, 1.0 - tail),
    }
}

/// IQM of one table with its stratified-bootstrap interval.
pub fn iqm_interval(table: &[Vec<f64>], b: Bootstrap) -> Interval {
    stratified_interval(&[table], b, |t| iqm_table(&t[0]))
}

/// P(X > Y) on one task: the chance that a random run of X scores above a random run of Y,
/// ties counting one half (the Mann–Whitney U statistic over n·m).
pub fn prob_greater(x: &[f64], y: &[f64]) -> f64 {
    if x.is_empty() || y.is_empty() {
        return f64::NAN;
    }
    let mut wins = 0.0;
    for a in x {
        for b in y {
            wins += if a > b {
                1.0
            } else if a == b {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (x.len() * y.len()) as f64
}

/// Probability of improvement of X over Y: P(X > Y) averaged over the tasks both have.
pub fn prob_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    let per_task: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| prob_greater(a, b))
        .filter(|p| p.is_finite())
        .collect();
    mean(&per_task)
}

/// [`prob_improvement`] with its interval (X's and Y's runs resampled independently per task).
pub fn prob_improvement_interval(x: &[Vec<f64>], y: &[Vec<f64>], b: Bootstrap) -> Interval {
    stratified_interval(&[x, y], b, |t| prob_improvement(&t[0], &t[1]))
}

/// Fraction of all runs (every task pooled) whose score exceeds `tau`.
pub fn fraction_above(table: &[Vec<f64>], tau: f64) -> f64 {
    let all: Vec<f64> = table.iter().flatten().copied().collect();
    if all.is_empty() {
        return f64::NAN;
    }
    all.iter().filter(|&&s| s > tau).count() as f64 / all.len() as f64
}

/// A performance profile: at each threshold τ, the fraction of runs scoring above τ with its
/// stratified-bootstrap interval.
pub fn performance_profile(table: &[Vec<f64>], taus: &[f64], b: Bootstrap) -> Vec<(f64, Interval)> {
    taus.iter()
        .map(|&tau| {
            (
                tau,
                stratified_interval(&[table], b, |t| fraction_above(&t[0], tau)),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    /// Values worked out by hand: sorted 1 2 3 4 5 6 7 8 → drop 2 each end → mean(3 4 5 6) = 4.5;
    /// five values drop one each end; three values drop none (floor(0.75) = 0), as scipy does.
    #[test]
    fn iqm_matches_hand_computed_values() {
        assert_eq!(iqm(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]), 4.5);
        assert_eq!(iqm(&[100.0, 0.0, 10.0, 20.0, 30.0]), 20.0);
        assert_eq!(iqm(&[0.0, 30.0, 90.0]), 40.0);
        assert_eq!(iqm(&[10.0, 0.0, 40.0, 100.0]), 25.0);
        // A table pools its tasks: [0, 10, 20] and [50, 60, 70, 80, 90] → 8 runs, drop 2 each end.
        assert_eq!(
            iqm_table(&[vec![0.0, 10.0, 20.0], vec![50.0, 60.0, 70.0, 80.0, 90.0]]),
            (20.0 + 50.0 + 60.0 + 70.0) / 4.0
        );
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn mean_and_sample_std_by_hand() {
        let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&xs), 5.0);
        // Sum of squared deviations 32 over n − 1 = 7.
        assert!((std_dev(&xs) - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(std_dev(&[3.0]), 0.0);
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&s, 0.0), 1.0);
        assert_eq!(quantile_sorted(&s, 1.0), 4.0);
        assert!((quantile_sorted(&s, 0.5) - 2.5).abs() < 1e-12);
        assert!((quantile_sorted(&s, 0.025) - 1.075).abs() < 1e-12);
    }

    #[test]
    fn probability_of_improvement_by_hand() {
        // Pairs (1,1) tie, (1,2) lost, (3,1) and (3,2) won: (0.5 + 0 + 1 + 1) / 4.
        assert_eq!(prob_greater(&[1.0, 3.0], &[1.0, 2.0]), 2.5 / 4.0);
        assert_eq!(prob_greater(&[5.0], &[1.0, 2.0]), 1.0);
        // Averaged over tasks: 1 on the first, 0 on the second.
        assert_eq!(
            prob_improvement(&[vec![9.0], vec![0.0]], &[vec![1.0], vec![5.0]]),
            0.5
        );
        let i =
            prob_improvement_interval(&[vec![9.0, 8.0]], &[vec![1.0, 2.0]], Bootstrap::default());
        assert_eq!(
            (i.point, i.low, i.high),
            (1.0, 1.0, 1.0),
            "X always above Y"
        );
    }

    #[test]
    fn bootstrap_is_reproducible_and_seed_dependent() {
        let t = vec![vec![0.1, 0.5, 0.9, 0.3, 0.7], vec![0.2, 0.4, 0.8]];
        let b = Bootstrap {
            resamples: 500,
            ..Default::default()
        };
        assert_eq!(iqm_interval(&t, b), iqm_interval(&t, b));
        assert_ne!(
            iqm_interval(&t, b),
            iqm_interval(&t, Bootstrap { seed: 1, ..b })
        );
        let i = iqm_interval(&t, b);
        assert!(i.low <= i.point && i.point <= i.high, "{i:?}");
    }

    /// On normal data with a known mean (the IQM of a symmetric distribution is its mean), the
    /// 95% interval covers the truth in about 95% of 300 independent tables of 3 tasks × 10 runs,
    /// and its width halves when the runs per task quadruple (1/√n).
    #[test]
    fn bootstrap_interval_covers_a_known_mean_at_its_level() {
        let normal = Normal::new(50.0, 10.0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let b = Bootstrap {
            resamples: 1_000,
            confidence: 0.95,
            seed: 3,
        };
        let table = |runs: usize, rng: &mut ChaCha8Rng| -> Vec<Vec<f64>> {
            (0..3)
                .map(|_| (0..runs).map(|_| normal.sample(rng)).collect())
                .collect()
        };
        let trials = 300;
        let mut covered = 0;
        let mut width_10 = 0.0;
        for _ in 0..trials {
            let i = iqm_interval(&table(10, &mut rng), b);
            covered += (i.low <= 50.0 && 50.0 <= i.high) as usize;
            width_10 += (i.high - i.low) / trials as f64;
        }
        let rate = covered as f64 / trials as f64;
        // Percentile bootstraps run a little narrow at small n; ±3.5 binomial σ around 0.93.
        assert!((0.88..=0.98).contains(&rate), "coverage {rate}");
        let mut width_40 = 0.0;
        for _ in 0..50 {
            let i = iqm_interval(&table(40, &mut rng), b);
            width_40 += (i.high - i.low) / 50.0;
        }
        let ratio = width_10 / width_40;
        assert!(
            (1.7..=2.3).contains(&ratio),
            "width ratio {ratio} (expected about 2)"
        );
    }

    #[test]
    fn performance_profile_is_a_falling_fraction() {
        let t = vec![vec![0.0, 20.0, 40.0, 60.0], vec![80.0, 100.0]];
        assert_eq!(fraction_above(&t, 50.0), 0.5);
        let p = performance_profile(
            &t,
            &[0.0, 50.0, 100.0],
            Bootstrap {
                resamples: 200,
                ..Default::default()
            },
        );
        let points: Vec<f64> = p.iter().map(|(_, i)| i.point).collect();
        assert_eq!(points, vec![5.0 / 6.0, 0.5, 0.0]);
    }
}
