//! The camera's automatic gain control: how 16-bit radiometric counts become the 8-bit frame a
//! detector sees. The simulator's default is linear between the frame's minimum and maximum; real
//! cameras mostly ship with other curves, drawn here with `utm simulate --conditions agc:P`:
//! plateau histogram equalisation (the default of FLIR's Boson and Lepton: each count level gets
//! grey levels in proportion to how many pixels have it, capped at a plateau, blended with a
//! linear share), linear with the histogram's tails clipped (one hot source no longer squeezes
//! the people into a few grey levels, or a cold window does), and a false-colour palette saved by
//! the camera and turned back into grey (Seek's Spectra, FLIR's iron).

use image::{GrayImage, ImageBuffer, Luma};

use super::rand::Rng;
use crate::pre::palette::Palette;
use crate::pre::thermal::scale16;

/// The AGC curves, as recorded in `meta/NAME.json` (`"agc"`).
pub const CURVES: [&str; 4] = ["linear", "plateau", "clipped", "palette"];

/// The 8-bit frame of `counts` under the curve `curve` (an index into [`CURVES`]), with its
/// parameters drawn from `rng`.
pub fn apply(counts: &ImageBuffer<Luma<u16>, Vec<u16>>, curve: usize, rng: &mut Rng) -> GrayImage {
    match CURVES[curve] {
        "plateau" => plateau(counts, rng.range(0.05, 0.4), rng.range(0.0, 0.3)),
        "clipped" => clipped(counts, rng.range(0.001, 0.03), rng.range(0.97, 0.999)),
        "palette" => {
            let palette = if rng.chance(0.6) { Palette::Spectra } else { Palette::Iron };
            let grey = plateau(counts, rng.range(0.1, 0.4), rng.range(0.0, 0.3));
            palette.to_grey(&palette.to_colour(&grey))
        }
        _ => scale16(counts, None),
    }
}

/// Plateau equalisation: a 1024-bin histogram between the frame's extremes, each bin capped at
/// `plateau` times the mean bin count over the non-empty bins, mapped through its cumulative sum;
/// `linear` of the output is the linear min-max curve.
pub fn plateau(counts: &ImageBuffer<Luma<u16>, Vec<u16>>, plateau: f64, linear: f64) -> GrayImage {
    const BINS: usize = 1024;
    let raw = counts.as_raw();
    let lo = raw.iter().copied().min().unwrap_or(0);
    let hi = raw.iter().copied().max().unwrap_or(0);
    let span = f64::from(hi - lo).max(1.0);
    let bin = |v: u16| ((f64::from(v - lo) / span * (BINS - 1) as f64).round() as usize).min(BINS - 1);
    let mut hist = vec![0f64; BINS];
    for v in raw {
        hist[bin(*v)] += 1.0;
    }
    let used = hist.iter().filter(|c| **c > 0.0).count().max(1) as f64;
    let cap = (plateau * raw.len() as f64 / used).max(1.0);
    let mut cdf = Vec::with_capacity(BINS);
    let mut acc = 0.0;
    for c in &hist {
        acc += c.min(cap);
        cdf.push(acc);
    }
    let total = acc.max(1.0);
    let data = raw
        .iter()
        .map(|v| {
            let b = bin(*v);
            let eq = cdf[b] / total;
            let lin = b as f64 / (BINS - 1) as f64;
            ((linear * lin + (1.0 - linear) * eq) * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    GrayImage::from_raw(counts.width(), counts.height(), data).expect("one value a pixel")
}

/// Linear between the `low` and `high` quantiles of the frame's counts.
pub fn clipped(counts: &ImageBuffer<Luma<u16>, Vec<u16>>, low: f64, high: f64) -> GrayImage {
    let mut sorted = counts.as_raw().clone();
    sorted.sort_unstable();
    let at = |q: f64| f64::from(sorted[((sorted.len() - 1) as f64 * q).round() as usize]);
    scale16(counts, Some((at(low), at(high))))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cool room at 2000-2100 counts with a person at 2300 and one hot pixel column at 9000.
    fn scene() -> ImageBuffer<Luma<u16>, Vec<u16>> {
        ImageBuffer::from_fn(64, 48, |x, y| {
            Luma([if x == 63 {
                9000
            } else if (20..30).contains(&x) && y > 10 {
                2300
            } else {
                2000 + (x + y) as u16
            }])
        })
    }

    fn contrast(g: &GrayImage) -> i32 {
        i32::from(g.get_pixel(25, 30).0[0]) - i32::from(g.get_pixel(5, 30).0[0])
    }

    #[test]
    fn equalisation_and_clipping_give_people_back_the_grey_levels_a_hot_source_took() {
        let counts = scene();
        let linear = scale16(&counts, None);
        assert!(contrast(&linear) < 12, "the hot column squeezes the room: {}", contrast(&linear));
        assert!(contrast(&plateau(&counts, 0.2, 0.0)) > 40);
        assert!(contrast(&clipped(&counts, 0.01, 0.97)) > 100);
        // Monotonic: a warmer pixel is never darker.
        let eq = plateau(&counts, 0.2, 0.1);
        let mut pairs: Vec<(u16, u8)> = counts.as_raw().iter().copied().zip(eq.as_raw().iter().copied()).collect();
        pairs.sort_unstable();
        assert!(pairs.windows(2).all(|w| w[1].1 >= w[0].1));
    }

    #[test]
    fn a_palette_round_trip_keeps_the_frame_within_a_few_grey_levels() {
        let counts = scene();
        let grey = plateau(&counts, 0.2, 0.0);
        for p in [Palette::Spectra, Palette::Iron] {
            let back = p.to_grey(&p.to_colour(&grey));
            let worst = grey.as_raw().iter().zip(back.as_raw()).map(|(a, b)| (i32::from(*a) - i32::from(*b)).abs()).max().unwrap();
            assert!(worst <= 12, "{p}: {worst}");
        }
    }
}
