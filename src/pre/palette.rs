//! False-colour thermal pictures back to grey. Many cameras save what they show: temperature as a
//! colour palette (Seek's Spectra, FLIR's iron), whose sRGB luma is not monotonic in temperature
//! (Spectra's red, warmer than its yellow, is darker). Each palette of `palettes.json` is sampled
//! at 256 positions, coldest first; a colour, quantised to 5 bits a channel, becomes the position
//! of its nearest sample. `weights/train/palette.py` implements the same rule, so training and the
//! engine see the same grey.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

use image::{GrayImage, RgbImage};

use crate::error::UtmError;

/// A picture whose channels differ by less than this on average is grey.
const GREY_CHROMA: f64 = 10.0;
/// A colour picture whose G and B differ by less than this on average, and whose R is at most
/// `SPARSE_R` on at least half its pixels, is a pseudo-RGB frame (R the radar depth, G = B the
/// thermal frame; JPEG may have blurred both a little): its thermal frame is G.
const PSEUDO_GB: f64 = 2.0;
const SPARSE_R: u8 = 8;
/// The largest mean distance (RGB units) from a picture's colours to a palette it is read in.
const MAX_FIT: f64 = 25.0;
const LEVELS: usize = 32;

/// How a thermal picture's colours encode temperature.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Palette {
    /// Find out per picture ([`Palette::detect`]): grey pictures, and colour pictures no known
    /// palette explains, are read as luma; a pseudo-RGB frame (a `utm simulate` or training
    /// picture: R radar, G = B thermal) as its thermal channel G.
    #[default]
    Auto,
    /// Grey, hotter is brighter (a colour picture's sRGB luma, as `image` computes it).
    WhiteHot,
    /// Grey, hotter is darker.
    BlackHot,
    /// Seek Thermal's Spectra (black, blue, green, yellow, red, white).
    Spectra,
    /// The iron (ironbow) palette of FLIR and most handheld cameras (approximated).
    Iron,
}

/// The palettes with colour tables, in `palettes.json`'s names.
const COLOURED: [(Palette, &str); 2] = [(Palette::Spectra, "spectra"), (Palette::Iron, "iron")];

impl Palette {
    /// The accepted palette names, as one phrase for messages.
    pub const NAMES: &'static str = "auto, white-hot, black-hot, spectra or iron";

    /// The palette of a picture: the coloured palette nearest its colours when that one explains
    /// them (mean distance at most 25 RGB units), else white-hot.
    pub fn detect(img: &RgbImage) -> Palette {
        Palette::detect_with(img, mean_chroma(img))
    }

    /// [`Palette::detect`] for a picture whose [`mean_chroma`] is `chroma`.
    fn detect_with(img: &RgbImage, chroma: f64) -> Palette {
        if chroma < GREY_CHROMA {
            return Palette::WhiteHot;
        }
        let px = img.as_raw().chunks_exact(3);
        let n = px.len().max(1) as f64;
        let fit = |t: &Table| px.clone().map(|p| f64::from(t.dist[key(p)])).sum::<f64>() / n;
        let (best, err) = COLOURED.iter().map(|(p, _)| (*p, fit(table(*p)))).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
        if err <= MAX_FIT {
            best
        } else {
            Palette::WhiteHot
        }
    }

    /// The picture as 8-bit grey in this palette ([`Palette::Auto`]: in the detected one).
    pub fn to_grey(self, img: &RgbImage) -> GrayImage {
        let data: Vec<u8> = match self {
            Palette::Auto => {
                let chroma = mean_chroma(img);
                if !pseudo_rgb(img, chroma) {
                    return Palette::detect_with(img, chroma).to_grey(img);
                }
                img.as_raw().chunks_exact(3).map(|c| c[1]).collect()
            }
            Palette::WhiteHot => return image::imageops::grayscale(img),
            Palette::BlackHot => image::imageops::grayscale(img).into_raw().into_iter().map(|v| 255 - v).collect(),
            p => {
                let t = table(p);
                img.as_raw().chunks_exact(3).map(|c| t.grey[key(c)]).collect()
            }
        };
        GrayImage::from_raw(img.width(), img.height(), data).expect("one value a pixel")
    }

