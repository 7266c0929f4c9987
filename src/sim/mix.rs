//! Which of the paper's thermal failures `utm simulate --conditions` adds to scenes, and how
//! often: `outdoor` (a street by day or night instead of a room: `super::street`), `glass` (a glass partition or plastic sheet in front of someone: opaque in LWIR,
//! transparent to the radar), `insulated` (people under blankets or in thick clothing, their
//! surfaces near room temperature), `curtain` (a curtain over part of someone, which the radar
//! sees through), `reflection` (a glossy floor mirroring people's heat), `agc`
//! (a real camera's gain curve instead of linear min-max: `super::agc`), `sensor` (fixed-pattern
//! noise drift, dead pixels, motion blur: `super::render::sensor_defects`), `camera` (another
//! camera's sensor size, optics, noise, palette and JPEG: `super::camera`), and for the radar `still`
//! (people keeping still, whom a radar with static clutter removal barely sees) and `multipath`
//! (in rooms under 4 m wide, bodies smeared into the side walls) and `longrange` (a 77 GHz
//! long-range radar seeing to 50 m instead of the 12 m room radar: `super::radar::Profile`), and
//! for both `fog` (LWIR contrast fading with distance, the radar unaffected: `super::fog`). Each is a
//! probability per frame; with none the simulator writes the frames it always wrote (the mix draws
//! from its own random stream).

use super::body::Pose;
use super::rand::Rng;
use super::scene::Scene;
use crate::error::{Result, UtmError};

/// The added conditions' probabilities per frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mix {
    /// A glass partition or plastic sheet in front of one person ([`Scene::add_glass`]).
    pub glass: f64,
    /// People under blankets or in thick clothing (each with chance 0.7:
    /// [`super::body::Person::insulate`]).
    pub insulated: f64,
    /// A curtain over part of one person ([`Scene::add_curtain`]).
    pub curtain: f64,
    /// A glossy floor (reflectance 0.15-0.4) mirroring people's heat.
    pub reflection: f64,
    /// One of a real camera's gain curves instead of linear min-max ([`super::agc::CURVES`]).
    pub agc: f64,
    /// The people who are not walking keeping still (few radar returns).
    pub still: f64,
    /// In rooms under 4 m wide, bodies' returns smeared into the side walls.
    pub multipath: f64,
    /// The camera's defects ([`super::render::sensor_defects`]).
    pub sensor: f64,
    /// Another camera's sensor, optics, palette and file ([`super::camera::Camera`]).
    pub camera: f64,
    /// A street by day or night instead of a room ([`super::street`]).
    pub outdoor: f64,
    /// The long-range radar instead of the room radar ([`super::radar::Profile::LONG`]).
    pub longrange: f64,
    /// Fog or mist between the camera and the scene ([`super::fog::Fog`]).
    pub fog: f64,
}

/// The names `--conditions` takes.
pub const NAMES: [&str; 12] = ["outdoor", "glass", "insulated", "curtain", "reflection", "agc", "sensor", "camera", "still", "multipath", "longrange", "fog"];

impl Mix {
    /// Parse `name:probability,...` (a name alone means every frame), e.g. `glass:0.3,insulated`.
    pub fn parse(text: &str) -> Result<Mix> {
        let bad = |why: String| UtmError::setting("conditions", format!("`{text}`: {why}"));
        let mut mix = Mix::default();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, p) = item.split_once(':').unwrap_or((item, "1"));
            let p: f64 = p.trim().parse().map_err(|_| bad(format!("`{p}` is not a probability")))?;
            if !(0.0..=1.0).contains(&p) {
                return Err(bad(format!("{name}'s probability {p} is not between 0 and 1")));
            }
            match name.trim() {
                "glass" => mix.glass = p,
                "insulated" => mix.insulated = p,
                "curtain" => mix.curtain = p,
                "reflection" => mix.reflection = p,
                "agc" => mix.agc = p,
                "sensor" => mix.sensor = p,
                "camera" => mix.camera = p,
                "outdoor" => mix.outdoor = p,
                "still" => mix.still = p,
                "multipath" => mix.multipath = p,
                "longrange" => mix.longrange = p,
                "fog" => mix.fog = p,
                other => return Err(bad(format!("`{other}` is not one of {}", NAMES.join(", ")))),
            }
        }
        Ok(mix)
    }

    /// Add the conditions this frame draws to a populated scene.
    pub fn apply(&self, scene: &mut Scene, rng: &mut Rng) {
        if scene.people.is_empty() {
            return;
        }
        if self.insulated > 0.0 && rng.chance(self.insulated) {
            let ambient = scene.ambient;
            for p in &mut scene.people {
                if rng.chance(0.7) {
                    let hood = rng.chance(0.4);
                    p.insulate(ambient, rng, hood);
                }
            }
        }
        if self.glass > 0.0 && rng.chance(self.glass) {
            let i = rng.int(0, scene.people.len() - 1);
            scene.add_glass(i, rng);
        }
        if self.curtain > 0.0 && rng.chance(self.curtain) {
            let i = rng.int(0, scene.people.len() - 1);
            scene.add_curtain(i, rng);
        }
        if self.reflection > 0.0 && rng.chance(self.reflection) {
            scene.floor_reflectance = rng.range(0.15, 0.4);
        }
        if self.still > 0.0 && rng.chance(self.still) {
            for p in scene.people.iter_mut().filter(|p| p.pose != Pose::Walking) {
                p.still = true;
            }
        }
        // Multipath smears people into the walls of narrow rooms (under 4 m wide).
        if self.multipath > 0.0 && scene.right - scene.left < 4.0 && rng.chance(self.multipath) {
            scene.multipath = rng.range(0.15, 0.4);
        }
    }

    /// The AGC curve of this frame (an index into [`super::agc::CURVES`]; 0, linear, unless the
    /// mix draws another), drawn after [`Mix::apply`].
    pub fn agc_curve(&self, rng: &mut Rng) -> usize {
        if self.agc > 0.0 && rng.chance(self.agc) {
            rng.int(1, super::agc::CURVES.len() - 1)
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixes_parse_or_say_why_not() {
        assert_eq!(Mix::parse("glass:0.3, insulated").unwrap(), Mix { glass: 0.3, insulated: 1.0, ..Mix::default() });
        assert_eq!(Mix::parse("agc:0.5,reflection:0.25").unwrap(), Mix { agc: 0.5, reflection: 0.25, ..Mix::default() });
        assert_eq!(Mix::parse("").unwrap(), Mix::default());
        assert_eq!(Mix::parse("camera:0.6").unwrap(), Mix { camera: 0.6, ..Mix::default() });
        assert!(Mix::parse("smoke:0.5")
            .unwrap_err()
            .to_string()
            .contains("outdoor, glass, insulated, curtain, reflection, agc, sensor, camera, still, multipath, longrange, fog"));
        assert_eq!(Mix::parse("outdoor,longrange:0.5").unwrap(), Mix { outdoor: 1.0, longrange: 0.5, ..Mix::default() });
        assert!(Mix::parse("glass:1.5").unwrap_err().to_string().contains("between 0 and 1"));
        assert!(Mix::parse("glass:x").unwrap_err().to_string().contains("not a probability"));
    }
}
