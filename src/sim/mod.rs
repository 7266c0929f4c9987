//! The scene simulator behind `utm simulate`: paired thermal frames and radar point clouds with
//! ground-truth person boxes, deterministic for a seed.
//!
//! - [`scene`]: rooms, furniture, heat sources, and where the people are;
//! - [`street`]: streets outdoors by day and night (`--conditions outdoor`);
//! - [`body`]: people as capsules in four poses with skin and clothing temperatures;
//! - [`render`]: the thermal camera (ray casting, optics, noise, 16-bit counts) and the boxes;
//! - [`camera`]: other cameras' sensors, optics, palettes and files (`--conditions camera`);
//! - [`radar`]: the radar rig, its calibration, the two kinds of radar and their point clouds;
//! - [`dataset`]: the files a dataset is made of.

pub mod agc;
#[cfg(feature = "ros")]
pub mod bag;
pub mod body;
pub mod camera;
pub mod conditions;
pub mod dataset;
pub mod fog;
pub mod geom;
pub mod mix;
pub mod radar;
pub mod rand;
pub mod render;
pub mod scene;
pub mod street;

use image::{DynamicImage, GrayImage, ImageBuffer, Luma, RgbImage};

use crate::pre::{thermal::thermal_to_gray, Frame, Palette};
use body::Pose;
use geom::{HEIGHT, WIDTH};
pub use mix::Mix;
use radar::Rig;
use rand::Rng;
use render::Hit;
use scene::{Scene, Sheet};

/// Share of frames without anyone in them.
pub const EMPTY_SHARE: f64 = 0.08;
/// People smaller than this (box height in pixels) or more hidden than this are not placed.
pub const MIN_BOX_HEIGHT: f64 = 14.0;
/// The least share (0-1) of a person's pixels that the camera sees or that a glass sheet or
/// curtain hides (the radar sees those) for them to be placed.
pub const MIN_VISIBLE: f64 = 0.3;

/// One person's ground truth.
#[derive(Clone, Debug)]
pub struct Label {
    /// Class index (0, person).
    pub class: usize,
    /// The box (x1, y1, x2, y2) in thermal pixels, pixel `u` spanning [u, u + 1).
    pub bbox: [f64; 4],
    /// What the person is doing.
    pub pose: Pose,
    /// Floor distance from the camera, metres.
    pub distance: f64,
    /// Share of the body's pixels not hidden by something nearer.
    pub visible: f64,
    /// Share of the body's pixels hidden by a glass sheet (seen by the radar, not the camera).
    pub behind_glass: f64,
    /// Share of the body's pixels hidden by a curtain (seen by the radar, not the camera).
    pub behind_curtain: f64,
    /// Under a blanket or in thick clothing.
    pub insulated: bool,
    /// Radar points returned by this body (in the radar's field of view, ghosts excluded).
    pub radar_points: usize,
}

/// One simulated frame: both sensors, the pseudo-RGB image of the dataset, and the labels.
pub struct SimFrame {
    /// The scene, less the people too small or too hidden to label.
    pub scene: Scene,
    /// The thermal frame as the camera's 16-bit counts, centikelvin, 640 x 512.
    pub thermal16: ImageBuffer<Luma<u16>, Vec<u16>>,
    /// The 8-bit thermal frame made from `thermal16` by the gain curve `agc`.
    pub thermal8: GrayImage,
    /// The camera's gain curve that made `thermal8` (one of [`agc::CURVES`]).
    pub agc: &'static str,
    /// Whether the camera's defects were added ([`render::sensor_defects`]).
    pub sensor_defects: bool,
    /// The camera drawn for this frame (`--conditions camera`), or None: the simulator's own.
    pub camera: Option<camera::Camera>,
    /// The kind of radar that made `points` (`--conditions longrange`: [`radar::Profile::LONG`]).
    pub radar: radar::Profile,
    /// The radar's angle noise where the rig set one ([`radar::Rig::with_angle_noise`]), degrees
    /// (azimuth, elevation); None: the profile's.
    pub angle_noise: Option<(f64, f64)>,
    /// The fog between the camera and the scene (`--conditions fog`), or None: clear air.
    pub fog: Option<fog::Fog>,
    /// The radar point cloud in the radar's frame (x right, y forward, z up), metres.
    pub points: Vec<[f32; 3]>,
    /// The dataset's pseudo-RGB image: R the radar depth image projected through the rig's
    /// calibration, G = B = `thermal8`.
    pub pseudo_rgb: RgbImage,
    /// The ground truth of each person in `scene`, in the same order.
    pub labels: Vec<Label>,
}

