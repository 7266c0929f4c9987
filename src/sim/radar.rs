//! The radar: a sensor beside the camera, by default a single-chip 60-69 GHz one seeing to 12 m
//! (the paper's indoor radar: [`Profile::ROOM`]); with `--conditions longrange` a 77 GHz
//! long-range one seeing to 50 m ([`Profile::LONG`]). Its point cloud holds returns from the
//! people's bodies (more for moving people, fewer with distance), static clutter on walls,
//! furniture and cars, multipath ghosts of the bodies mirrored through walls and the floor (the
//! ground alone for the long-range radar), and a little uniform noise; every point
//! carries range and (coarser in elevation) angle noise, the profile's unless the rig sets its own
//! ([`Rig::with_angle_noise`], `utm simulate --radar-angle-noise`). With the `still` and `multipath`
//! conditions, people keeping still return few points (static clutter removal) and bodies smear
//! into the side walls of narrow rooms.
//!
//! Radar frame: x right, y forward (boresight), z up, metres.

use nalgebra::{Matrix3, Matrix3x4, Rotation3};

use super::body::Pose;
use super::geom::{intrinsics, HEIGHT, V3, WIDTH};
use super::rand::Rng;
use super::scene::{Scene, Sheet};
use crate::error::Result;
use crate::pre::calib::Calibration;

/// The depth, metres, that the simulated calibration maps to 1.0 (its `max_range`) unless a rig
/// says another ([`Rig::with_max_range`]): the room radar's range. Returns from farther (the
/// long-range radar's) are then clamped to 1 in the image.
pub const MAX_RANGE: f64 = crate::pre::calib::DEFAULT_MAX_RANGE;
const AZIMUTH_FOV: f64 = 60.0;
/// Both radars' angle noise, one sigma, degrees (azimuth, elevation): data-sheet figures for
/// single-chip radars with few virtual channels in elevation, not measured.
const ANGLE_NOISE: (f64, f64) = (1.2, 3.0);
/// The largest angle noise a rig may set, degrees (beyond it a return says nothing of where it was).
pub const MAX_ANGLE_NOISE: f64 = 30.0;

/// What kind of radar made a frame's point cloud: its field of view and how many returns a body
/// gives at a distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Profile {
    /// The nearest and farthest range reported, metres.
    pub range: (f64, f64),
    /// Half the elevation field of view, degrees (azimuth is +-60 for both).
    pub elevation_fov: f64,
    /// Returns per unit of sensitivity from a standing body at `d` metres: `min((scale / d)^power, cap)`,
    /// floored at `floor` (the room radar's CFAR keeps a few points at any range it sees).
    falloff: (f64, f64, f64, f64),
    /// The range of the per-frame sensitivity (returns from a standing body at the reference distance).
    sensitivity: (f64, f64),
    /// Whether ghosts are mirrored through the walls and the ground, or through the ground only.
    walls_mirror: bool,
    /// One sigma of the angle noise on every point, degrees: (azimuth, elevation).
    pub angle_noise: (f64, f64),
}

impl Profile {
    /// A single-chip 60-69 GHz radar (the paper's Vayyar-class sensor): 0.3-12 m, +-25 degrees in
    /// elevation, many points per body up close.
    pub const ROOM: Profile = Profile {
        range: (0.3, MAX_RANGE),
        elevation_fov: 25.0,
        falloff: (4.0, 1.0, 2.5, 0.4),
        sensitivity: (60.0, 220.0),
        walls_mirror: true,
        angle_noise: ANGLE_NOISE,
    };
    /// A 77 GHz long-range radar as street and traffic sensors carry (AWR1843-class, not a
    /// measured one): 0.5-50 m, +-15 degrees in elevation, returns falling with the square of
    /// range (a few from a person at 30-40 m), ghosts through the ground only.
    pub const LONG: Profile = Profile {
        range: (0.5, 50.0),
        elevation_fov: 15.0,
        falloff: (6.0, 2.0, 2.0, 0.0),
        sensitivity: (40.0, 140.0),
        walls_mirror: false,
        angle_noise: ANGLE_NOISE,
    };

    /// Body returns per unit of sensitivity at `d` metres.
    fn density(&self, d: f64) -> f64 {
        let (scale, power, cap, floor) = self.falloff;
        (scale / d).powf(power).clamp(floor, cap)
    }
}

/// The radar's mounting relative to the thermal camera: `p_cam = r * p_radar + t`.
#[derive(Clone, Debug)]
pub struct Rig {
    /// The rotation from radar axes to camera axes.
    pub r: Matrix3<f64>,
    /// The radar's origin in camera coordinates, metres.
    pub t: V3,
    /// The calibration's `max_range`: the depth, metres, written as 1.0 in the radar channel.
    pub max_range: f64,
    /// The radar's angle noise, degrees (azimuth, elevation), where it is not its profile's
    /// ([`Rig::with_angle_noise`]).
    pub angle_noise: Option<(f64, f64)>,
}

