//! Scenes: a room (office, corridor, atrium, kitchen) with walls, furniture and hot or cold things
//! in it (radiators, monitors, ovens, windows, a heated spotlight, ceiling lights), the camera's
//! height and pitch, and 0-4 people who stand, walk, sit or lie, sometimes overlapping. Streets
//! outdoors are built by [`super::street`] on the same planes.

use super::body::{Person, Pose};
use super::geom::{Camera, Cuboid, V3};
use super::rand::Rng;
use super::street::Daylight;

/// The kinds of room the simulator builds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RoomKind {
    /// An office (5-9 m wide): desks with monitors, sometimes a cabinet.
    Office,
    /// A corridor (2-3.2 m wide, 10-20 m deep) with doors along its walls.
    Corridor,
    /// An atrium (12-22 m wide, 6-12 m high): low furniture and a cold window.
    Atrium,
    /// A kitchen (3-5.5 m wide): a counter with an oven, sometimes a fridge and a small hot
    /// appliance.
    Kitchen,
    /// A street outdoors, by day or night ([`Scene::street`]; not one of [`RoomKind::ALL`]).
    Street,
}

impl RoomKind {
    /// Every kind, as [`Scene::random`] draws from them.
    pub const ALL: [RoomKind; 4] = [RoomKind::Office, RoomKind::Corridor, RoomKind::Atrium, RoomKind::Kitchen];

    /// The kind's name in the frames' meta files (`office`, `corridor`, `atrium`, `kitchen`,
    /// `street`).
    pub fn name(self) -> &'static str {
        match self {
            RoomKind::Office => "office",
            RoomKind::Corridor => "corridor",
            RoomKind::Atrium => "atrium",
            RoomKind::Kitchen => "kitchen",
            RoomKind::Street => "street",
        }
    }
}

/// A piece of furniture or an appliance: a box with a surface temperature, optionally a hotter
/// front face (a monitor's screen, an oven's door).
#[derive(Clone, Debug)]
pub struct Object {
    /// The box, world coordinates (metres).
    pub shape: Cuboid,
    /// Surface temperature, degrees C.
    pub temp: f64,
    /// The temperature of the face towards the camera (-Z), degrees C; None: `temp`, like the
    /// other faces.
    pub front_temp: Option<f64>,
    /// Strong radar reflector (metal): more clutter points.
    pub metal: bool,
    /// A sheet opaque in LWIR (the camera sees the sheet, not what is behind it) and nearly
    /// transparent to the radar (fewer clutter returns, bodies behind still seen).
    pub sheet: Option<Sheet>,
}

/// What a radar-transparent sheet is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sheet {
    /// A glass partition or plastic sheet.
    Glass,
    /// A curtain: thin fabric at room temperature, hung over part of the view.
    Curtain,
}

/// A rectangle on a wall plane (a radiator, a window, a door), in that wall's (along, Y) coordinates.
#[derive(Clone, Debug)]
pub struct Patch {
    /// The wall it lies on.
    pub wall: Wall,
    /// Its extent along the wall (from, to), metres: Z on a side wall, X on the back wall.
    pub along: (f64, f64),
    /// Its extent in height (from, to), metres.
    pub y: (f64, f64),
    /// Surface temperature, degrees C.
    pub temp: f64,
    /// Radiator fins: a periodic pattern along the wall.
    pub fins: bool,
}

/// The room's planes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wall {
    /// The plane X = `left`.
    Left,
    /// The plane X = `right`.
    Right,
    /// The plane Z = `depth`.
    Back,
    /// The plane Y = 0.
    Floor,
    /// The plane Y = `ceiling`.
    Ceiling,
}

/// A heated area (a spotlight's warm footprint): Gaussian in distance from `centre`.
#[derive(Clone, Debug)]
pub struct Hotspot {
    /// The centre of the warm area, world coordinates (metres).
    pub centre: V3,
    /// The Gaussian's standard deviation, metres.
    pub radius: f64,
    /// The temperature rise at the centre, kelvin.
    pub rise: f64,
}

/// A small hot source seen directly (a lamp), a sphere.
#[derive(Clone, Debug)]
pub struct Lamp {
    /// The sphere's centre, world coordinates (metres).
    pub centre: V3,
    /// Radius, metres.
    pub radius: f64,
    /// Surface temperature, degrees C.
    pub temp: f64,
}

