//! People as a handful of capsules (head, torso, arms, legs) in four poses, each part with its own
//! surface temperature: bare skin warmest, clothing between skin and room temperature.

use super::geom::{Capsule, V3};
use super::rand::Rng;

/// What a simulated person is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pose {
    /// Upright, feet together or nearly.
    Standing,
    /// Mid-stride, arms swinging (more radar returns than the other poses).
    Walking,
    /// On a chair, which the scene adds.
    Sitting,
    /// Lying on the floor.
    Lying,
}

impl Pose {
    /// The pose's name in the frames' meta files (`standing`, `walking`, `sitting`, `lying`).
    pub fn name(self) -> &'static str {
        match self {
            Pose::Standing => "standing",
            Pose::Walking => "walking",
            Pose::Sitting => "sitting",
            Pose::Lying => "lying",
        }
    }
}

/// What a body part is, for what covers it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PartKind {
    /// The head (bare skin).
    Head,
    /// Hair over the top of the head, cooler than skin.
    Hair,
    /// The neck (bare skin).
    Neck,
    /// One of the torso's two side-by-side capsules.
    Torso,
    /// An upper or lower arm.
    Arm,
    /// A hand.
    Hand,
    /// An upper or lower leg.
    Leg,
}

/// One body part: its shape and surface temperature (degrees C).
#[derive(Clone, Debug)]
pub struct Part {
    /// The part's capsule, world coordinates (metres).
    pub shape: Capsule,
    /// Surface temperature, degrees C.
    pub temp: f64,
    /// What the part is.
    pub kind: PartKind,
}

/// A person placed in the world.
#[derive(Clone, Debug)]
pub struct Person {
    /// What the person is doing.
    pub pose: Pose,
    /// Floor position (X, Z) and facing angle (radians about the vertical, 0 = facing away from the camera).
    pub x: f64,
    /// Floor position Z (forward of the camera), metres.
    pub z: f64,
    /// Facing angle, radians about the vertical (0: facing +Z, away from the camera).
    pub facing: f64,
    /// Standing height, metres.
    pub height: f64,
    /// The body's parts, placed in the world.
    pub parts: Vec<Part>,
    /// Under a blanket or in thick clothing ([`Person::insulate`]).
    pub insulated: bool,
    /// Keeping still: a radar that removes static clutter returns little of them
    /// (`--conditions still`).
    pub still: bool,
}

/// Temperatures of one person's surfaces.
struct Clothing {
    skin: f64,
    hair: f64,
    torso: f64,
    legs: f64,
    arms: f64,
}

fn clothing(rng: &mut Rng, ambient: f64) -> Clothing {
    let skin = rng.range(32.5, 35.5);
    let cover = |rng: &mut Rng, lo: f64, hi: f64| ambient + (skin - ambient) * rng.range(lo, hi);
    let bare_arms = rng.chance(0.3);
    Clothing {
        skin,
        hair: skin - rng.range(1.0, 4.0),
        torso: cover(rng, 0.35, 0.8),
        legs: cover(rng, 0.3, 0.75),
        arms: if bare_arms { skin - rng.range(0.5, 1.5) } else { cover(rng, 0.35, 0.8) },
    }
}

/// Joint positions in the person's own frame (x right, y up, z towards where they face), metres.
struct Skeleton {
    head: V3,
    neck: V3,
    pelvis: V3,
    shoulders: [V3; 2],
    hands: [V3; 2],
    hips: [V3; 2],
    knees: [V3; 2],
    feet: [V3; 2],
}

fn skeleton(pose: Pose, h: f64, rng: &mut Rng) -> Skeleton {
    let v = V3::new;
    let sw = 0.115 * h; // half shoulder width
    let hw = 0.055 * h; // half hip width
    match pose {
        Pose::Standing | Pose::Walking => {
            let stride = if pose == Pose::Walking { rng.range(0.15, 0.35) * h / 1.75 } else { rng.range(0.0, 0.05) };
            let swing = if pose == Pose::Walking { stride * 0.8 } else { rng.range(0.0, 0.08) };
            let hip_y = 0.52 * h;
            Skeleton {
                head: v(0.0, 0.93 * h, 0.0),
                neck: v(0.0, 0.82 * h, 0.0),
                pelvis: v(0.0, hip_y + 0.04 * h, 0.0),
                shoulders: [v(-sw, 0.80 * h, 0.0), v(sw, 0.80 * h, 0.0)],
                hands: [v(-sw - 0.03, 0.44 * h, -swing), v(sw + 0.03, 0.44 * h, swing)],
                hips: [v(-hw, hip_y, 0.0), v(hw, hip_y, 0.0)],
                knees: [v(-hw, 0.28 * h, stride * 0.5), v(hw, 0.28 * h, -stride * 0.5)],
                feet: [v(-hw, 0.05, stride), v(hw, 0.05, -stride)],
            }
        }
        Pose::Sitting => {
            let seat = rng.range(0.42, 0.5);
            let lean = rng.range(-0.05, 0.1);
            let torso = 0.30 * h;
            Skeleton {
                head: v(0.0, seat + torso + 0.12 * h, -lean),
                neck: v(0.0, seat + torso + 0.02 * h, -lean * 0.8),
                pelvis: v(0.0, seat + 0.06, -0.05),
                shoulders: [v(-sw, seat + torso, -lean * 0.7), v(sw, seat + torso, -lean * 0.7)],
                hands: [v(-sw, seat + 0.12, 0.28), v(sw, seat + 0.12, 0.28)],
                hips: [v(-hw, seat + 0.05, 0.0), v(hw, seat + 0.05, 0.0)],
                knees: [v(-hw - 0.02, seat + 0.04, 0.25 * h), v(hw + 0.02, seat + 0.04, 0.25 * h)],
                feet: [v(-hw - 0.03, 0.05, 0.27 * h), v(hw + 0.03, 0.05, 0.27 * h)],
            }
        }
        Pose::Lying => {
            // Lying along the local z axis, feet at z = 0, on the floor.
            let y = 0.11;
            let side = rng.range(-0.1, 0.1);
            Skeleton {
                head: v(side, y, 0.93 * h),
                neck: v(side * 0.7, y, 0.82 * h),
                pelvis: v(0.0, y, 0.55 * h),
                shoulders: [v(-sw, y, 0.80 * h), v(sw, y, 0.80 * h)],
                hands: [v(-sw - 0.08, y, 0.45 * h), v(sw + 0.08, y, 0.50 * h)],
                hips: [v(-hw, y, 0.52 * h), v(hw, y, 0.52 * h)],
                knees: [v(-hw, y, 0.28 * h), v(hw + 0.04, y, 0.28 * h)],
                feet: [v(-hw, y, 0.03), v(hw + 0.08, y, 0.05)],
            }
        }
    }
}

