//! The conditions a simulated frame has, as the paper names the failures of thermal detection
//! (section 1) and of radar: recorded in each frame's `meta/NAME.json` (`"conditions": [...]`) so
//! `utm eval --data` splits its table by them. Each is decided from the scene or from what the
//! sensors made of it, never from a detector.

use image::GrayImage;

use super::street::Daylight;
use super::SimFrame;

/// Each condition's name and what puts a frame in it.
pub const CONDITIONS: [(&str, &str); 21] = [
    ("warm_surroundings", "walls at 27 C or more: a flat temperature field, people near their surroundings"),
    ("hot_sources", "a radiator, oven, lamp or heated spot at 50 C or more in the room, which the automatic gain scales to"),
    ("low_contrast", "people stand out from the frame's median by fewer than 25 of 255 grey levels (median over people)"),
    ("occluded", "a person less than 75% visible"),
    ("far", "a person more than 6 m away"),
    ("small", "a person whose box is under 32 pixels tall at 640 x 512"),
    ("crowd", "three or more people"),
    ("sparse_radar", "a person with fewer than 5 radar returns"),
    ("glass", "a person at least half hidden from the camera by a glass or plastic sheet (utm simulate --conditions glass)"),
    ("insulated", "a person under a blanket or in thick clothing (utm simulate --conditions insulated)"),
    ("curtain", "a person at least 20% hidden from the camera by a curtain the radar sees through (utm simulate --conditions curtain)"),
    ("reflection", "a glossy floor mirrors the heat of the people in the room (utm simulate --conditions reflection)"),
    ("still", "someone keeping still, whom a radar with static clutter removal barely sees (utm simulate --conditions still)"),
    ("multipath", "a narrow room smearing the people's radar returns into its side walls (utm simulate --conditions multipath)"),
    ("camera_agc", "the 8-bit frame comes from a real camera's gain curve, not linear min-max (utm simulate --conditions agc)"),
    ("sensor_defects", "fixed-pattern noise drift, dead pixels and motion blur (utm simulate --conditions sensor)"),
    ("outdoor_day", "a street by day: sun-warmed ground and facades, people no warmer than their background (utm simulate --conditions outdoor)"),
    ("outdoor_night", "a street at night: a cold sky, people warmest (utm simulate --conditions outdoor)"),
    ("other_camera", "another camera's sensor size, optics, noise, palette or JPEG file (utm simulate --conditions camera)"),
    ("long_range_radar", "a 77 GHz long-range radar seeing to 50 m instead of the 12 m room radar (utm simulate --conditions longrange)"),
    ("fog", "fog or mist: thermal contrast falls with distance (5% left at 20-80 m), the radar unaffected (utm simulate --conditions fog)"),
];

const WARM_WALLS_C: f64 = 27.0;
const HOT_SOURCE_C: f64 = 50.0;
const LOW_CONTRAST_GREY: f64 = 25.0;
const OCCLUDED_VISIBLE: f64 = 0.75;
const FAR_M: f64 = 6.0;
const SMALL_PX: f64 = 32.0;
const CROWD: usize = 3;
const SPARSE_RADAR: usize = 5;
/// The share of a person's pixels a glass sheet hides for the frame to count as `glass`.
pub const BEHIND_GLASS: f64 = 0.5;

