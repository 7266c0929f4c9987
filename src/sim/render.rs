//! The thermal camera: one ray per pixel through the scene, the surface temperature where it lands
//! (people shaded by emissivity at grazing angles), lens blur, sensor noise and vignetting, and the
//! 16-bit radiometric counts of a Boson in TLinear mode (centikelvin).

use super::geom::{HEIGHT, V3, WIDTH};
use super::rand::Rng;
use super::scene::{Scene, Wall};

/// What a pixel's ray hits first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hit {
    /// A wall, the floor or the ceiling.
    Room,
    /// The object of that index in [`Scene::objects`].
    Object(usize),
    /// A lamp.
    Lamp,
    /// The person of that index in [`Scene::people`].
    Person(usize),
}

/// A rendered frame: the temperature (degrees C) and what each pixel sees.
pub struct Render {
    /// Each pixel's apparent temperature, degrees C, row-major 640 x 512 (`v * WIDTH + u`).
    pub temp: Vec<f64>,
    /// What each pixel's ray hits first, laid out as `temp`.
    pub hits: Vec<Hit>,
    /// How far along each pixel's ray that surface lies, metres, laid out as `temp`.
    pub dist: Vec<f64>,
}

fn room_hit(s: &Scene, o: &V3, d: &V3) -> (f64, Wall) {
    let mut best = (f64::INFINITY, Wall::Back);
    let mut try_plane = |t: f64, w: Wall| {
        if t > 1e-9 && t < best.0 {
            best = (t, w);
        }
    };
    if d.x < 0.0 {
        try_plane((s.left - o.x) / d.x, Wall::Left);
    }
    if d.x > 0.0 {
        try_plane((s.right - o.x) / d.x, Wall::Right);
    }
    if d.z > 0.0 {
        try_plane((s.depth - o.z) / d.z, Wall::Back);
    }
    if d.y < 0.0 {
        try_plane(-o.y / d.y, Wall::Floor);
    }
    if d.y > 0.0 {
        try_plane((s.ceiling - o.y) / d.y, Wall::Ceiling);
    }
    best
}

fn wall_index(w: Wall) -> usize {
    match w {
        Wall::Left => 0,
        Wall::Right => 1,
        Wall::Back => 2,
        Wall::Floor => 3,
        Wall::Ceiling => 4,
    }
}

/// Temperature of the room's surface at `p` on `wall`.
fn surface_temp(s: &Scene, wall: Wall, p: &V3) -> f64 {
    let (a, y) = Scene::wall_coords(wall, p);
    for patch in s.patches.iter().filter(|q| q.wall == wall) {
        if a >= patch.along.0 && a <= patch.along.1 && y >= patch.y.0 && y <= patch.y.1 {
            let fin = if patch.fins { 0.9 + 0.1 * (a * 40.0).sin() } else { 1.0 };
            return s.ambient + (patch.temp - s.ambient) * fin;
        }
    }
    let mut t = s.wall_temp[wall_index(wall)];
    if matches!(wall, Wall::Left | Wall::Right | Wall::Back) {
        t += 0.25 * (p.y - 1.5); // warm air rises
    }
    for (amp, fa, fy, ph) in &s.texture {
        t += amp * (a * fa + ph).sin() * (y * fy + ph * 0.5).cos();
    }
    t + heat(s, p)
}

fn heat(s: &Scene, p: &V3) -> f64 {
    s.hotspots.iter().map(|h| h.rise * (-(p - h.centre).norm_squared() / (2.0 * h.radius * h.radius)).exp()).sum()
}

/// Cast one ray: what it hits, at what distance, and that surface's apparent temperature.
/// Only the people whose bit is set in `people` are tested (the others cannot be on this ray).
/// A glossy floor (`floor_reflectance` > 0) adds that share of what the mirrored ray sees, every
/// person tested: the reflection of someone's heat on the floor, which is not a person.
pub fn cast(s: &Scene, o: &V3, d: &V3, people: u64) -> (Hit, f64, f64) {
    let (hit, t, temp, wall) = cast_once(s, o, d, people);
    if hit != Hit::Room || wall != Wall::Floor || s.floor_reflectance <= 0.0 {
        return (hit, t, temp);
    }
    let p = o + d * t;
    let mirrored = V3::new(d.x, -d.y, d.z);
    let (_, _, seen, _) = cast_once(s, &(p + mirrored * 1e-6), &mirrored, u64::MAX);
    (hit, t, temp + s.floor_reflectance * (seen - temp))
}