/// Everything one frame shows.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The kind of room.
    pub kind: RoomKind,
    /// The thermal camera.
    pub camera: Camera,
    /// Room extent: X from `left` to `right`, Z up to `depth`, Y up to `ceiling`.
    pub left: f64,
    /// The right wall's X, metres.
    pub right: f64,
    /// The back wall's Z, metres.
    pub depth: f64,
    /// The ceiling's height, metres.
    pub ceiling: f64,
    /// Room temperature, degrees C.
    pub ambient: f64,
    /// Base temperature of each plane (left, right, back, floor, ceiling).
    pub wall_temp: [f64; 5],
    /// Smooth texture of the walls: (amplitude, spatial frequencies, phases).
    pub texture: Vec<(f64, f64, f64, f64)>,
    /// Furniture, appliances, and any glass sheets and curtains.
    pub objects: Vec<Object>,
    /// Radiators, windows and doors on the walls.
    pub patches: Vec<Patch>,
    /// The warm footprints of heated spotlights.
    pub hotspots: Vec<Hotspot>,
    /// Lamps: heated spotlights and ceiling lights.
    pub lamps: Vec<Lamp>,
    /// The people in the room.
    pub people: Vec<Person>,
    /// How much of the heat above it a glossy floor mirrors (0: matte; `--conditions reflection`).
    pub floor_reflectance: f64,
    /// Share of body returns smeared along the path to the side walls and through them (0: none;
    /// `--conditions multipath`, in narrow rooms).
    pub multipath: f64,
    /// Outdoors: by day or by night ([`super::street`]); None indoors.
    pub daylight: Option<Daylight>,
}

impl Scene {
    /// A random scene.
    pub fn random(rng: &mut Rng) -> Self {
        let kind = RoomKind::ALL[rng.int(0, 3)];
        let (width, depth, ceiling) = match kind {
            RoomKind::Office => (rng.range(5.0, 9.0), rng.range(5.0, 10.0), rng.range(2.6, 3.2)),
            RoomKind::Corridor => (rng.range(2.0, 3.2), rng.range(10.0, 20.0), rng.range(2.5, 3.0)),
            RoomKind::Atrium => (rng.range(12.0, 22.0), rng.range(12.0, 25.0), rng.range(6.0, 12.0)),
            RoomKind::Kitchen => (rng.range(3.0, 5.5), rng.range(4.0, 7.0), rng.range(2.5, 3.0)),
            // Not drawn here (ALL holds the rooms): Scene::street builds streets.
            RoomKind::Street => (rng.range(12.0, 30.0), rng.range(45.0, 80.0), rng.range(8.0, 30.0)),
        };
        let offset = rng.range(-0.3, 0.3) * width;
        let (left, right) = (offset - width / 2.0, offset + width / 2.0);
        let height = rng.range(1.2, if kind == RoomKind::Atrium { 3.5 } else { 2.5 }).min(ceiling - 0.2);
        let pitch = rng.range(0.0, 20.0f64).to_radians();
        let ambient = rng.range(16.0, 27.0);
        let warm_walls = rng.chance(0.15);
        let wall = |rng: &mut Rng| if warm_walls { rng.range(27.0, 31.5) } else { ambient + rng.range(-1.5, 1.5) };
        let wall_temp = [wall(rng), wall(rng), wall(rng), ambient + rng.range(-2.0, 0.5), ambient + rng.range(0.0, 2.0)];
        let texture = (0..4).map(|_| (rng.range(0.1, 0.6), rng.range(0.2, 2.0), rng.range(0.2, 2.0), rng.range(0.0, 6.3))).collect();
        let mut scene = Scene::bare(kind, Camera::new(height, pitch), [left, right, depth, ceiling], ambient, wall_temp, texture);
        scene.furnish(rng);
        scene.heat_sources(rng);
        scene
    }