impl Person {
    /// A person of `pose` standing (or sitting, lying) at floor position (x, z).
    pub fn new(pose: Pose, x: f64, z: f64, rng: &mut Rng, ambient: f64) -> Self {
        let height = rng.range(1.5, 1.95);
        let facing = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let s = skeleton(pose, height, rng);
        let c = clothing(rng, ambient);
        let girth = rng.range(0.9, 1.2);
        let (sin, cos) = facing.sin_cos();
        let place = |p: V3| V3::new(x + p.x * cos + p.z * sin, p.y, z - p.x * sin + p.z * cos);
        let part = |a: V3, b: V3, radius: f64, temp: f64, kind: PartKind| Part { shape: Capsule { a: place(a), b: place(b), radius }, temp, kind };
        let mut parts = vec![
            part(s.head, s.head, 0.095 * height / 1.75, c.skin, PartKind::Head),
            part(s.head + V3::new(0.0, 0.04, 0.0), s.head + V3::new(0.0, 0.05, -0.02), 0.08, c.hair, PartKind::Hair),
            part(s.neck, s.neck, 0.06, c.skin - 0.5, PartKind::Neck),
        ];
        // The torso: two capsules side by side, wider than deep.
        for side in [-1.0, 1.0] {
            let off = V3::new(side * 0.06 * girth, 0.0, 0.0);
            parts.push(part(s.pelvis + off, s.neck + off - V3::new(0.0, 0.07, 0.0), 0.11 * girth, c.torso, PartKind::Torso));
        }
        for i in 0..2 {
            let elbow = (s.shoulders[i] + s.hands[i]) / 2.0 + V3::new(0.0, 0.0, -0.03);
            parts.push(part(s.shoulders[i], elbow, 0.045 * girth, c.arms, PartKind::Arm));
            parts.push(part(elbow, s.hands[i], 0.038 * girth, c.arms, PartKind::Arm));
            parts.push(part(s.hands[i], s.hands[i], 0.045, c.skin - 1.0, PartKind::Hand));
            parts.push(part(s.hips[i], s.knees[i], 0.075 * girth, c.legs, PartKind::Leg));
            parts.push(part(s.knees[i], s.feet[i], 0.055 * girth, c.legs - 0.5, PartKind::Leg));
        }
        Person { pose, x, z, facing, height, parts, insulated: false, still: false }
    }

    /// Thick clothing or a blanket: the covered surfaces settle within a degree or two of the
    /// room (torso, arms, legs; hands in gloves or sleeves; with `hood`, the head and neck too,
    /// leaving the face a little warmer). What the paper calls a flat temperature field.
    pub fn insulate(&mut self, ambient: f64, rng: &mut Rng, hood: bool) {
        for p in &mut self.parts {
            let covered = match p.kind {
                PartKind::Torso | PartKind::Arm | PartKind::Leg | PartKind::Hand => Some(rng.range(0.3, 1.5)),
                PartKind::Head if hood => Some(rng.range(1.5, 3.5)),
                PartKind::Hair | PartKind::Neck if hood => Some(rng.range(0.3, 1.0)),
                _ => None,
            };
            if let Some(rise) = covered {
                p.temp = p.temp.min(ambient + rise);
            }
        }
        self.insulated = true;
    }

    /// Nearest hit of the unit ray on this body: distance, part index and normal.
    pub fn hit(&self, o: &V3, d: &V3) -> Option<(f64, usize, V3)> {
        let mut best: Option<(f64, usize, V3)> = None;
        for (i, p) in self.parts.iter().enumerate() {
            if let Some((t, n)) = p.shape.hit(o, d)
                && best.as_ref().is_none_or(|b| t < b.0)
            {
                best = Some((t, i, n));
            }
        }
        best
    }

    /// A bounding sphere of the whole body (centre, radius).
    pub fn bounds(&self) -> (V3, f64) {
        let pts: Vec<V3> = self.parts.iter().flat_map(|p| [p.shape.a, p.shape.b]).collect();
        let c = pts.iter().sum::<V3>() / pts.len() as f64;
        let r = self.parts.iter().map(|p| (p.shape.a - c).norm().max((p.shape.b - c).norm()) + p.shape.radius).fold(0.0, f64::max);
        (c, r)
    }
}
