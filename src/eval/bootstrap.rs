//! How sure a table is: the percentile bootstrap over images. Each resample draws as many images
//! as the dataset has, with replacement, and recomputes AP from the images' matches (made once,
//! [`Matched`]). Two models scored on the same images are compared on the same resamples (a paired
//! bootstrap), which is what tells a difference of 0.002 from noise on a 300-frame split.
//!
//! The draws come from the stateless hash of [`crate::rng`], so a seed gives the same intervals on
//! every machine.

use super::metrics::{mean_ap, ranked_curves, ApMethod, ImageResult, Matched};

/// A two-sided 95% percentile interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Interval {
    /// The 2.5th percentile.
    pub low: f64,
    /// The 97.5th percentile.
    pub high: f64,
}

/// The bootstrap of one model's AP50 and mAP50:95.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Spread {
    /// The number of resamples drawn.
    pub resamples: usize,
    /// The interval of AP at IoU 0.5.
    pub ap50: Interval,
    /// The interval of mAP over IoU 0.50:0.95.
    pub map50_95: Interval,
}

/// A model against a baseline on the same images: the differences (model minus baseline) on the
/// whole set, their intervals over paired resamples, and the share of resamples where the model's
/// mAP50:95 is at least the baseline's.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Difference {
    /// The number of paired resamples drawn.
    pub resamples: usize,
    /// The model's AP50 minus the baseline's, on the whole set.
    pub ap50: f64,
    /// The model's mAP50:95 minus the baseline's, on the whole set.
    pub map50_95: f64,
    /// The interval of the AP50 difference over the paired resamples.
    pub ap50_interval: Interval,
    /// The interval of the mAP50:95 difference over the paired resamples.
    pub map50_95_interval: Interval,
    /// The share of resamples (0-1) where the model's mAP50:95 is at least the baseline's.
    pub share_at_least: f64,
}

/// (AP50, mAP50:95) of the images `pick` lists (repeats allowed).
fn scores(matched: &[Matched], pick: &[usize], method: ApMethod) -> (f64, f64) {
    let ap = mean_ap(&ranked_curves(pick.iter().map(|&i| &matched[i])), method);
    (ap[0], ap.iter().sum::<f64>() / 10.0)
}

/// Resample `r`'s image indices: `n` draws from `0..n`.
fn draw(n: usize, r: usize, seed: u32) -> Vec<usize> {
    let key = crate::rng::mix(seed ^ 0x5bd1_e995) ^ crate::rng::mix(r as u32);
    (0..n).map(|k| (crate::rng::mix(key ^ crate::rng::mix(k as u32)) as usize) % n).collect()
}

/// The 2.5th and 97.5th percentiles (nearest rank) of `values`.
fn interval(mut values: Vec<f64>) -> Interval {
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values[((q * values.len() as f64).ceil() as usize).clamp(1, values.len()) - 1];
    Interval { low: at(0.025), high: at(0.975) }
}

/// Each resample's scores for every model in `sets` (all matched over the same images, in the
/// same order).
fn resampled(sets: &[Vec<Matched>], resamples: usize, seed: u32, method: ApMethod) -> Vec<Vec<(f64, f64)>> {
    let n = sets[0].len();
    (0..resamples)
        .map(|r| {
            let pick = draw(n, r, seed);
            sets.iter().map(|m| scores(m, &pick, method)).collect()
        })
        .collect()
}

/// The spread of model `k` over the resamples' scores.
fn spread_of(runs: &[Vec<(f64, f64)>], k: usize) -> Spread {
    Spread { resamples: runs.len(), ap50: interval(runs.iter().map(|s| s[k].0).collect()), map50_95: interval(runs.iter().map(|s| s[k].1).collect()) }
}

/// The intervals of one model's AP50 and mAP50:95, or `None` for no images or no resamples.
pub fn spread(images: &[ImageResult], resamples: usize, seed: u32, method: ApMethod) -> Option<Spread> {
    if images.is_empty() || resamples == 0 {
        return None;
    }
    let matched = vec![images.iter().map(Matched::new).collect()];
    Some(spread_of(&resampled(&matched, resamples, seed, method), 0))
}

/// Two models over the same resamples: each one's [`Spread`] (as [`spread`] gives it for the same
/// seed) and their [`Difference`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    /// The model's spread.
    pub model: Spread,
    /// The baseline's spread.
    pub baseline: Spread,
    /// Model minus baseline.
    pub difference: Difference,
}