    /// A scene of `kind` with its camera, extent (left, right, depth, ceiling), temperatures and
    /// wall texture, and nothing in it yet.
    pub fn bare(kind: RoomKind, camera: Camera, extent: [f64; 4], ambient: f64, wall_temp: [f64; 5], texture: Vec<(f64, f64, f64, f64)>) -> Scene {
        let [left, right, depth, ceiling] = extent;
        Scene {
            kind,
            camera,
            left,
            right,
            depth,
            ceiling,
            ambient,
            wall_temp,
            texture,
            objects: Vec::new(),
            patches: Vec::new(),
            hotspots: Vec::new(),
            lamps: Vec::new(),
            people: Vec::new(),
            floor_reflectance: 0.0,
            multipath: 0.0,
            daylight: None,
        }
    }

    /// A glass partition or plastic sheet standing between the camera and person `i` (1-3 m wide,
    /// floor to 2.2 m, at 35-75% of the way to them, clear of everyone else); false when it
    /// would cut through someone, or the person is beyond 9 m (where the radar may not see them
    /// either, and nothing would).
    pub fn add_glass(&mut self, i: usize, rng: &mut Rng) -> bool {
        let (px, pz) = (self.people[i].x, self.people[i].z);
        if px.hypot(pz) > 9.0 {
            return false;
        }
        let f = rng.range(0.35, 0.75);
        let (x, z) = (px * f, pz * f);
        let half = rng.range(0.5, 1.5);
        let cuts = |p: &Person| (p.z - z).abs() < 0.45 && p.x > x - half - 0.45 && p.x < x + half + 0.45;
        if z < 0.9 || self.people.iter().any(cuts) {
            return false;
        }
        let temp = self.ambient + rng.range(-0.5, 1.5);
        let shape = Cuboid { lo: V3::new(x - half, 0.0, z), hi: V3::new(x + half, 2.2_f64.min(self.ceiling), z + 0.02) };
        self.objects.push(Object { shape, temp, front_temp: None, metal: false, sheet: Some(Sheet::Glass) });
        true
    }

    /// Hang a curtain between the camera and person `i`, over one side of them (30 to 80% of
    /// their width, from the floor or knee height up), 0.3 to 1 m in front; false (nothing added)
    /// when it would cut through someone.
    pub fn add_curtain(&mut self, i: usize, rng: &mut Rng) -> bool {
        let p = &self.people[i];
        let (px, pz) = (p.x, p.z);
        let z = pz - rng.range(0.3, 1.0);
        // Over 30 to 80% of a body about 0.5 m wide, from its left or its right.
        let reach = 0.5 * rng.range(0.3, 0.8);
        let width = rng.range(0.8, 1.6);
        let (x0, x1) = if rng.chance(0.5) { (px - 0.25 - width, px - 0.25 + reach) } else { (px + 0.25 - reach, px + 0.25 + width) };
        let cuts = |q: &Person| (q.z - z).abs() < 0.45 && q.x > x0 - 0.45 && q.x < x1 + 0.45;
        if z < 0.9 || self.people.iter().any(cuts) {
            return false;
        }
        let bottom = if rng.chance(0.5) { 0.0 } else { rng.range(0.3, 0.6) };
        let temp = self.ambient + rng.range(-0.3, 0.8);
        let shape = Cuboid { lo: V3::new(x0, bottom, z), hi: V3::new(x1, 2.2_f64.min(self.ceiling), z + 0.01) };
        self.objects.push(Object { shape, temp, front_temp: None, metal: false, sheet: Some(Sheet::Curtain) });
        true
    }

    /// Wall-plane hit: the wall's (along, Y) coordinates of a world point.
    pub fn wall_coords(wall: Wall, p: &V3) -> (f64, f64) {
        match wall {
            Wall::Left | Wall::Right => (p.z, p.y),
            Wall::Back => (p.x, p.y),
            Wall::Floor | Wall::Ceiling => (p.x, p.z),
        }
    }

    /// Add a box (no sheet) with its temperature, hotter front face and radar reflectivity.
    pub(super) fn add_box(&mut self, lo: V3, hi: V3, temp: f64, front_temp: Option<f64>, metal: bool) {
        self.objects.push(Object { shape: Cuboid { lo, hi }, temp, front_temp, metal, sheet: None });
    }