    /// A grey frame as the camera would show it in this palette (white-hot and [`Palette::Auto`]:
    /// grey as RGB; black-hot: inverted).
    pub fn to_colour(self, g: &GrayImage) -> RgbImage {
        RgbImage::from_fn(g.width(), g.height(), |x, y| {
            let v = g.get_pixel(x, y).0[0];
            image::Rgb(match self {
                Palette::Auto | Palette::WhiteHot => [v; 3],
                Palette::BlackHot => [255 - v; 3],
                p => table(p).colours[usize::from(v)],
            })
        })
    }
}

impl FromStr for Palette {
    type Err = UtmError;
    fn from_str(s: &str) -> Result<Self, UtmError> {
        match s {
            "auto" => Ok(Palette::Auto),
            "white-hot" | "grey" | "gray" => Ok(Palette::WhiteHot),
            "black-hot" => Ok(Palette::BlackHot),
            "spectra" => Ok(Palette::Spectra),
            "iron" | "ironbow" => Ok(Palette::Iron),
            other => Err(UtmError::setting("palette", format!("`{other}` is not {}", Palette::NAMES))),
        }
    }
}

impl fmt::Display for Palette {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Palette::Auto => "auto",
            Palette::WhiteHot => "white-hot",
            Palette::BlackHot => "black-hot",
            Palette::Spectra => "spectra",
            Palette::Iron => "iron",
        };
        f.write_str(name)
    }
}

/// The mean over a picture's pixels of how far apart their channels lie (largest minus smallest).
fn mean_chroma(img: &RgbImage) -> f64 {
    let px = img.as_raw().chunks_exact(3);
    let n = px.len().max(1) as f64;
    px.map(|p| f64::from(p.iter().max().unwrap() - p.iter().min().unwrap())).sum::<f64>() / n
}

/// Whether a picture of [`mean_chroma`] `chroma` is a pseudo-RGB frame: a colour picture (not
/// grey) whose G and B agree and whose R, the radar depth image, is empty on most pixels.
fn pseudo_rgb(img: &RgbImage, chroma: f64) -> bool {
    if chroma < GREY_CHROMA {
        return false;
    }
    let px = img.as_raw().chunks_exact(3);
    let n = px.len().max(1) as f64;
    let (gb, empty_r) = px.fold((0.0, 0.0), |(gb, r), p| (gb + f64::from(p[1].abs_diff(p[2])), r + f64::from(u8::from(p[0] <= SPARSE_R))));
    gb / n < PSEUDO_GB && empty_r * 2.0 >= n
}

fn key(c: &[u8]) -> usize {
    (usize::from(c[0] >> 3) * LEVELS + usize::from(c[1] >> 3)) * LEVELS + usize::from(c[2] >> 3)
}

/// A palette's grey position and distance for each quantised colour.
struct Table {
    grey: Vec<u8>,
    dist: Vec<f32>,
    /// The palette's colour at each of the 256 positions.
    colours: Vec<[u8; 3]>,
}

fn table(p: Palette) -> &'static Table {
    static TABLES: OnceLock<Vec<Table>> = OnceLock::new();
    let tables = TABLES.get_or_init(|| COLOURED.iter().map(|(_, name)| Table::build(&colours(name))).collect());
    &tables[COLOURED.iter().position(|(q, _)| *q == p).expect("a coloured palette")]
}