fn people_count(rng: &mut Rng) -> usize {
    rng.weighted(&[EMPTY_SHARE, 0.32, 0.28, 0.2, 0.12])
}

/// The pixels of person `i`'s box where the camera sees a glass sheet with the body behind it.
fn behind_sheet(scene: &Scene, frame: &render::Render, i: usize, b: &[f64; 4], sheet: Sheet) -> usize {
    let glass = |h: &Hit| matches!(h, Hit::Object(k) if scene.objects[*k].sheet == Some(sheet));
    let o = scene.camera.centre;
    let w = WIDTH as usize;
    let mut n = 0;
    for v in b[1] as usize..b[3] as usize {
        for u in b[0] as usize..b[2] as usize {
            if glass(&frame.hits[v * w + u]) && scene.people[i].hit(&o, &scene.camera.ray(u as f64, v as f64)).is_some() {
                n += 1;
            }
        }
    }
    n
}

/// A kept person's box and the shares of their pixels the camera sees, that a glass sheet hides
/// and that a curtain hides.
type Kept = ([f64; 4], f64, f64, f64);

/// Drop the people who are too small or too hidden to label (a body behind glass counts as seen:
/// the radar sees it); returns the render of what is left and the people kept.
fn settle(scene: &mut Scene) -> (render::Render, Vec<Kept>) {
    loop {
        let boxes: Vec<Option<([f64; 4], usize)>> = (0..scene.people.len()).map(|i| render::person_box(scene, i)).collect();
        let small = boxes.iter().position(|b| b.is_none_or(|(b, _)| b[3] - b[1] < MIN_BOX_HEIGHT));
        if let Some(i) = small {
            scene.people.remove(i);
            continue;
        }
        let plain: Vec<Option<[f64; 4]>> = boxes.iter().map(|b| b.map(|(b, _)| b)).collect();
        let frame = render::render(scene, &plain);
        let has = |s: Sheet| scene.objects.iter().any(|o| o.sheet == Some(s));
        let (glass, curtain) = (has(Sheet::Glass), has(Sheet::Curtain));
        let shares: Vec<(f64, f64, f64)> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let (b, n) = b.expect("kept");
                let seen = frame.hits.iter().filter(|h| **h == Hit::Person(i)).count();
                let hidden = |on: bool, s: Sheet| if on { behind_sheet(scene, &frame, i, &b, s) as f64 / n as f64 } else { 0.0 };
                (seen as f64 / n as f64, hidden(glass, Sheet::Glass), hidden(curtain, Sheet::Curtain))
            })
            .collect();
        if let Some(i) = shares.iter().position(|(v, g, c)| v + g + c < MIN_VISIBLE) {
            scene.people.remove(i);
            continue;
        }
        let kept = boxes.into_iter().zip(shares).map(|(b, (v, g, c))| (b.expect("kept").0, v, g, c)).collect();
        return (frame, kept);
    }
}

