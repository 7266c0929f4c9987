//! Geometry of the simulated world: the thermal camera (Boson 640, 95 degree horizontal field of
//! view, OpenCV pixel-centre convention), rays, and the primitives scenes are built of (capsules for
//! bodies, boxes for furniture, planes for the room).
//!
//! World frame: X right, Y up, Z forward along the floor; the camera stands at (0, height, 0) looking
//! along +Z, pitched down by `pitch`. Camera frame: x right, y down, z forward.

use nalgebra::{Matrix3, Vector3};

/// A 3-vector: a point (metres) or a direction, in world, camera or radar coordinates.
pub type V3 = Vector3<f64>;

/// Thermal frame width and height (FLIR Boson 640).
pub const WIDTH: u32 = 640;
/// Thermal frame height, pixels.
pub const HEIGHT: u32 = 512;
/// Horizontal field of view of the simulated lens, degrees.
pub const HFOV_DEG: f64 = 95.0;

/// The intrinsic matrix of the simulated thermal camera.
pub fn intrinsics() -> Matrix3<f64> {
    let f = f64::from(WIDTH) / 2.0 / (HFOV_DEG.to_radians() / 2.0).tan();
    let (cx, cy) = (f64::from(WIDTH) / 2.0 - 0.5, f64::from(HEIGHT) / 2.0 - 0.5);
    Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)
}

/// The camera's pose in the world.
#[derive(Clone, Debug)]
pub struct Camera {
    /// The optical centre, world coordinates (metres).
    pub centre: V3,
    /// Camera axes in world coordinates.
    pub x: V3,
    /// The camera's y axis (down the image).
    pub y: V3,
    /// The camera's z axis (the optical axis, forward).
    pub z: V3,
    /// The intrinsic matrix, pixels ([`intrinsics`]).
    pub k: Matrix3<f64>,
}

impl Camera {
    /// A camera at (0, `height`, 0) (metres) looking along +Z, pitched down by `pitch` (radians),
    /// with the simulated lens's [`intrinsics`].
    pub fn new(height: f64, pitch: f64) -> Self {
        let (s, c) = pitch.sin_cos();
        Camera { centre: V3::new(0.0, height, 0.0), x: V3::new(1.0, 0.0, 0.0), y: V3::new(0.0, -c, -s), z: V3::new(0.0, -s, c), k: intrinsics() }
    }

    /// How far the optical axis looks below the horizon, degrees.
    pub fn pitch_degrees(&self) -> f64 {
        (-self.z.y).atan2(self.z.x.hypot(self.z.z)).to_degrees()
    }

    /// World point in camera coordinates.
    pub fn to_camera(&self, p: &V3) -> V3 {
        let d = p - self.centre;
        V3::new(d.dot(&self.x), d.dot(&self.y), d.dot(&self.z))
    }

    /// Camera coordinates back to the world.
    pub fn to_world(&self, c: &V3) -> V3 {
        self.centre + self.x * c.x + self.y * c.y + self.z * c.z
    }

    /// Pixel coordinates (u, v) of a world point in front of the camera.
    pub fn project(&self, p: &V3) -> Option<(f64, f64, f64)> {
        let c = self.to_camera(p);
        if c.z <= 1e-6 {
            return None;
        }
        let uv = self.k * c;
        Some((uv.x / uv.z, uv.y / uv.z, c.z))
    }

    /// The unit world direction through pixel (u, v).
    pub fn ray(&self, u: f64, v: f64) -> V3 {
        let (fx, fy, cx, cy) = (self.k[(0, 0)], self.k[(1, 1)], self.k[(0, 2)], self.k[(1, 2)]);
        (self.x * ((u - cx) / fx) + self.y * ((v - cy) / fy) + self.z).normalize()
    }
}

/// A capsule: the points within `radius` of the segment `a`-`b`.
#[derive(Clone, Debug)]
pub struct Capsule {
    /// One end of the segment, world coordinates (metres).
    pub a: V3,
    /// The other end (`a` itself for a sphere).
    pub b: V3,
    /// Radius, metres.
    pub radius: f64,
}

impl Capsule {
    /// Distance along the unit ray `o + t d` to the first surface hit, and the surface normal there.
    pub fn hit(&self, o: &V3, d: &V3) -> Option<(f64, V3)> {
        let ba = self.b - self.a;
        let oa = o - self.a;
        let baba = ba.dot(&ba);
        let bard = ba.dot(d);
        let baoa = ba.dot(&oa);
        let r2 = self.radius * self.radius;
        if baba > 1e-12 {
            let qa = baba - bard * bard;
            let qb = baba * d.dot(&oa) - baoa * bard;
            let qc = baba * oa.dot(&oa) - baoa * baoa - r2 * baba;
            let disc = qb * qb - qa * qc;
            if disc >= 0.0 && qa > 1e-12 {
                let t = (-qb - disc.sqrt()) / qa;
                let along = baoa + t * bard;
                if t > 0.0 && along > 0.0 && along < baba {
                    let p = o + d * t;
                    let axis = self.a + ba * (along / baba);
                    return Some((t, (p - axis) / self.radius));
                }
            }
        }
        // The end caps: the sphere at whichever end the ray meets first.
        let mut best: Option<(f64, V3)> = None;
        for c in [self.a, self.b] {
            let oc = o - c;
            let b = oc.dot(d);
            let disc = b * b - (oc.dot(&oc) - r2);
            if disc < 0.0 {
                continue;
            }
            let t = -b - disc.sqrt();
            if t > 0.0 && best.as_ref().is_none_or(|(bt, _)| t < *bt) {
                best = Some((t, (o + d * t - c) / self.radius));
            }
        }
        best
    }

    /// Surface area (the cylinder and the two half spheres).
    pub fn area(&self) -> f64 {
        let len = (self.b - self.a).norm();
        std::f64::consts::TAU * self.radius * len + 4.0 * std::f64::consts::PI * self.radius * self.radius
    }
}

/// An axis-aligned box.
#[derive(Clone, Debug)]
pub struct Cuboid {
    /// The corner of least X, Y and Z, world coordinates (metres).
    pub lo: V3,
    /// The corner of greatest X, Y and Z, world coordinates (metres).
    pub hi: V3,
}

impl Cuboid {
    /// Distance to the first hit of the unit ray and the index of the face's axis (0 X, 1 Y, 2 Z).
    pub fn hit(&self, o: &V3, d: &V3) -> Option<(f64, usize)> {
        let (mut t0, mut t1, mut axis) = (0.0f64, f64::INFINITY, 0);
        for i in 0..3 {
            if d[i].abs() < 1e-12 {
                if o[i] < self.lo[i] || o[i] > self.hi[i] {
                    return None;
                }
                continue;
            }
            let (mut a, mut b) = ((self.lo[i] - o[i]) / d[i], (self.hi[i] - o[i]) / d[i]);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            if a > t0 {
                t0 = a;
                axis = i;
            }
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
        (t0 > 0.0).then_some((t0, axis))
    }

    /// Whether the footprint (X, Z) comes within `margin` of the point (x, z).
    pub fn near_footprint(&self, x: f64, z: f64, margin: f64) -> bool {
        x > self.lo.x - margin && x < self.hi.x + margin && z > self.lo.z - margin && z < self.hi.z + margin
    }
}