/// `model` against `baseline` on the same images. `None` when the two do not cover the same
/// number of images, or there are no images or no resamples.
pub fn paired(model: &[ImageResult], baseline: &[ImageResult], resamples: usize, seed: u32, method: ApMethod) -> Option<Paired> {
    if model.len() != baseline.len() || model.is_empty() || resamples == 0 {
        return None;
    }
    let matched: Vec<Vec<Matched>> = [model, baseline].iter().map(|set| set.iter().map(Matched::new).collect()).collect();
    let all: Vec<usize> = (0..model.len()).collect();
    let (a, b) = (scores(&matched[0], &all, method), scores(&matched[1], &all, method));
    let runs = resampled(&matched, resamples, seed, method);
    let d50: Vec<f64> = runs.iter().map(|s| s[0].0 - s[1].0).collect();
    let dmap: Vec<f64> = runs.iter().map(|s| s[0].1 - s[1].1).collect();
    let share_at_least = dmap.iter().filter(|&&d| d >= 0.0).count() as f64 / resamples as f64;
    let difference =
        Difference { resamples, ap50: a.0 - b.0, map50_95: a.1 - b.1, ap50_interval: interval(d50), map50_95_interval: interval(dmap), share_at_least };
    Some(Paired { model: spread_of(&runs, 0), baseline: spread_of(&runs, 1), difference })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{evaluate, GtBox, PredBox};

    /// An image with one person, found (at IoU 1) or missed (the box elsewhere).
    fn image(hit: bool, conf: f64) -> ImageResult {
        let labels = vec![GtBox { class: 0, bbox: [0.1, 0.1, 0.3, 0.5] }];
        let bbox = if hit { [0.1, 0.1, 0.3, 0.5] } else { [0.6, 0.6, 0.9, 0.9] };
        ImageResult { labels, preds: vec![PredBox { class: 0, bbox, conf }] }
    }

    fn mixed(n: usize, every: usize) -> Vec<ImageResult> {
        (0..n).map(|i| image(i % every != 0, 0.5 + (i as f64) / (4.0 * n as f64))).collect()
    }

    #[test]
    fn the_whole_set_is_scored_as_the_table_scores_it() {
        let images = mixed(40, 3);
        let all: Vec<usize> = (0..images.len()).collect();
        let matched: Vec<Matched> = images.iter().map(Matched::new).collect();
        let (ap50, map) = scores(&matched, &all, ApMethod::Coco101);
        let r = evaluate(&images, ApMethod::Coco101);
        assert_eq!((ap50, map), (r.ap[0], r.map50_95));
    }

    #[test]
    fn the_interval_holds_the_estimate_and_is_reproducible() {
        let images = mixed(60, 3);
        let r = evaluate(&images, ApMethod::Coco101);
        let s = spread(&images, 200, 7, ApMethod::Coco101).expect("images and resamples");
        assert!(s.map50_95.low < r.map50_95 && r.map50_95 < s.map50_95.high, "{s:?} around {}", r.map50_95);
        assert!(s.map50_95.high - s.map50_95.low > 0.01, "a third of the people missed gives a real spread: {s:?}");
        assert_eq!(Some(s), spread(&images, 200, 7, ApMethod::Coco101));
        assert_ne!(Some(s), spread(&images, 200, 8, ApMethod::Coco101), "the seed chooses the draws");
    }

    #[test]
    fn a_perfect_model_has_no_spread() {
        let images: Vec<_> = (0..20).map(|i| image(true, 0.5 + i as f64 / 100.0)).collect();
        let s = spread(&images, 50, 0, ApMethod::Coco101).expect("images and resamples");
        assert_eq!((s.map50_95.low, s.map50_95.high), (1.0, 1.0));
    }

    #[test]
    fn a_model_against_itself_differs_by_nothing() {
        let images = mixed(30, 4);
        let d = paired(&images, &images, 100, 0, ApMethod::Coco101).expect("same images").difference;
        assert_eq!((d.map50_95, d.map50_95_interval.low, d.map50_95_interval.high, d.share_at_least), (0.0, 0.0, 0.0, 1.0));
    }

    #[test]
    fn a_better_model_is_ahead_in_every_resample() {
        // The model finds everyone the baseline finds and more.
        let better = mixed(60, 6);
        let worse = mixed(60, 2);
        let p = paired(&better, &worse, 200, 0, ApMethod::Coco101).expect("same images");
        assert_eq!((Some(p.model), Some(p.baseline)), (spread(&better, 200, 0, ApMethod::Coco101), spread(&worse, 200, 0, ApMethod::Coco101)));
        let d = p.difference;
        assert!(d.map50_95 > 0.1 && d.map50_95_interval.low > 0.0, "{d:?}");
        assert_eq!(d.share_at_least, 1.0);
        let back = paired(&worse, &better, 200, 0, ApMethod::Coco101).expect("same images").difference;
        assert_eq!(back.share_at_least, 0.0);
        assert!((back.map50_95 + d.map50_95).abs() < 1e-12);
    }

    #[test]
    fn unequal_or_empty_sets_are_not_compared() {
        let images = mixed(10, 2);
        assert!(paired(&images, &images[..9], 10, 0, ApMethod::Coco101).is_none());
        assert!(paired(&[], &[], 10, 0, ApMethod::Coco101).is_none());
        assert!(spread(&images, 0, 0, ApMethod::Coco101).is_none());
    }
}