    /// Furniture along the walls, leaving the middle of the room free for people.
    fn furnish(&mut self, rng: &mut Rng) {
        let a = self.ambient;
        let v = V3::new;
        match self.kind {
            RoomKind::Office => {
                for _ in 0..rng.int(1, 4) {
                    let (x0, z0) = self.along_wall(rng, 1.4, 0.75);
                    self.add_box(v(x0, 0.0, z0), v(x0 + 1.4, 0.74, z0 + 0.75), a + rng.range(-0.5, 0.5), None, false);
                    if rng.chance(0.8) {
                        let (mx, mz) = (x0 + rng.range(0.2, 0.8), z0 + 0.3);
                        let screen = rng.range(30.0, 42.0);
                        self.add_box(v(mx, 0.78, mz), v(mx + 0.55, 1.12, mz + 0.05), a + 3.0, Some(screen), true);
                    }
                }
                if rng.chance(0.5) {
                    let (x0, z0) = self.along_wall(rng, 0.8, 0.5);
                    self.add_box(v(x0, 0.0, z0), v(x0 + 0.8, 1.9, z0 + 0.5), a + rng.range(-1.0, 0.3), None, true);
                }
            }
            RoomKind::Kitchen => {
                let z0 = rng.range(1.5, (self.depth - 2.5).max(1.6));
                let (x0, x1) = if rng.chance(0.5) { (self.left, self.left + 0.6) } else { (self.right - 0.6, self.right) };
                self.add_box(v(x0, 0.0, z0), v(x1, 0.9, z0 + 2.4), a + rng.range(-0.5, 0.5), None, false);
                let oven = rng.range(35.0, 80.0);
                self.add_box(v(x0, 0.1, z0 + 0.6), v(x1 + 0.01, 0.8, z0 + 1.2), a + 4.0, Some(oven), true);
                if rng.chance(0.6) {
                    self.add_box(v(self.right - 0.7, 0.0, self.depth - 0.8), v(self.right - 0.05, 1.85, self.depth - 0.1), a - rng.range(0.5, 2.0), None, true);
                }
                if rng.chance(0.5) {
                    self.add_box(v(x0, 0.92, z0 + 1.6), v(x0 + 0.2, 1.15, z0 + 1.8), rng.range(45.0, 90.0), None, true);
                }
            }
            RoomKind::Corridor => {
                for _ in 0..rng.int(0, 3) {
                    let z = rng.range(2.0, self.depth - 1.0);
                    let wall = if rng.chance(0.5) { Wall::Left } else { Wall::Right };
                    let temp = a + rng.range(-1.5, 1.0);
                    self.patches.push(Patch { wall, along: (z, z + 0.9), y: (0.0, 2.05), temp, fins: false });
                }
            }
            RoomKind::Street => {}
            RoomKind::Atrium => {
                for _ in 0..rng.int(0, 3) {
                    let (x0, z0) = (rng.range(self.left + 1.0, self.right - 3.0), rng.range(self.depth * 0.5, self.depth - 1.0));
                    self.add_box(v(x0, 0.0, z0), v(x0 + rng.range(0.6, 2.5), rng.range(0.4, 1.2), z0 + 0.6), a + rng.range(-1.0, 1.0), None, false);
                }
                let wall = [Wall::Left, Wall::Right, Wall::Back][rng.int(0, 2)];
                let span = self.wall_span(wall);
                let x0 = rng.range(span.0, span.1 - 4.0);
                let cold = self.ambient - rng.range(3.0, 10.0);
                self.patches.push(Patch { wall, along: (x0, x0 + rng.range(2.0, 4.0)), y: (0.8, self.ceiling - 0.5), temp: cold, fins: false });
            }
        }
    }

    /// The (x, z) corner of an object of footprint `w` x `d` standing against a side wall.
    fn along_wall(&self, rng: &mut Rng, w: f64, d: f64) -> (f64, f64) {
        let z0 = rng.range(1.0, (self.depth - d - 0.2).max(1.1));
        let x0 = if rng.chance(0.5) { self.left + 0.02 } else { self.right - w - 0.02 };
        (x0, z0)
    }

    /// Range of the `along` coordinate of a wall.
    fn wall_span(&self, wall: Wall) -> (f64, f64) {
        match wall {
            Wall::Left | Wall::Right => (0.5, self.depth),
            _ => (self.left, self.right),
        }
    }