/// The conditions of `frame`, in [`CONDITIONS`] order.
pub fn conditions(frame: &SimFrame) -> Vec<&'static str> {
    let s = &frame.scene;
    let people = &frame.labels;
    let walls = s.wall_temp[..3].iter().sum::<f64>() / 3.0;
    let hottest = s
        .objects
        .iter()
        .map(|o| o.temp.max(o.front_temp.unwrap_or(o.temp)))
        .chain(s.patches.iter().map(|p| p.temp))
        .chain(s.lamps.iter().map(|l| l.temp))
        .fold(f64::MIN, f64::max);
    let checks = [
        walls >= WARM_WALLS_C,
        hottest >= HOT_SOURCE_C || !s.hotspots.is_empty(),
        !people.is_empty() && person_contrast(frame) < LOW_CONTRAST_GREY,
        people.iter().any(|l| l.visible < OCCLUDED_VISIBLE),
        people.iter().any(|l| l.distance > FAR_M),
        people.iter().any(|l| l.bbox[3] - l.bbox[1] < SMALL_PX),
        people.len() >= CROWD,
        people.iter().any(|l| l.radar_points < SPARSE_RADAR),
        people.iter().any(|l| l.behind_glass >= BEHIND_GLASS),
        people.iter().any(|l| l.insulated),
        people.iter().any(|l| l.behind_curtain >= 0.2),
        !people.is_empty() && s.floor_reflectance > 0.0,
        s.people.iter().any(|p| p.still),
        !people.is_empty() && s.multipath > 0.0,
        frame.agc != super::agc::CURVES[0],
        frame.sensor_defects,
        s.daylight == Some(Daylight::Day),
        s.daylight == Some(Daylight::Night),
        frame.camera.is_some(),
        frame.radar == super::radar::Profile::LONG,
        frame.fog.is_some(),
    ];
    CONDITIONS.iter().zip(checks).filter(|(_, on)| *on).map(|((name, _), _)| *name).collect()
}

/// The median over people of how far their box's mean grey (8-bit frame) lies from the frame's
/// median grey.
fn person_contrast(frame: &SimFrame) -> f64 {
    let median = median_grey(&frame.thermal8);
    let mut contrast: Vec<f64> = frame.labels.iter().map(|l| (box_mean(&frame.thermal8, l.bbox) - median).abs()).collect();
    contrast.sort_by(f64::total_cmp);
    contrast[contrast.len() / 2]
}

/// The median grey level of an 8-bit frame.
pub fn median_grey(g: &GrayImage) -> f64 {
    let mut all: Vec<u8> = g.as_raw().clone();
    all.sort_unstable();
    f64::from(all[all.len() / 2])
}

/// The mean grey level inside a box (x1, y1, x2, y2 in pixel-edge coordinates, at least one
/// pixel, clipped to the frame; 0 for a box wholly outside it).
pub fn box_mean(g: &GrayImage, bbox: [f64; 4]) -> f64 {
    let [x1, y1, x2, y2] = bbox.map(|v| v.max(0.0) as u32);
    let (x2, y2) = (x2.min(g.width()).max(x1 + 1), y2.min(g.height()).max(y1 + 1));
    let (mut sum, mut n) = (0.0, 0.0);
    for y in y1..y2.min(g.height()) {
        for x in x1..x2.min(g.width()) {
            sum += f64::from(g.get_pixel(x, y)[0]);
            n += 1.0;
        }
    }
    if n > 0.0 {
        sum / n
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::radar::Rig;
    use crate::sim::rand::Rng;
    use crate::sim::simulate_frame;

    #[test]
    fn conditions_follow_the_scene_and_its_labels() {
        let rig = Rig::random(&mut Rng::for_frame(21, u64::MAX));
        let mut seen = std::collections::BTreeSet::new();
        for i in 0..24 {
            let f = simulate_frame(21, i, &rig, &crate::sim::Mix::default());
            let c = conditions(&f);
            let has = |name: &str| c.contains(&name);
            assert_eq!(has("crowd"), f.labels.len() >= 3, "frame {i}");
            assert_eq!(has("far"), f.labels.iter().any(|l| l.distance > 6.0), "frame {i}");
            assert_eq!(has("occluded"), f.labels.iter().any(|l| l.visible < 0.75), "frame {i}");
            assert!(!has("low_contrast") || !f.labels.is_empty(), "an empty frame has no people to lack contrast");
            let order: Vec<&str> = CONDITIONS.iter().map(|c| c.0).filter(|n| has(n)).collect();
            assert_eq!(c, order, "in CONDITIONS order");
            seen.extend(c);
        }
        assert!(seen.len() >= 4, "a few frames already show several conditions: {seen:?}");
    }
}