/// Frame `index` of the dataset with seed `seed`, seen through `rig`, with the added conditions
/// `mix` draws (none: the frames the simulator always wrote for this seed).
pub fn simulate_frame(seed: u64, index: u64, rig: &Rig, mix: &Mix) -> SimFrame {
    let mut rng = Rng::for_frame(seed, index);
    let mut scene_rng = rng.fork(1);
    let mut noise_rng = rng.fork(2);
    let mut radar_rng = rng.fork(3);
    let mut mix_rng = rng.fork(4);
    // A street instead of a room, from its own stream, so that rooms stay the rooms they were.
    let mut street_rng = (mix.outdoor > 0.0).then(|| rng.fork(6)).and_then(|mut r| r.chance(mix.outdoor).then_some(r));
    let mut scene = match &mut street_rng {
        Some(r) => Scene::street(r),
        None => Scene::random(&mut scene_rng),
    };
    let n = match &mut street_rng {
        Some(r) => street::people_count(r),
        None => people_count(&mut scene_rng),
    };
    scene.populate(street_rng.as_mut().unwrap_or(&mut scene_rng), n);
    mix.apply(&mut scene, &mut mix_rng);
    let (mut frame, boxes) = settle(&mut scene);
    // Its own stream, so that frames in clear air stay the frames they always were. Labels are
    // kept whatever the fog hides: the radar still sees those people, as behind glass.
    let fog = (mix.fog > 0.0).then(|| rng.fork(8)).and_then(|mut r| r.chance(mix.fog).then(|| fog::Fog::draw(&mut r)));
    if let Some(f) = &fog {
        f.apply(&mut frame.temp, &frame.dist, scene.ambient);
    }
    // Its own stream, so that frames without another camera stay the frames they always were.
    let camera = (mix.camera > 0.0).then(|| rng.fork(5)).and_then(|mut r| r.chance(mix.camera).then(|| camera::Camera::draw(&mut r)));
    let mut counts = match &camera {
        Some(c) => c.sensor_counts(&frame.temp, &mut noise_rng),
        None => render::sensor(&frame.temp, &mut noise_rng),
    };
    let defects = mix.sensor > 0.0 && mix_rng.chance(mix.sensor);
    if defects {
        render::sensor_defects(&mut counts, &mut mix_rng);
    }
    let thermal16 = ImageBuffer::from_raw(WIDTH, HEIGHT, counts).expect("sized");
    let curve = mix.agc_curve(&mut mix_rng);
    let thermal8 = match curve {
        0 => thermal_to_gray(&DynamicImage::ImageLuma16(thermal16.clone()), None, Palette::WhiteHot),
        c => agc::apply(&thermal16, c, &mut mix_rng),
    };
    let thermal8 = match &camera {
        Some(c) => c.save(thermal8),
        None => thermal8,
    };
    // Its own stream too, so that frames with the room radar stay the frames they always were.
    let long = (mix.longrange > 0.0).then(|| rng.fork(7)).is_some_and(|mut r| r.chance(mix.longrange));
    let profile = if long { radar::Profile::LONG } else { radar::Profile::ROOM };
    let cloud = radar::point_cloud(&scene, rig, &profile, &mut radar_rng);
    let calib = rig.calibration();
    let pseudo_rgb = match Frame::from_sensors(&thermal8, &cloud.points, &calib) {
        Ok(Frame::Picture(img)) => img,
        _ => unreachable!("the simulated thermal frame matches the simulated calibration"),
    };
    let labels = scene
        .people
        .iter()
        .zip(&boxes)
        .zip(&cloud.body_points)
        .map(|((p, (bbox, visible, glass, curtain)), pts)| Label {
            class: 0,
            bbox: *bbox,
            pose: p.pose,
            distance: p.x.hypot(p.z),
            visible: *visible,
            behind_glass: *glass,
            behind_curtain: *curtain,
            insulated: p.insulated,
            radar_points: *pts,
        })
        .collect();
    SimFrame {
        scene,
        thermal16,
        thermal8,
        agc: agc::CURVES[curve],
        sensor_defects: defects,
        camera,
        radar: profile,
        angle_noise: rig.angle_noise,
        fog,
        points: cloud.points,
        pseudo_rgb,
        labels,
    }
}