    /// Radiators, windows, a heated spotlight, ceiling lights.
    fn heat_sources(&mut self, rng: &mut Rng) {
        if self.kind != RoomKind::Atrium && rng.chance(0.45) {
            for _ in 0..rng.int(1, 2) {
                let wall = [Wall::Left, Wall::Right, Wall::Back][rng.int(0, 2)];
                let span = self.wall_span(wall);
                let len = rng.range(0.6, 1.6);
                let a0 = rng.range(span.0 + 0.2, (span.1 - len - 0.2).max(span.0 + 0.3));
                self.patches.push(Patch { wall, along: (a0, a0 + len), y: (0.15, 0.75), temp: rng.range(38.0, 65.0), fins: true });
            }
        }
        if rng.chance(0.2) {
            let span = self.wall_span(Wall::Back);
            let a0 = rng.range(span.0, span.1 - 1.5);
            let temp = self.ambient - rng.range(2.0, 8.0);
            self.patches.push(Patch { wall: Wall::Back, along: (a0, a0 + 1.2), y: (1.0, 2.2), temp, fins: false });
        }
        if rng.chance(0.2) {
            // A heated spotlight: a hot lamp and its warm footprint, which compresses the frame's contrast.
            let target = V3::new(rng.range(self.left + 1.0, self.right - 1.0), 0.0, rng.range(2.0, self.depth.min(10.0)));
            let rise = rng.range(5.0, 12.0);
            self.hotspots.push(Hotspot { centre: target, radius: rng.range(0.8, 2.0), rise });
            let lamp = V3::new(target.x + rng.range(-0.5, 0.5), self.ceiling - 0.15, target.z + rng.range(-0.5, 0.5));
            self.lamps.push(Lamp { centre: lamp, radius: 0.12, temp: rng.range(70.0, 120.0) });
        }
        if matches!(self.kind, RoomKind::Corridor | RoomKind::Office) && rng.chance(0.5) {
            let mut z = rng.range(1.5, 3.0);
            while z < self.depth {
                let x = (self.left + self.right) / 2.0;
                self.lamps.push(Lamp { centre: V3::new(x, self.ceiling - 0.05, z), radius: 0.1, temp: rng.range(32.0, 45.0) });
                z += rng.range(2.5, 4.0);
            }
        }
    }

    /// Place `n` people at random free floor positions the camera sees; a sitting person gets a chair.
    pub fn populate(&mut self, rng: &mut Rng, n: usize) {
        let mut tries = 0;
        while self.people.len() < n && tries < 200 {
            tries += 1;
            let pose = [Pose::Standing, Pose::Walking, Pose::Sitting, Pose::Lying][rng.weighted(&[0.35, 0.3, 0.2, 0.15])];
            let reach = if self.kind == RoomKind::Street { super::street::REACH_M } else { 11.0 };
            let max_z = (self.depth - 0.6).min(reach);
            let z = rng.range(1.6, max_z.max(1.7));
            let half = z * 0.9; // about the half-width the 95 degree lens sees at depth z
            let (lo, hi) = ((self.left + 0.4).max(-half), (self.right - 0.4).min(half));
            if hi <= lo {
                continue;
            }
            let x = rng.range(lo, hi);
            let clear = 0.6;
            if self.objects.iter().any(|o| o.shape.near_footprint(x, z, clear)) {
                continue;
            }
            let near_overlap = rng.chance(0.35); // allow people to stand close (overlapping in view)
            let spacing = if near_overlap { 0.45 } else { 0.9 };
            if self.people.iter().any(|p| (p.x - x).hypot(p.z - z) < spacing) {
                continue;
            }
            let person = Person::new(pose, x, z, rng, self.ambient);
            let (c, r) = person.bounds();
            if c.x - r < self.left || c.x + r > self.right || c.z + r > self.depth || c.z - r < 0.8 {
                continue;
            }
            self.people.push(person);
        }
        let chairs: Vec<(f64, f64, f64)> = self.people.iter().filter(|p| p.pose == Pose::Sitting).map(|p| (p.x, p.z, p.facing)).collect();
        for (x, z, facing) in chairs {
            let (s, c) = facing.sin_cos();
            let (cx, cz) = (x + 0.1 * s, z + 0.1 * c);
            let temp = self.ambient + rng.range(-0.5, 1.0);
            self.add_box(V3::new(cx - 0.22, 0.0, cz - 0.22), V3::new(cx + 0.22, 0.42, cz + 0.22), temp, None, true);
        }
    }
}
