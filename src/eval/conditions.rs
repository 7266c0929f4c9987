//! The table split by condition: for each condition some images have (the simulator records them
//! in `meta/`, see `utm::sim::conditions`), the report over those images alone, so the paper's
//! question, where fusion helps, is read off a table.

use std::collections::BTreeMap;

use super::bootstrap::{paired, Paired};
use super::metrics::{evaluate, ApMethod, ImageResult, Report};

/// Each condition some image has, in name order, with the indices of the images that have it.
/// `conditions[i]` lists image `i`'s conditions.
pub fn groups(conditions: &[Vec<String>]) -> Vec<(String, Vec<usize>)> {
    let mut groups: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, names) in conditions.iter().enumerate() {
        for name in names {
            groups.entry(name.as_str()).or_default().push(i);
        }
    }
    groups.into_iter().map(|(name, images)| (name.to_string(), images)).collect()
}

/// The images `pick` lists, in its order.
pub fn subset(images: &[ImageResult], pick: &[usize]) -> Vec<ImageResult> {
    pick.iter().map(|&i| images[i].clone()).collect()
}

/// One report per condition, in name order, over the images that have it. `conditions[i]` lists
/// image `i`'s conditions.
pub fn by_condition(images: &[ImageResult], conditions: &[Vec<String>], method: ApMethod) -> Vec<(String, Report)> {
    groups(conditions).into_iter().map(|(name, pick)| (name, evaluate(&subset(images, &pick), method))).collect()
}

/// Per condition, a model against a baseline over the same images (`model[i]` and `baseline[i]`
/// are image `i`): the paired bootstrap of [`super::bootstrap::paired`] over that condition's
/// images alone. Empty without resamples or when the two sets differ in length.
pub fn paired_by_condition(
    model: &[ImageResult], baseline: &[ImageResult], conditions: &[Vec<String>], resamples: usize, seed: u32, method: ApMethod,
) -> Vec<(String, Paired)> {
    if model.len() != baseline.len() || model.len() != conditions.len() {
        return Vec::new();
    }
    groups(conditions)
        .into_iter()
        .filter_map(|(name, pick)| paired(&subset(model, &pick), &subset(baseline, &pick), resamples, seed, method).map(|p| (name, p)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{GtBox, PredBox};

    fn image(hit: bool) -> ImageResult {
        let labels = vec![GtBox { class: 0, bbox: [0.1, 0.1, 0.3, 0.5] }];
        let bbox = if hit { [0.1, 0.1, 0.3, 0.5] } else { [0.6, 0.6, 0.9, 0.9] };
        ImageResult { labels, preds: vec![PredBox { class: 0, bbox, conf: 0.9 }] }
    }

    #[test]
    fn each_condition_is_scored_on_its_own_images() {
        let images = [image(true), image(false), image(true)];
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let conds = [names(&["far"]), names(&["far", "occluded"]), names(&[])];
        let split = by_condition(&images, &conds, ApMethod::Coco101);
        assert_eq!(split.iter().map(|(n, r)| (n.as_str(), r.images)).collect::<Vec<_>>(), [("far", 2), ("occluded", 1)]);
        assert!(split[1].1.ap[0] == 0.0 && split[0].1.ap[0] > 0.4, "the occluded image is the missed one");
    }

    #[test]
    fn each_condition_is_compared_on_its_own_images() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let conds = [names(&["far"]), names(&["far", "occluded"]), names(&["occluded"]), names(&[])];
        let model = [image(true), image(true), image(true), image(false)];
        let baseline = [image(true), image(false), image(false), image(true)];
        let split = paired_by_condition(&model, &baseline, &conds, 50, 0, ApMethod::Coco101);
        assert_eq!(split.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(), ["far", "occluded"]);
        let whole = paired(&subset(&model, &[1, 2]), &subset(&baseline, &[1, 2]), 50, 0, ApMethod::Coco101).unwrap();
        assert_eq!(split[1].1, whole, "a condition's comparison is the paired bootstrap of its images alone");
        let d = split[1].1.difference;
        assert!(d.map50_95 > 0.9 && d.share_at_least == 1.0, "the baseline misses both occluded people: {d:?}");
        assert!(paired_by_condition(&model, &baseline, &conds, 0, 0, ApMethod::Coco101).is_empty(), "no resamples, no comparison");
        assert!(paired_by_condition(&model[..3], &baseline, &conds, 50, 0, ApMethod::Coco101).is_empty(), "unequal sets are refused");
    }
}