/// The control colours of a palette in the bundled `palettes.json`.
fn colours(name: &str) -> Vec<[f64; 3]> {
    let doc: serde_json::Value = serde_json::from_str(include_str!("palettes.json")).expect("palettes.json is JSON");
    let list = doc["palettes"][name]["colours"].as_array().expect("a palette's colours");
    list.iter()
        .map(|c| {
            let v: Vec<f64> = c.as_array().expect("a colour").iter().map(|x| x.as_f64().expect("a number")).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

impl Table {
    fn build(control: &[[f64; 3]]) -> Table {
        let n = control.len();
        let samples: Vec<[f64; 3]> = (0..256)
            .map(|k| {
                let t = k as f64 / 255.0 * (n - 1) as f64;
                let i = (t.floor() as usize).min(n - 2);
                let f = t - i as f64;
                std::array::from_fn(|c| control[i][c] * (1.0 - f) + control[i + 1][c] * f)
            })
            .collect();
        let mut grey = vec![0u8; LEVELS * LEVELS * LEVELS];
        let mut dist = vec![0f32; grey.len()];
        for (q, (g, d)) in grey.iter_mut().zip(dist.iter_mut()).enumerate() {
            let centre = [q / (LEVELS * LEVELS), q / LEVELS % LEVELS, q % LEVELS].map(|v| (v * 8 + 4) as f64);
            let d2 = |s: &[f64; 3]| (0..3).map(|c| (centre[c] - s[c]).powi(2)).sum::<f64>();
            let (best, d2min) = samples.iter().enumerate().map(|(k, s)| (k, d2(s))).fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
            *g = best as u8;
            *d = d2min.sqrt() as f32;
        }
        let colours = samples.iter().map(|s| s.map(|v| v.round().clamp(0.0, 255.0) as u8)).collect();
        Table { grey, dist, colours }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    /// A picture of a palette's own colours from cold to hot.
    fn ramp(p: Palette) -> RgbImage {
        let c = colours(&p.to_string());
        RgbImage::from_fn(c.len() as u32, 1, |x, _| Rgb(c[x as usize].map(|v| v.round() as u8)))
    }

    #[test]
    fn a_palette_ramp_comes_back_as_a_rising_grey_ramp() {
        for (p, _) in COLOURED {
            let img = ramp(p);
            assert_eq!(Palette::detect(&img), p);
            let g = p.to_grey(&img).into_raw();
            assert!(g.windows(2).all(|w| w[1] > w[0]), "{p}: {g:?}");
            assert!(g[0] < 8 && *g.last().unwrap() > 247, "{p}: {g:?}");
        }
    }

    #[test]
    fn grey_and_unexplained_colour_pictures_read_as_luma() {
        let grey = RgbImage::from_fn(16, 4, |x, _| Rgb([x as u8 * 16; 3]));
        assert_eq!(Palette::detect(&grey), Palette::WhiteHot);
        assert_eq!(Palette::Auto.to_grey(&grey).into_raw(), grey.pixels().map(|p| p.0[0]).collect::<Vec<_>>());
        // Saturated magenta and teal lie far from both palettes.
        let photo = RgbImage::from_fn(8, 8, |x, _| if x % 2 == 0 { Rgb([255, 0, 255]) } else { Rgb([0, 128, 128]) });
        assert_eq!(Palette::detect(&photo), Palette::WhiteHot);
        assert_eq!(Palette::BlackHot.to_grey(&grey).get_pixel(0, 0).0[0], 255);
    }

    /// A pseudo-RGB frame (R a few radar returns, G = B the thermal frame) reads as G under
    /// auto, not as its luma (which would dim the thermal frame by a fifth).
    #[test]
    fn pseudo_rgb_frames_read_as_their_thermal_channel() {
        let frame = RgbImage::from_fn(32, 8, |x, y| {
            let t = 40 + 6 * x as u8;
            Rgb([if (x + y) % 9 == 0 { 200 } else { 0 }, t, t])
        });
        assert!(pseudo_rgb(&frame, mean_chroma(&frame)));
        assert_eq!(Palette::Auto.to_grey(&frame).into_raw(), frame.pixels().map(|p| p.0[1]).collect::<Vec<_>>());
        // A grey picture, and a colour one with a dense red channel, are not pseudo-RGB.
        let grey = RgbImage::from_fn(8, 8, |x, _| Rgb([x as u8 * 30; 3]));
        let red = RgbImage::from_fn(8, 8, |x, _| Rgb([250, x as u8 * 20, x as u8 * 20]));
        assert!(!pseudo_rgb(&grey, mean_chroma(&grey)) && !pseudo_rgb(&red, mean_chroma(&red)));
    }

    #[test]
    fn names_round_trip() {
        for p in [Palette::Auto, Palette::WhiteHot, Palette::BlackHot, Palette::Spectra, Palette::Iron] {
            assert_eq!(p.to_string().parse::<Palette>().unwrap(), p);
        }
        assert!("rainbow".parse::<Palette>().unwrap_err().to_string().contains("spectra"));
    }
}