fn cast_once(s: &Scene, o: &V3, d: &V3, people: u64) -> (Hit, f64, f64, Wall) {
    let (mut t, wall) = room_hit(s, o, d);
    let mut hit = Hit::Room;
    let mut temp = None;
    for (i, obj) in s.objects.iter().enumerate() {
        if let Some((ti, axis)) = obj.shape.hit(o, d)
            && ti < t
        {
            t = ti;
            hit = Hit::Object(i);
            // The front face is the one facing the camera (-Z).
            let front = axis == 2 && d.z > 0.0;
            temp = Some(if front { obj.front_temp.unwrap_or(obj.temp) } else { obj.temp } + heat(s, &(o + d * ti)));
        }
    }
    for lamp in &s.lamps {
        let oc = o - lamp.centre;
        let b = oc.dot(d);
        let disc = b * b - (oc.norm_squared() - lamp.radius * lamp.radius);
        if disc >= 0.0 {
            let ti = -b - disc.sqrt();
            if ti > 0.0 && ti < t {
                t = ti;
                hit = Hit::Lamp;
                temp = Some(lamp.temp);
            }
        }
    }
    for (i, person) in s.people.iter().enumerate() {
        if people & (1 << i) == 0 {
            continue;
        }
        if let Some((ti, part, n)) = person.hit(o, d)
            && ti < t
        {
            t = ti;
            hit = Hit::Person(i);
            // Emissivity falls at grazing angles: edges look closer to the room's temperature.
            let cos = (-n.dot(d)).clamp(0.0, 1.0);
            let body = person.parts[part].temp;
            temp = Some(s.ambient + (body - s.ambient) * (0.78 + 0.22 * cos));
        }
    }
    let temp = temp.unwrap_or_else(|| surface_temp(s, wall, &(o + d * t)));
    (hit, t, temp, wall)
}

/// Render the scene's temperatures and hit map (no sensor effects); `boxes` are the people's
/// pixel boxes from [`person_box`] (None for one that covers no pixel).
pub fn render(s: &Scene, boxes: &[Option<[f64; 4]>]) -> Render {
    let (w, h) = (WIDTH as usize, HEIGHT as usize);
    let mut temp = vec![0.0; w * h];
    let mut hits = vec![Hit::Room; w * h];
    let mut dist = vec![0.0; w * h];
    let o = s.camera.centre;
    for v in 0..h {
        for u in 0..w {
            let (x, y) = (u as f64, v as f64);
            let mut people = 0u64;
            for (i, b) in boxes.iter().enumerate() {
                if let Some(b) = b
                    && x >= b[0]
                    && x < b[2]
                    && y >= b[1]
                    && y < b[3]
                {
                    people |= 1 << i;
                }
            }
            let d = s.camera.ray(x, y);
            let (hit, along, t) = cast(s, &o, &d, people);
            temp[v * w + u] = t;
            hits[v * w + u] = hit;
            dist[v * w + u] = along;
        }
    }
    Render { temp, hits, dist }
}

/// `src` (`w` x `h`) blurred by the odd-length kernel `k` along rows, then along columns, the
/// edges clamped.
pub fn separable_blur(src: &[f64], w: usize, h: usize, k: &[f64]) -> Vec<f64> {
    let r = k.len() / 2;
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (j, kj) in k.iter().enumerate() {
                    let (xx, yy) = if horizontal { ((x + j).saturating_sub(r).min(w - 1), y) } else { (x, (y + j).saturating_sub(r).min(h - 1)) };
                    acc += kj * src[yy * w + xx];
                }
                out[y * w + x] = acc;
            }
        }
        out
    };
    pass(&pass(src, true), false)
}

