//! The simulator: same seed, same bytes; boxes where the placed bodies are; radar returns of a body
//! inside its box; the dataset's pseudo-RGB image is exactly what `utm detect` builds from the raw
//! sensor files it wrote.

use std::path::{Path, PathBuf};

use utm::sim::body::{Person, Pose};
use utm::sim::geom::{Camera, HEIGHT, V3, WIDTH};
use utm::sim::rand::Rng;
use utm::sim::scene::Scene;
use utm::sim::{dataset, render, simulate_frame};
use utm::Frame;

/// A box edge may sit this many pixels from the analytic silhouette (pixel sampling of the edge).
const BOX_EDGE_PX: f64 = 1.5;
/// Share of a body's radar returns that must project inside its box (angle noise moves some out).
const BODY_POINTS_IN_BOX: f64 = 0.75;

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("utm-sim-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn files_under(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in std::fs::read_dir(dir).unwrap() {
        let p = sub.unwrap().path();
        if p.is_dir() {
            out.extend(files_under(&p));
        } else {
            out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_whatever_the_thread_count() {
    let (a, b, c) = (temp_dir("a"), temp_dir("b"), temp_dir("c"));
    dataset::write_dataset(&a, 4, 11, &utm::sim::dataset::rig(11), &utm::sim::Mix::default(), 2, &|| ()).unwrap();
    dataset::write_dataset(&b, 4, 11, &utm::sim::dataset::rig(11), &utm::sim::Mix::default(), 1, &|| ()).unwrap();
    dataset::write_dataset(&c, 4, 12, &utm::sim::dataset::rig(12), &utm::sim::Mix::default(), 2, &|| ()).unwrap();
    let (fa, fb, fc) = (files_under(&a), files_under(&b), files_under(&c));
    assert_eq!(fa.len(), 1 + 4 * 6 + 4, "calib.json, six files per frame, index.csv of four sensor folders");
    assert!(fa == fb, "same seed, different bytes");
    assert!(fa.iter().zip(&fc).any(|(x, y)| x.1 != y.1), "another seed gave the same dataset");
    // The stamps: thermal at 9 Hz, each cloud within the jitter of its frame, in both indexes.
    let index = std::fs::read_to_string(a.join("radar/index.csv")).unwrap();
    for (i, line) in index.lines().skip(1).enumerate() {
        let (stamp, file) = line.split_once(',').unwrap();
        let (t, r) = dataset::frame_stamps(11, i as u64);
        assert_eq!((stamp.parse::<u64>().unwrap(), file), (r, format!("{}.csv", dataset::frame_name(11, i as u64)).as_str()));
        assert_eq!(t, dataset::FIRST_STAMP_NS + i as u64 * dataset::THERMAL_PERIOD_NS);
        assert!(r.abs_diff(t) <= dataset::RADAR_JITTER_NS);
    }
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// An empty room with one person standing `z` metres ahead of a level camera.
fn one_person_scene(z: f64, x: f64) -> Scene {
    let mut rng = Rng::for_frame(5, 0);
    let mut s = Scene::random(&mut rng);
    (s.left, s.right, s.depth, s.ceiling) = (-8.0, 8.0, 15.0, 3.0);
    s.objects.clear();
    s.patches.clear();
    s.hotspots.clear();
    s.lamps.clear();
    s.camera = Camera::new(1.6, 0.0);
    s.people = vec![Person::new(Pose::Standing, x, z, &mut rng, s.ambient)];
    s
}

#[test]
fn boxes_fit_the_bodies_placed() {
    for (z, x) in [(3.0, 0.0), (5.5, -1.2), (8.0, 2.0)] {
        let s = one_person_scene(z, x);
        let person = &s.people[0];
        let (bbox, pixels) = render::person_box(&s, 0).expect("the person is in view");
        // The silhouette's analytic extent: every capsule's points projected, sampled densely.
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for part in &person.parts {
            let c = &part.shape;
            for k in 0..=20 {
                let axis = c.a + (c.b - c.a) * (f64::from(k) / 20.0);
                for j in 0..64 {
                    let a = f64::from(j) / 64.0 * std::f64::consts::TAU;
                    for e in [-1.0, -0.5, 0.0, 0.5, 1.0f64] {
                        let dir = V3::new(a.cos() * (1.0 - e * e).sqrt(), e, a.sin() * (1.0 - e * e).sqrt());
                        let (u, v, _) = s.camera.project(&(axis + dir * c.radius)).unwrap();
                        lo = [lo[0].min(u), lo[1].min(v)];
                        hi = [hi[0].max(u), hi[1].max(v)];
                    }
                }
            }
        }
        // Pixel u spans [u - 0.5, u + 0.5] in projection coordinates, [u, u + 1) in box coordinates.
        let expect = [lo[0] + 0.5, lo[1] + 0.5, hi[0] + 0.5, hi[1] + 0.5];
        for k in 0..4 {
            assert!((bbox[k] - expect[k]).abs() <= BOX_EDGE_PX, "z {z}: box {bbox:?} vs silhouette {expect:?}");
        }
        // A standing person's box is about height * f / z tall.
        let f = s.camera.k[(0, 0)];
        let tall = bbox[3] - bbox[1];
        assert!((tall / (person.height * f / z) - 1.0).abs() < 0.1, "z {z}: {tall} px for {} m", person.height);
        assert!(pixels > 50);
        // The body is warmer than the room around it in the rendered frame.
        let frame = render::render(&s, &[Some(bbox)]);
        let (w, inside) = (WIDTH as usize, |u: usize, v: usize| frame.hits[v * WIDTH as usize + u] == render::Hit::Person(0));
        let body: Vec<f64> =
            (0..HEIGHT as usize).flat_map(|v| (0..w).map(move |u| (u, v))).filter(|&(u, v)| inside(u, v)).map(|(u, v)| frame.temp[v * w + u]).collect();
        let mean = body.iter().sum::<f64>() / body.len() as f64;
        assert!(mean > s.ambient + 2.0, "body {mean:.1} C in a {:.1} C room", s.ambient);
    }
}

#[test]
fn body_returns_project_into_their_box() {
    let rig = dataset::rig(21);
    let calib = rig.calibration();
    let (mut returns, mut inside, mut people, mut empty) = (0usize, 0usize, 0usize, 0usize);
    for i in 0..40 {
        let f = simulate_frame(21, i, &rig, &utm::sim::Mix::default());
        empty += usize::from(f.labels.is_empty());
        for l in &f.labels {
            people += 1;
            returns += l.radar_points;
            let [x1, y1, x2, y2] = l.bbox;
            inside += f
                .points
                .iter()
                .filter_map(|p| calib.project(*p))
                .filter(|(u, v, _)| (u + 0.5) >= x1 && (u + 0.5) < x2 && (v + 0.5) >= y1 && (v + 0.5) < y2)
                .count();
        }
        assert!(f.points.len() >= 50 && f.points.len() <= 5000, "frame {i}: {} points", f.points.len());
        for l in &f.labels {
            assert!(l.bbox[3] - l.bbox[1] >= utm::sim::MIN_BOX_HEIGHT && l.visible >= utm::sim::MIN_VISIBLE, "{l:?}");
            assert!(l.bbox[0] >= 0.0 && l.bbox[2] <= f64::from(WIDTH) && l.bbox[1] >= 0.0 && l.bbox[3] <= f64::from(HEIGHT));
        }
    }
    assert!(people >= 40, "{people} people in 40 frames");
    assert!(empty < 10, "{empty} empty frames of 40");
    // Points inside boxes include clutter behind the person, so `inside` bounds the body's share from above;
    // the body returns alone are checked through the scene's own count.
    let share = inside as f64 / returns as f64;
    assert!(share >= BODY_POINTS_IN_BOX, "{inside} points inside boxes for {returns} body returns ({share:.2})");
}

#[test]
fn dataset_image_is_what_detect_builds_from_the_raw_files() {
    let dir = temp_dir("raw");
    dataset::write_dataset(&dir, 2, 3, &utm::sim::dataset::rig(3), &utm::sim::Mix::default(), 2, &|| ()).unwrap();
    let from_files = |thermal: &str, name: &str| {
        let t = dir.join(thermal).join(format!("{name}.png"));
        Frame::from_sensor_files(&t, &dir.join("radar").join(format!("{name}.csv")), &dir.join("calib.json"), utm::Palette::Auto).unwrap().picture()
    };
    for i in 0..2 {
        let name = dataset::frame_name(3, i);
        let stored = Frame::from_path(&dir.join("images").join(format!("{name}.png"))).unwrap().picture();
        assert!(from_files("thermal", &name) == stored, "frame {name}: the pseudo-RGB image differs from the sensor files' projection");
        assert!(from_files("thermal8", &name) == stored, "frame {name}: the 8-bit thermal frame differs from the 16-bit one's mapping");
    }
    std::fs::remove_dir_all(dir).ok();
}

/// A dataset simulated with another depth scale writes it into calib.json and its images (the same
/// frames and points otherwise), so that returns beyond 12 m keep their depth.
#[test]
fn a_depth_scale_reaches_the_calibration_and_the_images() {
    let (near, far) = (temp_dir("scale12"), temp_dir("scale50"));
    let mix = utm::sim::Mix::parse("outdoor:1,longrange:1").unwrap();
    dataset::write_dataset(&near, 2, 5, &dataset::rig(5), &mix, 2, &|| ()).unwrap();
    dataset::write_dataset(&far, 2, 5, &dataset::rig(5).with_max_range(50.0).unwrap(), &mix, 2, &|| ()).unwrap();
    let calib = |d: &std::path::Path| utm::pre::Calibration::from_file(&d.join("calib.json")).unwrap();
    assert_eq!((calib(&near).max_range, calib(&far).max_range), (12.0, 50.0));
    for bad in [0.0, -5.0, f64::INFINITY] {
        let e = dataset::rig(5).with_max_range(bad).map(|_| ()).expect_err("no calibration holds it").to_string();
        assert!(e.contains("max_range") && e.contains("positive number of metres"), "{bad}: {e}");
    }
    let name = dataset::frame_name(5, 0);
    let read = |d: &std::path::Path, sub: &str, ext: &str| std::fs::read(d.join(sub).join(format!("{name}.{ext}"))).unwrap();
    assert_eq!(read(&near, "radar", "csv"), read(&far, "radar", "csv"), "the same points");
    assert_eq!(read(&near, "thermal", "png"), read(&far, "thermal", "png"), "the same thermal frame");
    let (a, b) = (
        Frame::from_path(&near.join("images").join(format!("{name}.png"))).unwrap().picture(),
        Frame::from_path(&far.join("images").join(format!("{name}.png"))).unwrap().picture(),
    );
    let deep: Vec<_> = a.pixels().zip(b.pixels()).filter(|(p, _)| p[0] > 0).map(|(p, q)| (p[0], q[0])).collect();
    assert!(!deep.is_empty(), "the street has radar returns");
    assert!(deep.iter().all(|&(p, q)| q <= p), "a longer scale never deepens a return");
    assert!(deep.iter().any(|&(p, q)| p == 255 && q < 255), "returns clamped at 12 m keep a depth at 50 m");
    for d in [near, far] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// Mean grey of a label's box in the 8-bit frame, less the frame's median grey.
fn box_contrast(f: &utm::sim::SimFrame, bbox: [f64; 4]) -> f64 {
    use utm::sim::conditions::{box_mean, median_grey};
    box_mean(&f.thermal8, bbox) - median_grey(&f.thermal8)
}

/// `--conditions`: insulated people keep their place and box but stand out less; a person behind
/// glass stays labelled, the camera sees the sheet over them, and the radar still returns them.
#[test]
fn added_conditions_change_what_they_say_and_nothing_else() {
    let rig = dataset::rig(77);
    let plain = utm::sim::Mix::default();
    let insulated = utm::sim::Mix { insulated: 1.0, ..plain };
    let glass = utm::sim::Mix { glass: 1.0, ..plain };
    let (mut warmer, mut people, mut behind) = (0, 0, 0);
    for i in 0..16 {
        let a = simulate_frame(77, i, &rig, &plain);
        let b = simulate_frame(77, i, &rig, &insulated);
        let boxes = |f: &utm::sim::SimFrame| f.labels.iter().map(|l| l.bbox).collect::<Vec<_>>();
        assert_eq!(boxes(&a), boxes(&b), "frame {i}: insulation moves nobody");
        for (la, lb) in a.labels.iter().zip(&b.labels) {
            if lb.insulated {
                people += 1;
                warmer += usize::from(box_contrast(&a, la.bbox) > box_contrast(&b, lb.bbox));
            }
        }
        let g = simulate_frame(77, i, &rig, &glass);
        assert!(g.labels.iter().all(|l| l.visible + l.behind_glass >= utm::sim::MIN_VISIBLE));
        for l in g.labels.iter().filter(|l| l.behind_glass >= 0.9) {
            behind += 1;
            assert!(l.visible < 0.1 && l.radar_points > 0, "frame {i}: hidden from the camera, seen by the radar: {l:?}");
            assert!(g.scene.objects.iter().any(|o| o.sheet == Some(utm::sim::scene::Sheet::Glass)));
        }
    }
    assert!(people >= 8 && warmer * 10 >= people * 8, "insulated people stand out less: {warmer} of {people}");
    assert!(behind >= 3, "some people are behind glass: {behind}");
}

/// `--conditions reflection`: the same scene, the floor below people warmer (their heat mirrored),
/// nothing else moved; `--conditions agc`: the same counts, another 8-bit curve, recorded.
#[test]
fn reflections_warm_the_floor_below_people_and_agc_curves_are_recorded() {
    let rig = dataset::rig(78);
    let plain = utm::sim::Mix::default();
    let glossy = utm::sim::Mix { reflection: 1.0, ..plain };
    let agc = utm::sim::Mix { agc: 1.0, ..plain };
    let (mut below, mut warmer, mut curves) = (0, 0, std::collections::BTreeSet::new());
    for i in 0..12 {
        let a = simulate_frame(78, i, &rig, &plain);
        let b = simulate_frame(78, i, &rig, &glossy);
        assert_eq!(a.labels.iter().map(|l| l.bbox).collect::<Vec<_>>(), b.labels.iter().map(|l| l.bbox).collect::<Vec<_>>());
        assert_eq!(a.agc, "linear");
        let c = utm::sim::conditions::conditions(&b);
        assert_eq!(c.contains(&"reflection"), !b.labels.is_empty(), "frame {i}: {c:?}");
        // The strip of floor just under each standing person's feet, in counts (centikelvin).
        for l in b.labels.iter().filter(|l| l.pose == utm::sim::body::Pose::Standing && l.visible > 0.9) {
            let [x1, _, x2, y2] = l.bbox.map(|v| v as u32);
            if y2 + 6 >= utm::sim::geom::HEIGHT {
                continue;
            }
            let mean = |f: &utm::sim::SimFrame| {
                let px: Vec<f64> =
                    (x1..x2).flat_map(|x| (y2 + 2..y2 + 6).map(move |y| (x, y))).map(|(x, y)| f64::from(f.thermal16.get_pixel(x, y).0[0])).collect();
                px.iter().sum::<f64>() / px.len() as f64
            };
            below += 1;
            warmer += usize::from(mean(&b) > mean(&a) + 20.0);
        }
        let g = simulate_frame(78, i, &rig, &agc);
        assert_eq!(g.thermal16.as_raw(), a.thermal16.as_raw(), "frame {i}: the counts are the same");
        assert_ne!(g.agc, "linear");
        assert!(utm::sim::conditions::conditions(&g).contains(&"camera_agc"));
        curves.insert(g.agc);
    }
    assert!(below >= 3 && warmer * 10 >= below * 7, "the floor under people is warmer: {warmer} of {below}");
    assert!(curves.len() >= 2, "several curves drawn: {curves:?}");
}

/// `--conditions curtain`: a curtain hides part of someone from the camera, not from the radar;
/// the person keeps their box and label.
#[test]
fn curtains_hide_part_of_someone_from_the_camera_only() {
    let rig = dataset::rig(79);
    let plain = utm::sim::Mix::default();
    let curtain = utm::sim::Mix { curtain: 1.0, ..plain };
    let mut hidden = 0;
    for i in 0..16 {
        let a = simulate_frame(79, i, &rig, &plain);
        let b = simulate_frame(79, i, &rig, &curtain);
        for l in b.labels.iter().filter(|l| l.behind_curtain >= 0.2) {
            hidden += 1;
            assert!(l.radar_points > 0, "frame {i}: the radar sees through: {l:?}");
            assert!(b.scene.objects.iter().any(|o| o.sheet == Some(utm::sim::scene::Sheet::Curtain)));
            assert!(utm::sim::conditions::conditions(&b).contains(&"curtain"));
        }
        if b.labels.len() == a.labels.len() {
            for (la, lb) in a.labels.iter().zip(&b.labels) {
                assert!(lb.visible <= la.visible + 1e-9, "frame {i}: a curtain reveals nobody");
            }
        }
    }
    assert!(hidden >= 4, "some people are partly behind curtains: {hidden}");
}

/// `--conditions still`: the radar returns far fewer points from people keeping still;
/// `--conditions multipath`: narrow rooms gain radar points between the people and the side walls.
#[test]
fn still_people_return_few_points_and_multipath_smears_them_into_walls() {
    let rig = dataset::rig(80);
    let plain = utm::sim::Mix::default();
    let still = utm::sim::Mix { still: 1.0, ..plain };
    let multipath = utm::sim::Mix { multipath: 1.0, ..plain };
    let (mut before, mut after, mut smeared) = (0, 0, 0);
    for i in 0..24 {
        let a = simulate_frame(80, i, &rig, &plain);
        let b = simulate_frame(80, i, &rig, &still);
        for ((la, lb), p) in a.labels.iter().zip(&b.labels).zip(&b.scene.people) {
            if p.still {
                before += la.radar_points;
                after += lb.radar_points;
            }
        }
        let m = simulate_frame(80, i, &rig, &multipath);
        if m.scene.multipath > 0.0 {
            assert!(m.scene.right - m.scene.left < 4.0, "frame {i}: only narrow rooms");
            assert!(utm::sim::conditions::conditions(&m).contains(&"multipath"));
            assert_eq!(m.points[..a.points.len()], a.points[..], "frame {i}: the same points first");
            smeared += usize::from(m.points.len() > a.points.len() + 5);
        }
    }
    assert!(before > 100 && after * 5 < before, "still people return few points: {after} of {before}");
    assert!(smeared >= 2, "narrow rooms gain smeared points: {smeared}");
}

/// `--conditions sensor`: the same scene through a worn camera: counts changed (blur, offsets,
/// dead pixels at the frame's extremes), labels and radar untouched, the condition recorded.
#[test]
fn sensor_defects_change_the_counts_only() {
    let rig = dataset::rig(81);
    let plain = utm::sim::Mix::default();
    let worn = utm::sim::Mix { sensor: 1.0, ..plain };
    for i in 0..4 {
        let a = simulate_frame(81, i, &rig, &plain);
        let b = simulate_frame(81, i, &rig, &worn);
        assert!(b.sensor_defects && !a.sensor_defects);
        assert_eq!(a.points, b.points);
        assert_eq!(a.labels.iter().map(|l| l.bbox).collect::<Vec<_>>(), b.labels.iter().map(|l| l.bbox).collect::<Vec<_>>());
        let changed = a.thermal16.as_raw().iter().zip(b.thermal16.as_raw()).filter(|(x, y)| x != y).count();
        assert!(changed > a.thermal16.as_raw().len() / 2, "frame {i}: {changed} counts changed");
        let (lo, hi) = (b.thermal16.as_raw().iter().min().unwrap(), b.thermal16.as_raw().iter().max().unwrap());
        let stuck = b.thermal16.as_raw().iter().filter(|c| *c == lo || *c == hi).count();
        assert!(stuck >= 50, "frame {i}: dead pixels sit at the extremes ({stuck})");
        assert!(utm::sim::conditions::conditions(&b).contains(&"sensor_defects"));
    }
}

/// `--conditions camera`: the same scene through another camera: labels and radar untouched, the
/// counts those of its sensor (a 160x120 sensor's frame is piecewise smooth at its own pixel
/// size), black-hot frames saved inverted, the camera recorded in the frame's conditions.
#[test]
fn other_cameras_change_the_frame_only() {
    let rig = dataset::rig(82);
    let plain = utm::sim::Mix::default();
    let other = utm::sim::Mix { camera: 1.0, ..plain };
    let mut sensors = std::collections::BTreeSet::new();
    let mut black_hot = 0;
    for i in 0..12 {
        let a = simulate_frame(82, i, &rig, &plain);
        let b = simulate_frame(82, i, &rig, &other);
        let cam = b.camera.expect("every frame draws a camera");
        assert!(a.camera.is_none());
        assert_eq!(a.points, b.points);
        assert_eq!(a.labels.iter().map(|l| l.bbox).collect::<Vec<_>>(), b.labels.iter().map(|l| l.bbox).collect::<Vec<_>>());
        assert_ne!(a.thermal16.as_raw(), b.thermal16.as_raw(), "frame {i}");
        assert!(utm::sim::conditions::conditions(&b).contains(&"other_camera"));
        sensors.insert(cam.sensor);
        // Neighbouring counts inside one 4x4 sensor pixel differ less than across the frame.
        if cam.sensor == (160, 120) {
            let c = b.thermal16.as_raw();
            let step = |dx: usize| (0..512 * 640 - dx).map(|k| (i32::from(c[k]) - i32::from(c[k + dx])).abs()).sum::<i32>();
            assert!(step(1) * 2 < step(4), "frame {i}: a 160x120 sensor's pixels are larger");
        }
        black_hot += usize::from(cam.black_hot);
    }
    assert_eq!(sensors.len(), 3, "12 frames draw every sensor: {sensors:?}");
    assert!((1..12).contains(&black_hot));
}

/// `--conditions outdoor`: streets instead of rooms, by day and by night, recorded as such; the
/// rooms of frames that stay indoors are the rooms they were; the labels fit the people placed
/// (further away than indoors: some beyond 11 m).
#[test]
fn outdoor_frames_are_streets_by_day_and_night() {
    let rig = dataset::rig(83);
    let plain = utm::sim::Mix::default();
    let half = utm::sim::Mix { outdoor: 0.5, ..plain };
    let (mut day, mut night, mut far, mut indoor) = (0, 0, 0, 0);
    for i in 0..16 {
        let b = simulate_frame(83, i, &rig, &half);
        let c = utm::sim::conditions::conditions(&b);
        match b.scene.daylight {
            Some(d) => {
                assert_eq!(b.scene.kind.name(), "street");
                let name = if d == utm::sim::street::Daylight::Day { "outdoor_day" } else { "outdoor_night" };
                assert!(c.contains(&name), "frame {i}: {c:?}");
                day += usize::from(name == "outdoor_day");
                night += usize::from(name == "outdoor_night");
                far += b.labels.iter().filter(|l| l.distance > 11.0).count();
            }
            None => {
                let a = simulate_frame(83, i, &rig, &plain);
                assert_eq!(a.thermal16.as_raw(), b.thermal16.as_raw(), "frame {i}: an indoor frame is unchanged");
                assert!(!c.iter().any(|n| n.starts_with("outdoor")));
                indoor += 1;
            }
        }
        for l in &b.labels {
            assert!(l.bbox[0] >= 0.0 && l.bbox[2] <= 640.0 && l.bbox[3] - l.bbox[1] >= utm::sim::MIN_BOX_HEIGHT);
        }
    }
    assert!(day > 0 && night > 0 && indoor > 0 && far > 0, "{day} day, {night} night, {indoor} indoor frames, {far} people beyond 11 m");
}

/// `--conditions longrange`: on the same streets, the 77 GHz radar returns points from people
/// beyond the room radar's 12 m (none of whom the room radar sees), fewer per body the farther
/// they are, and leaves the camera's frame and the labels' boxes as they were.
#[test]
fn the_long_range_radar_sees_people_the_room_radar_cannot() {
    let rig = dataset::rig(84);
    let street = utm::sim::Mix { outdoor: 1.0, ..utm::sim::Mix::default() };
    let long = utm::sim::Mix { longrange: 1.0, ..street };
    let (mut room_far, mut long_far, mut far_people) = (0, 0, 0);
    let (mut near_points, mut near_people, mut far_points) = (0, 0, 0);
    for i in 0..24 {
        let a = simulate_frame(84, i, &rig, &street);
        let b = simulate_frame(84, i, &rig, &long);
        assert_eq!(a.thermal16.as_raw(), b.thermal16.as_raw(), "frame {i}: the camera is unchanged");
        assert_eq!(a.labels.iter().map(|l| l.bbox).collect::<Vec<_>>(), b.labels.iter().map(|l| l.bbox).collect::<Vec<_>>());
        assert!(utm::sim::conditions::conditions(&b).contains(&"long_range_radar"));
        assert!(!utm::sim::conditions::conditions(&a).contains(&"long_range_radar"));
        for (la, lb) in a.labels.iter().zip(&b.labels) {
            if la.distance > 13.0 {
                far_people += 1;
                room_far += la.radar_points;
                long_far += usize::from(lb.radar_points > 0);
                far_points += lb.radar_points;
            } else if la.distance < 8.0 {
                near_people += 1;
                near_points += lb.radar_points;
            }
        }
    }
    assert!(far_people >= 10 && near_people >= 3, "{far_people} people beyond 13 m, {near_people} within 8 m");
    assert_eq!(room_far, 0, "the room radar sees nobody beyond its range");
    assert!(long_far * 2 >= far_people, "the long-range radar sees most of them: {long_far} of {far_people}");
    assert!(
        near_points * far_people > 4 * far_points * near_people,
        "fewer points per body far away: {near_points}/{near_people} near, {far_points}/{far_people} far"
    );
}

/// `--conditions fog`: on the same streets, the radar and the labels stay as they were, and the
/// camera loses its people's contrast against the air, the more the farther they are.
#[test]
fn fog_hides_far_people_from_the_camera_but_not_from_the_radar() {
    let rig = dataset::rig(85);
    let street = utm::sim::Mix { outdoor: 1.0, longrange: 1.0, ..utm::sim::Mix::default() };
    let foggy = utm::sim::Mix { fog: 1.0, ..street };
    // A person's box mean against the air, in the 16-bit counts (centikelvin).
    let contrast = |f: &utm::sim::SimFrame, b: [f64; 4]| {
        let g = f.thermal16.as_raw();
        let air = (f.scene.ambient + 273.15) * 100.0;
        let [x1, y1, x2, y2] = b.map(|v| v.clamp(0.0, 639.0) as usize);
        let (mut sum, mut n) = (0.0, 0.0);
        for y in y1..y2.max(y1 + 1).min(512) {
            for x in x1..x2.max(x1 + 1) {
                sum += f64::from(g[y * 640 + x]);
                n += 1.0;
            }
        }
        (sum / n - air).abs()
    };
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for i in 0..16 {
        let a = simulate_frame(85, i, &rig, &street);
        let b = simulate_frame(85, i, &rig, &foggy);
        assert_eq!(a.points, b.points, "frame {i}: the radar is unchanged");
        assert_eq!(a.labels.iter().map(|l| l.bbox).collect::<Vec<_>>(), b.labels.iter().map(|l| l.bbox).collect::<Vec<_>>());
        assert!(a.fog.is_none() && b.fog.is_some());
        assert!(utm::sim::conditions::conditions(&b).contains(&"fog") && !utm::sim::conditions::conditions(&a).contains(&"fog"));
        let meta: serde_json::Value = serde_json::from_str(&dataset::scene_json(&b)).unwrap();
        assert!(meta["fog_visibility"].as_f64().is_some_and(|v| (20.0..80.0).contains(&v)), "{meta}");
        for l in &a.labels {
            let kept = contrast(&b, l.bbox) / contrast(&a, l.bbox).max(1.0);
            if l.distance < 8.0 {
                near.push(kept);
            } else if l.distance > 15.0 {
                far.push(kept);
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(near.len() >= 3 && far.len() >= 5, "{} people within 8 m, {} beyond 15 m", near.len(), far.len());
    let (near, far) = (median(&mut near), median(&mut far));
    println!("fog: people within 8 m keep {near:.2} of their contrast against the air, beyond 15 m {far:.2} (medians)");
    assert!(far < 0.7 * near, "far people keep less of their contrast than near ones: {far:.2} against {near:.2}");
    assert!(far < 0.6, "beyond 15 m fog takes most of a person's contrast: {far:.2} kept");
}

/// `--radar-angle-noise`: a radar finer in angle puts far people's returns inside their boxes far
/// more often, on the same streets, with the camera's frame and the boxes unchanged; the frame's
/// record says so; a noise no radar could have is refused by name.
#[test]
fn a_finer_radar_places_far_people_in_their_boxes() {
    let rig = dataset::rig(86);
    let fine = rig.clone().with_angle_noise(0.3, 0.75).unwrap();
    let calib = rig.calibration();
    let streets = utm::sim::Mix { outdoor: 1.0, longrange: 1.0, ..utm::sim::Mix::default() };
    let in_far_boxes = |f: &utm::sim::SimFrame| {
        let far: Vec<_> = f.labels.iter().filter(|l| l.distance > 15.0).map(|l| l.bbox).collect();
        let inside = |(u, v): (f64, f64)| far.iter().any(|b| u + 0.5 >= b[0] && u + 0.5 < b[2] && v + 0.5 >= b[1] && v + 0.5 < b[3]);
        f.points.iter().filter_map(|p| calib.project(*p)).filter(|&(u, v, _)| inside((u, v))).count()
    };
    let (mut coarse_in, mut fine_in, mut far_people) = (0, 0, 0);
    for i in 0..24 {
        let a = simulate_frame(86, i, &rig, &streets);
        let b = simulate_frame(86, i, &fine, &streets);
        assert_eq!(a.thermal16.as_raw(), b.thermal16.as_raw(), "frame {i}: the camera is unchanged");
        assert_eq!(a.labels.iter().map(|l| l.bbox).collect::<Vec<_>>(), b.labels.iter().map(|l| l.bbox).collect::<Vec<_>>());
        far_people += a.labels.iter().filter(|l| l.distance > 15.0).count();
        coarse_in += in_far_boxes(&a);
        fine_in += in_far_boxes(&b);
        assert!(!dataset::scene_json(&a).contains("radar_angle_noise"), "the default records nothing new");
        assert!(dataset::scene_json(&b).contains("\"radar_angle_noise\":[0.3,0.75]"), "{}", dataset::scene_json(&b));
    }
    println!("beyond 15 m, {far_people} people: {coarse_in} returns in their boxes at 1.2,3 degrees, {fine_in} at 0.3,0.75");
    assert!(far_people >= 10, "{far_people} people beyond 15 m");
    assert!(fine_in > 2 * coarse_in, "a radar four times finer: {fine_in} returns in far boxes against {coarse_in}");
    for (az, el) in [(-0.1, 1.0), (1.0, f64::NAN), (31.0, 1.0)] {
        let e = rig.clone().with_angle_noise(az, el).map(|_| ()).expect_err("no radar has it").to_string();
        assert!(e.contains("radar angle noise") && e.contains("outside 0 to 30"), "{az},{el}: {e}");
    }
}

/// `meta/` records the pose of the camera that made the frame (`camera_height`, `camera_pitch`
/// in degrees below the horizon): a camera rebuilt from them is the scene's own, and standing
/// people far enough that their feet span a pixel or two end their boxes where it puts the
/// ground beneath them.
#[test]
fn meta_records_the_camera_pose_the_ground_is_seen_from() {
    let rig = dataset::rig(85);
    let street = utm::sim::Mix { outdoor: 0.7, ..utm::sim::Mix::default() };
    let mut feet = 0;
    for i in 0..12 {
        let f = simulate_frame(85, i, &rig, &street);
        let meta: serde_json::Value = serde_json::from_str(&dataset::scene_json(&f)).unwrap();
        let (height, pitch) = (meta["camera_height"].as_f64().unwrap(), meta["camera_pitch"].as_f64().unwrap());
        assert!((0.0..=30.0).contains(&pitch), "frame {i}: pitch {pitch}");
        let cam = Camera::new(height, pitch.to_radians());
        for (a, b) in [(cam.x, f.scene.camera.x), (cam.y, f.scene.camera.y), (cam.z, f.scene.camera.z), (cam.centre, f.scene.camera.centre)] {
            assert!((a - b).norm() < 1e-9, "frame {i}: {a:?} vs {b:?}");
        }
        for (p, l) in f.scene.people.iter().zip(&f.labels) {
            if p.pose != Pose::Standing || l.visible < 0.99 || l.distance < 10.0 {
                continue;
            }
            let (_, v, _) = cam.project(&V3::new(p.x, 0.0, p.z)).expect("feet ahead of the camera");
            assert!((l.bbox[3] - (v + 0.5)).abs() < 4.0, "frame {i}: box ends at {} px, the ground at {}", l.bbox[3], v + 0.5);
            feet += 1;
        }
    }
    assert!(feet > 0, "no standing, fully visible person beyond 10 m to check");
}