impl Rig {
    /// A rig: the radar a few centimetres below the camera, aligned within a degree or two.
    pub fn random(rng: &mut Rng) -> Self {
        // Radar axes in camera coordinates: x -> x, y (forward) -> z, z (up) -> -y.
        let axes = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let deg = |rng: &mut Rng| rng.range(-1.5, 1.5f64).to_radians();
        let small = Rotation3::from_euler_angles(deg(rng), deg(rng), deg(rng));
        let t = V3::new(rng.range(-0.04, 0.04), rng.range(0.03, 0.08), rng.range(-0.02, 0.02));
        Rig { r: small.matrix() * axes, t, max_range: MAX_RANGE, angle_noise: None }
    }

    /// This rig with its calibration mapping `max_range` metres to a full radar channel (a
    /// long-range radar's returns then keep their depth beyond the room radar's 12 m); a scale
    /// no calibration may hold is the calibration's error.
    pub fn with_max_range(self, max_range: f64) -> Result<Self> {
        let rig = Rig { max_range, ..self };
        rig.calibration().validated("the simulated rig")?;
        Ok(rig)
    }

    /// This rig with a radar that measures angles with `azimuth` and `elevation` degrees of noise
    /// (one sigma) whatever its profile: a finer or coarser sensor than the modelled ones. Each
    /// must lie in 0..=[`MAX_ANGLE_NOISE`].
    pub fn with_angle_noise(self, azimuth: f64, elevation: f64) -> Result<Self> {
        for (name, v) in [("azimuth", azimuth), ("elevation", elevation)] {
            if !(0.0..=MAX_ANGLE_NOISE).contains(&v) {
                let reason = format!("{name} noise {v} degrees is outside 0 to {MAX_ANGLE_NOISE}");
                return Err(crate::error::UtmError::setting("radar angle noise", reason));
            }
        }
        Ok(Rig { angle_noise: Some((azimuth, elevation)), ..self })
    }

    /// The angle noise, degrees (azimuth, elevation), of this rig's radar of kind `profile`.
    pub fn angle_noise(&self, profile: &Profile) -> (f64, f64) {
        self.angle_noise.unwrap_or(profile.angle_noise)
    }

    /// The calibration file's content for this rig.
    pub fn calibration(&self) -> Calibration {
        let mut t = Matrix3x4::zeros();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        t.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t);
        Calibration { k: intrinsics(), t, width: WIDTH, height: HEIGHT, max_range: self.max_range, thermal_range: None }
    }

    fn to_radar(&self, scene: &Scene, world: &V3) -> V3 {
        self.r.transpose() * (scene.camera.to_camera(world) - self.t)
    }

    fn origin(&self, scene: &Scene) -> V3 {
        scene.camera.to_world(&self.t)
    }
}

/// One frame's point cloud and, per person, how many of its points came from that body (ghosts
/// excluded).
pub struct Cloud {
    /// Every return (bodies, clutter, ghosts, noise) in the radar's frame, metres.
    pub points: Vec<[f32; 3]>,
    /// Per person of the scene, in order, how many of `points` their body returned.
    pub body_points: Vec<usize>,
}

/// Spherical (range, azimuth, elevation) noise, the angles' `noise` (degrees) as the rig says,
/// and the field-of-view test.
fn observe(p: &V3, radar: &Profile, noise: (f64, f64), rng: &mut Rng) -> Option<[f32; 3]> {
    let r = p.norm();
    let az = p.x.atan2(p.y);
    let el = (p.z / r).asin();
    let r = r + 0.04 * rng.normal();
    let az = az + noise.0.to_radians() * rng.normal();
    let el = el + noise.1.to_radians() * rng.normal();
    if !(radar.range.0..radar.range.1).contains(&r) || az.abs() > AZIMUTH_FOV.to_radians() || el.abs() > radar.elevation_fov.to_radians() {
        return None;
    }
    let ground = r * el.cos();
    Some([(ground * az.sin()) as f32, (ground * az.cos()) as f32, (r * el.sin()) as f32])
}

/// A random point on the side of person `i`'s body that faces the radar.
fn body_point(scene: &Scene, i: usize, radar: &V3, rng: &mut Rng) -> Option<V3> {
    let parts = &scene.people[i].parts;
    let areas: Vec<f64> = parts.iter().map(|p| p.shape.area()).collect();
    for _ in 0..20 {
        let c = &parts[rng.weighted(&areas)].shape;
        let n = V3::from(rng.unit());
        let p = c.a + (c.b - c.a) * rng.f64() + n * c.radius;
        if n.dot(&(radar - p)) > 0.0 {
            return Some(p);
        }
    }
    None
}