/// The camera's optics and sensor: a 3x3 blur, vignetting, pixel and column noise; returns
/// 16-bit counts in centikelvin.
pub fn sensor(temp: &[f64], rng: &mut Rng) -> Vec<u16> {
    let (w, h) = (WIDTH as usize, HEIGHT as usize);
    let blurred = separable_blur(temp, w, h, &[0.25, 0.5, 0.25]);
    let netd = rng.range(0.04, 0.09);
    let columns: Vec<f64> = (0..w).map(|_| 0.03 * rng.normal()).collect();
    let vignette = rng.range(0.3, 1.0);
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    blurred
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let r2 = ((x - cx) / cx).powi(2) + ((y - cy) / cy).powi(2);
            let t = t - vignette * 0.5 * r2 + netd * rng.normal() + columns[i % w];
            ((t + 273.15) * 100.0).round().clamp(0.0, 65535.0) as u16
        })
        .collect()
}

/// A worn or moving camera's defects on its counts (`--conditions sensor`): fixed-pattern noise
/// drifted since the last flat-field correction (row and column offsets up to about 0.3 K), dead
/// and stuck pixels (0.02-0.2% of them, at the frame's extremes), and horizontal motion blur of 3 to
/// 7 pixels, the 9 Hz camera panning.
pub fn sensor_defects(counts: &mut [u16], rng: &mut Rng) {
    let (w, h) = (WIDTH as usize, HEIGHT as usize);
    let drift = rng.range(5.0, 30.0);
    let cols: Vec<f64> = (0..w).map(|_| drift * rng.normal()).collect();
    let rows: Vec<f64> = (0..h).map(|_| 0.5 * drift * rng.normal()).collect();
    let taps = 2 * rng.int(1, 3) + 1;
    let half = taps / 2;
    let src: Vec<f64> = counts.iter().map(|c| f64::from(*c)).collect();
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (x.saturating_sub(half), (x + half).min(w - 1));
            let mean = src[y * w + a..=y * w + b].iter().sum::<f64>() / (b - a + 1) as f64;
            counts[y * w + x] = (mean + cols[x] + rows[y]).round().clamp(0.0, 65535.0) as u16;
        }
    }
    let (lo, hi) = (counts.iter().copied().min().unwrap_or(0), counts.iter().copied().max().unwrap_or(0));
    let dead = (w * h) as f64 * rng.range(0.0002, 0.002);
    for _ in 0..dead as usize {
        let i = rng.int(0, w * h - 1);
        counts[i] = if rng.chance(0.5) { lo } else { hi };
    }
}

/// The amodal mask bounding box of person `i`: cast rays against that body alone over the pixels
/// its bounding sphere covers. Returns (x1, y1, x2, y2) in pixel-edge coordinates (pixel `u` spans
/// [u, u + 1)) and the number of pixels the body covers, or None when it covers none.
pub fn person_box(s: &Scene, i: usize) -> Option<([f64; 4], usize)> {
    let person = &s.people[i];
    let (c, r) = person.bounds();
    let cam = s.camera.to_camera(&c);
    let (w, h) = (WIDTH as i64, HEIGHT as i64);
    let (u0, v0, u1, v1) = if cam.z > r + 0.05 {
        let (u, v, z) = s.camera.project(&c)?;
        let f = s.camera.k[(0, 0)];
        let rp = f * r / (z - r) * 1.2 + 2.0;
        ((u - rp).floor() as i64, (v - rp).floor() as i64, (u + rp).ceil() as i64, (v + rp).ceil() as i64)
    } else {
        (0, 0, w - 1, h - 1)
    };
    let o = s.camera.centre;
    let (mut x1, mut y1, mut x2, mut y2, mut n) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN, 0usize);
    for v in v0.max(0)..=v1.min(h - 1) {
        for u in u0.max(0)..=u1.min(w - 1) {
            if person.hit(&o, &s.camera.ray(u as f64, v as f64)).is_some() {
                x1 = x1.min(u);
                y1 = y1.min(v);
                x2 = x2.max(u);
                y2 = y2.max(v);
                n += 1;
            }
        }
    }
    (n > 0).then(|| ([x1 as f64, y1 as f64, (x2 + 1) as f64, (y2 + 1) as f64], n))
}
