//! Outdoor scenes (`utm simulate --conditions outdoor`): a street between two building fronts,
//! its far end closed by more buildings, the sky above them. By day the sun warms the asphalt
//! (5-25 K over the air) and one side's facades, parked cars' metal and the tree canopies, so
//! people in clothing read as warm as or cooler than what is behind them (the polarity flips); at
//! night the sky is 15-35 K below the air, the ground and walls give back the day's heat by a few
//! kelvin, and people stand out. Parked cars (some with a warm engine front, all strong radar
//! reflectors), trees, poles and benches line the sidewalks; people are 3-36 m away, often several,
//! some close together; the camera is on a wall or pole (2-6 m, looking down 5-30 degrees) or at
//! head height.
//!
//! The scene reuses the room's planes: the side walls are the building fronts, the back wall the
//! far buildings, the floor the street and the ceiling plane, at the buildings' height, the sky.

use super::geom::{Camera, V3};
use super::rand::Rng;
use super::scene::{Lamp, RoomKind, Scene};

/// When an outdoor scene is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Daylight {
    /// Sunlit: warm ground and facades, people no warmer than their background.
    Day,
    /// After dark: a cold sky, surfaces a little above the air, people warmest.
    Night,
}

impl Daylight {
    /// The name in the frames' meta files (`day`, `night`).
    pub fn name(self) -> &'static str {
        match self {
            Daylight::Day => "day",
            Daylight::Night => "night",
        }
    }
}

/// How far away people stand on a street, metres (beyond about 36 m a person is under the
/// simulator's smallest labelled box at 640 x 512 through its 95 degree lens).
pub const REACH_M: f64 = 36.0;

/// The number of people in a street frame (0-6; crowds more often than indoors).
pub fn people_count(rng: &mut Rng) -> usize {
    rng.weighted(&[0.06, 0.2, 0.2, 0.18, 0.14, 0.12, 0.1])
}

impl Scene {
    /// A random street scene.
    pub fn street(rng: &mut Rng) -> Scene {
        let daylight = if rng.chance(0.55) { Daylight::Day } else { Daylight::Night };
        let width = rng.range(12.0, 30.0);
        let offset = rng.range(-0.3, 0.3) * width;
        let (left, right) = (offset - width / 2.0, offset + width / 2.0);
        let (depth, ceiling) = (rng.range(45.0, 80.0), rng.range(8.0, 30.0));
        let camera = if rng.chance(0.65) {
            Camera::new(rng.range(2.0, 6.0), rng.range(5.0, 30.0f64).to_radians())
        } else {
            Camera::new(rng.range(1.4, 1.8), rng.range(0.0, 6.0f64).to_radians())
        };
        let (ambient, wall_temp) = match daylight {
            Daylight::Day => {
                let air = rng.range(8.0, 34.0);
                let sunlit = |rng: &mut Rng| air + rng.range(4.0, 16.0);
                let shaded = |rng: &mut Rng| air + rng.range(-1.0, 3.0);
                let (l, r) = if rng.chance(0.5) { (sunlit(rng), shaded(rng)) } else { (shaded(rng), sunlit(rng)) };
                let back = air + rng.range(0.0, 8.0);
                (air, [l, r, back, air + rng.range(5.0, 25.0), air - rng.range(10.0, 30.0)])
            }
            Daylight::Night => {
                let air = rng.range(-5.0, 22.0);
                let wall = |rng: &mut Rng| air + rng.range(0.5, 4.0);
                (air, [wall(rng), wall(rng), wall(rng), air + rng.range(0.5, 5.0), air - rng.range(15.0, 35.0)])
            }
        };
        let texture = (0..4).map(|_| (rng.range(0.3, 1.5), rng.range(0.05, 0.8), rng.range(0.05, 0.8), rng.range(0.0, 6.3))).collect();
        let mut scene = Scene::bare(RoomKind::Street, camera, [left, right, depth, ceiling], ambient, wall_temp, texture);
        scene.daylight = Some(daylight);
        scene.line_the_sidewalks(rng, daylight);
        scene
    }