/// A random point on a wall, the floor or a piece of furniture (world coordinates).
fn clutter_point(scene: &Scene, reach: f64, rng: &mut Rng) -> V3 {
    let far = scene.depth.min(reach);
    let (side, back) = (far * scene.ceiling.min(3.0), (scene.right - scene.left) * scene.ceiling.min(3.0));
    let mut weights = vec![side, side, if scene.depth < reach { back } else { 0.0 }, 0.3 * side];
    for o in &scene.objects {
        let e = o.shape.hi - o.shape.lo;
        weights.push(
            (e.x * e.y + e.z * e.y + e.x * e.z)
                * match (o.metal, o.sheet) {
                    (true, _) => 8.0,
                    (false, Some(Sheet::Glass)) => 0.5,
                    (false, Some(Sheet::Curtain)) => 0.2,
                    (false, None) => 3.0,
                },
        );
    }
    let y = rng.range(0.0, scene.ceiling.min(3.0));
    match rng.weighted(&weights) {
        0 => V3::new(scene.left, y, rng.range(0.5, far)),
        1 => V3::new(scene.right, y, rng.range(0.5, far)),
        2 => V3::new(rng.range(scene.left, scene.right), y, scene.depth),
        3 => V3::new(rng.range(scene.left, scene.right), 0.0, rng.range(0.5, far)),
        k => {
            let s = &scene.objects[k - 4].shape;
            let mut p = V3::new(rng.range(s.lo.x, s.hi.x), rng.range(s.lo.y, s.hi.y), rng.range(s.lo.z, s.hi.z));
            let axis = rng.int(0, 2);
            p[axis] = if rng.chance(0.5) { s.lo[axis] } else { s.hi[axis] };
            p
        }
    }
}

/// Mirror a world point through the left, right or back wall or the floor (a multipath ghost).
fn mirror(scene: &Scene, p: &V3, which: usize) -> V3 {
    match which {
        0 => V3::new(2.0 * scene.left - p.x, p.y, p.z),
        1 => V3::new(2.0 * scene.right - p.x, p.y, p.z),
        2 => V3::new(p.x, p.y, 2.0 * scene.depth - p.z),
        _ => V3::new(p.x, -p.y, p.z),
    }
}

/// Corridor multipath: a share of the body's returns arrive by a side wall, so the radar places
/// them on the way to the wall, on it, or behind it (the person smeared into the wall).
fn smear(scene: &Scene, rig: &Rig, radar: &Profile, body: &[V3], rng: &mut Rng, points: &mut Vec<[f32; 3]>) {
    let noise = rig.angle_noise(radar);
    for p in body {
        if !rng.chance(scene.multipath) {
            continue;
        }
        let wall = if p.x - scene.left < scene.right - p.x { scene.left } else { scene.right };
        let x = p.x + (wall - p.x) * rng.range(0.3, 1.6);
        if let Some(q) = observe(&rig.to_radar(scene, &V3::new(x, p.y, p.z + rng.range(-0.3, 0.3))), radar, noise, rng) {
            points.push(q);
        }
    }
}

/// The point cloud that a radar of kind `profile` makes of a scene.
pub fn point_cloud(scene: &Scene, rig: &Rig, profile: &Profile, rng: &mut Rng) -> Cloud {
    let radar = rig.origin(scene);
    let noise = rig.angle_noise(profile);
    let mut points = Vec::new();
    let mut body_points = Vec::new();
    let mut bodies = Vec::new();
    let sensitivity = rng.range(profile.sensitivity.0, profile.sensitivity.1);
    for (i, person) in scene.people.iter().enumerate() {
        let dist = (V3::new(person.x, 1.0, person.z) - radar).norm();
        let motion = match person.pose {
            Pose::Walking => 1.6,
            Pose::Standing => 1.0,
            Pose::Sitting => 0.7,
            Pose::Lying => 0.5,
        } * if person.still { rng.range(0.02, 0.12) } else { 1.0 };
        let n = rng.poisson(sensitivity * motion * profile.density(dist));
        let mut kept = 0;
        let mut body = Vec::new();
        for _ in 0..n {
            let Some(p) = body_point(scene, i, &radar, rng) else { continue };
            body.push(p);
            if let Some(q) = observe(&rig.to_radar(scene, &p), profile, noise, rng) {
                points.push(q);
                kept += 1;
            }
        }
        body_points.push(kept);
        if rng.chance(0.5) && !body.is_empty() {
            let which = if profile.walls_mirror { rng.int(0, 3) } else { 3 };
            let share = rng.range(0.1, 0.35);
            for p in body.iter().filter(|_| rng.chance(share)).copied().collect::<Vec<_>>() {
                if let Some(q) = observe(&rig.to_radar(scene, &mirror(scene, &p, which)), profile, noise, rng) {
                    points.push(q);
                }
            }
        }
        bodies.push(body);
    }
    for _ in 0..rng.int(80, 1200) {
        let p = clutter_point(scene, profile.range.1, rng);
        if let Some(q) = observe(&rig.to_radar(scene, &p), profile, noise, rng) {
            points.push(q);
        }
    }
    for _ in 0..rng.int(10, 80) {
        let r = rng.range(profile.range.0, profile.range.1);
        let p = V3::new(r * rng.range(-0.8, 0.8), r, r * rng.range(-0.4, 0.4));
        if let Some(q) = observe(&p, profile, noise, rng) {
            points.push(q);
        }
    }
    // Last, so a frame's other points are those it has without multipath.
    if scene.multipath > 0.0 {
        for body in &bodies {
            smear(scene, rig, profile, body, rng, &mut points);
        }
    }
    Cloud { points, body_points }
}