    /// Parked cars, trees, poles and benches along both building fronts, street lights by night.
    fn line_the_sidewalks(&mut self, rng: &mut Rng, daylight: Daylight) {
        let (a, day) = (self.ambient, daylight == Daylight::Day);
        let v = V3::new;
        for side in [self.left, self.right] {
            let inward = if side == self.left { 1.0 } else { -1.0 };
            let curb = side + inward * rng.range(2.5, 4.0);
            let mut z = rng.range(3.0, 8.0);
            while z < self.depth - 6.0 {
                let pick = rng.weighted(&[0.45, 0.2, 0.15, 0.1, 0.1]);
                let step = match pick {
                    0 => {
                        // A parked car along the curb, its engine front warm if it just arrived.
                        let (x0, x1) = if inward > 0.0 { (curb, curb + 1.8) } else { (curb - 1.8, curb) };
                        let body = if day { a + rng.range(3.0, 20.0) } else { a - rng.range(0.5, 3.0) };
                        let engine = rng.chance(0.3).then(|| a + rng.range(12.0, 40.0));
                        self.add_box(v(x0, 0.0, z), v(x1, 1.5, z + 4.3), body, engine, true);
                        4.3 + rng.range(0.8, 3.0)
                    }
                    1 => {
                        // A tree: its trunk and canopy.
                        let x = curb - inward * 0.6;
                        let canopy = if day { a + rng.range(-1.0, 4.0) } else { a + rng.range(-1.5, 0.5) };
                        let top = rng.range(4.5, 8.0);
                        self.add_box(v(x - 0.15, 0.0, z), v(x + 0.15, 2.6, z + 0.3), a + rng.range(-0.5, 2.0), None, false);
                        let r = rng.range(1.2, 2.2);
                        self.add_box(v(x - r, 2.6, z + 0.15 - r), v(x + r, top, z + 0.15 + r), canopy, None, false);
                        2.0 * r + rng.range(1.0, 4.0)
                    }
                    2 => {
                        // A pole (a street light or a sign), a lamp on top at night.
                        let x = curb - inward * 0.3;
                        let h = rng.range(3.5, 7.0);
                        self.add_box(
                            v(x - 0.07, 0.0, z),
                            v(x + 0.07, h, z + 0.14),
                            a + if day { rng.range(2.0, 12.0) } else { rng.range(-1.0, 0.5) },
                            None,
                            true,
                        );
                        if !day && rng.chance(0.7) {
                            self.lamps.push(Lamp { centre: v(x + inward * 0.4, h, z + 0.07), radius: 0.15, temp: rng.range(35.0, 70.0) });
                        }
                        rng.range(2.0, 6.0)
                    }
                    3 => {
                        let x = side + inward * 0.8;
                        let (x0, x1) = if inward > 0.0 { (x, x + 0.5) } else { (x - 0.5, x) };
                        self.add_box(v(x0, 0.0, z), v(x1, 0.45, z + 1.6), a + if day { rng.range(2.0, 15.0) } else { rng.range(-1.0, 1.0) }, None, true);
                        1.6 + rng.range(1.0, 4.0)
                    }
                    _ => rng.range(3.0, 10.0),
                };
                z += step;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streets_flip_polarity_by_day_and_not_by_night() {
        let (mut days, mut nights) = (0, 0);
        for i in 0..40 {
            let s = Scene::street(&mut Rng::for_frame(3, i));
            assert!(s.right - s.left >= 12.0 && s.depth >= 45.0 && !s.objects.is_empty());
            let (ground, sky) = (s.wall_temp[3], s.wall_temp[4]);
            match s.daylight {
                Some(Daylight::Day) => {
                    days += 1;
                    assert!(ground >= s.ambient + 5.0, "sunlit asphalt is warmer than clothing can be");
                }
                Some(Daylight::Night) => {
                    nights += 1;
                    assert!(sky <= s.ambient - 15.0 && ground < s.ambient + 5.5);
                }
                None => panic!("a street has a time of day"),
            }
        }
        assert!(days > 5 && nights > 5, "{days} days, {nights} nights");
    }
}
