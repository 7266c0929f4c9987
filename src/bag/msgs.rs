//! The ROS 2 sensor messages utm reads from bags, decoded from CDR: `sensor_msgs/msg/Image` as a
//! thermal frame (mono8, 8UC1, mono16, 16UC1, either byte order, any row step) and
//! `sensor_msgs/msg/PointCloud2` as x, y, z points (float32 fields at any offsets and point step,
//! extra fields ignored, either byte order, NaN points skipped). Encoders of both write the
//! simulator's bags and the tests'.

use image::{GrayImage, ImageBuffer, Luma};

use super::cdr::{CdrReader, CdrResult, CdrWriter};

/// `std_msgs/msg/Header`: the stamp in nanoseconds and the sensor's frame id.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// The stamp, nanoseconds since the Unix epoch.
    pub stamp_ns: u64,
    /// The sensor's frame id.
    pub frame_id: String,
}

impl Header {
    /// Decode a header (a `builtin_interfaces/msg/Time`, then the frame id); refused when the
    /// stamp is before 1970 or its nanoseconds reach a second.
    pub fn read(r: &mut CdrReader<'_>) -> CdrResult<Self> {
        let sec = r.i32()?;
        let nanosec = r.u32()?;
        if sec < 0 || nanosec >= 1_000_000_000 {
            return Err(format!("header stamp {sec} s {nanosec} ns is not a time after 1970"));
        }
        Ok(Header { stamp_ns: sec as u64 * 1_000_000_000 + u64::from(nanosec), frame_id: r.string()? })
    }

    /// Encode the header (seconds and nanoseconds, then the frame id).
    pub fn write(&self, w: &mut CdrWriter) {
        write_time(w, self.stamp_ns);
        w.string(&self.frame_id);
    }
}

/// A `builtin_interfaces/msg/Time` (seconds, nanoseconds) from nanoseconds since the epoch.
pub fn write_time(w: &mut CdrWriter, stamp_ns: u64) {
    w.i32((stamp_ns / 1_000_000_000) as i32);
    w.u32((stamp_ns % 1_000_000_000) as u32);
}

/// A thermal frame as a bag holds it.
#[derive(Clone, Debug, PartialEq)]
pub enum ThermalImage {
    /// An 8-bit frame (`mono8`, `8UC1`): grey levels.
    Grey(GrayImage),
    /// A 16-bit frame (`mono16`, `16UC1`): radiometric counts.
    Counts(ImageBuffer<Luma<u16>, Vec<u16>>),
}

/// Decode a `sensor_msgs/msg/Image` holding a one-channel 8- or 16-bit frame.
pub fn read_image(data: &[u8]) -> CdrResult<(Header, ThermalImage)> {
    let mut r = CdrReader::new(data)?;
    let header = Header::read(&mut r)?;
    let (height, width) = (r.u32()?, r.u32()?);
    let encoding = r.string()?;
    let big = r.u8()? != 0;
    let step = r.u32()? as usize;
    let pixels = r.bytes()?;
    let bpp = match encoding.as_str() {
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        other => return Err(format!("image encoding `{other}` is not a one-channel thermal frame (mono8, 8UC1, mono16, 16UC1)")),
    };
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 {
        return Err(format!("a {width}x{height} image is empty"));
    }
    let row = w * bpp;
    if step < row || pixels.len() < step * (h - 1) + row {
        return Err(format!("a {width}x{height} {encoding} image with step {step} needs {} bytes, it has {}", step * (h - 1) + row, pixels.len()));
    }
    let rows = (0..h).map(|y| &pixels[y * step..y * step + row]);
    let image = if bpp == 1 {
        ThermalImage::Grey(GrayImage::from_raw(width, height, rows.flatten().copied().collect()).expect("w * h bytes"))
    } else {
        let value = |b: &[u8]| if big { u16::from_be_bytes([b[0], b[1]]) } else { u16::from_le_bytes([b[0], b[1]]) };
        let counts = rows.flat_map(|r| r.chunks_exact(2).map(value)).collect();
        ThermalImage::Counts(ImageBuffer::from_raw(width, height, counts).expect("w * h values"))
    };
    Ok((header, image))
}

/// Encode a thermal frame as `sensor_msgs/msg/Image` (mono8 or little-endian mono16).
pub fn write_image(header: &Header, image: &ThermalImage) -> Vec<u8> {
    let (width, height, encoding, bytes): (u32, u32, &str, Vec<u8>) = match image {
        ThermalImage::Grey(g) => (g.width(), g.height(), "mono8", g.as_raw().clone()),
        ThermalImage::Counts(c) => (c.width(), c.height(), "mono16", c.as_raw().iter().flat_map(|v| v.to_le_bytes()).collect()),
    };
    write_image_layout(header, width, height, encoding, false, bytes.len() as u32 / height.max(1), &bytes)
}

/// Encode a `sensor_msgs/msg/Image` of any layout: its size, `encoding`, byte order, row step
/// and the rows' bytes.
pub fn write_image_layout(header: &Header, width: u32, height: u32, encoding: &str, big_endian: bool, step: u32, data: &[u8]) -> Vec<u8> {
    let mut w = CdrWriter::default();
    header.write(&mut w);
    w.u32(height);
    w.u32(width);
    w.string(encoding);
    w.u8(u8::from(big_endian));
    w.u32(step);
    w.bytes(data);
    w.finish()
}

/// `sensor_msgs/msg/PointField` datatype of float32.
const FLOAT32: u8 = 7;

/// Decode a `sensor_msgs/msg/PointCloud2`'s x, y, z (float32 fields), skipping NaN points.
pub fn read_cloud(data: &[u8]) -> CdrResult<(Header, Vec<[f32; 3]>)> {
    let mut r = CdrReader::new(data)?;
    let header = Header::read(&mut r)?;
    let (height, width) = (r.u32()? as usize, r.u32()? as usize);
    let fields = r.seq(13, |r| Ok((r.string()?, r.u32()? as usize, r.u8()?, r.u32()?)))?;
    let big = r.bool()?;
    let (point_step, row_step) = (r.u32()? as usize, r.u32()? as usize);
    let bytes = r.bytes()?;
    let offset = |name: &str| -> CdrResult<usize> {
        let (_, off, ty, _) = fields.iter().find(|f| f.0 == name).ok_or_else(|| {
            let names: Vec<&str> = fields.iter().map(|f| f.0.as_str()).collect();
            format!("the cloud has no `{name}` field (it has {names:?})")
        })?;
        if *ty != FLOAT32 {
            return Err(format!("field `{name}` has datatype {ty}, not float32 (7)"));
        }
        if off + 4 > point_step {
            return Err(format!("field `{name}` at offset {off} does not fit the point step {point_step}"));
        }
        Ok(*off)
    };
    let xyz = [offset("x")?, offset("y")?, offset("z")?];
    if height > 0 && width > 0 && (row_step < width * point_step || bytes.len() < row_step * (height - 1) + width * point_step) {
        return Err(format!("a {width}x{height} cloud with point step {point_step} and row step {row_step} needs more than its {} bytes", bytes.len()));
    }
    let value = |b: &[u8]| {
        let b = [b[0], b[1], b[2], b[3]];
        if big {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    };
    let mut points = Vec::with_capacity(width * height);
    for y in 0..height {
        for x in 0..width {
            let p = &bytes[y * row_step + x * point_step..];
            let v = xyz.map(|o| value(&p[o..o + 4]));
            if v.iter().all(|c| !c.is_nan()) {
                points.push(v);
            }
        }
    }
    Ok((header, points))
}

/// Encode points as a dense `sensor_msgs/msg/PointCloud2` with float32 x, y, z (point step 12).
pub fn write_cloud(header: &Header, points: &[[f32; 3]]) -> Vec<u8> {
    let data: Vec<u8> = points.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    write_cloud_layout(header, &[("x", 0), ("y", 4), ("z", 8)], false, 12, &data)
}

/// Encode a one-row `PointCloud2` of any layout: float32 `fields` (name, offset), the byte order,
/// the point step, and the points' bytes (a whole number of points).
pub fn write_cloud_layout(header: &Header, fields: &[(&str, u32)], big_endian: bool, point_step: u32, data: &[u8]) -> Vec<u8> {
    let mut w = CdrWriter::default();
    header.write(&mut w);
    w.u32(1);
    w.u32(data.len() as u32 / point_step.max(1));
    w.count(fields.len());
    for (name, offset) in fields {
        w.string(name);
        w.u32(*offset);
        w.u8(FLOAT32);
        w.u32(1);
    }
    w.bool(big_endian);
    w.u32(point_step);
    w.u32(data.len() as u32);
    w.bytes(data);
    w.bool(true);
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header { stamp_ns: 1_700_000_000_123_456_789, frame_id: "boson".into() }
    }

    #[test]
    fn images_round_trip_and_odd_layouts_decode() {
        let counts = ImageBuffer::from_fn(5, 3, |x, y| Luma([(x * 1000 + y) as u16]));
        let msg = write_image(&header(), &ThermalImage::Counts(counts.clone()));
        assert_eq!(read_image(&msg).unwrap(), (header(), ThermalImage::Counts(counts.clone())));
        let grey = GrayImage::from_fn(4, 2, |x, y| Luma([(x + 10 * y) as u8]));
        assert_eq!(read_image(&write_image(&header(), &ThermalImage::Grey(grey.clone()))).unwrap().1, ThermalImage::Grey(grey));
        // Big-endian 16UC1 with padded rows (step 12 for 5 pixels).
        let rows: Vec<u8> = (0..3).flat_map(|y| (0..6).flat_map(move |x| ((x * 1000 + y) as u16).to_be_bytes())).collect();
        let msg = write_image_layout(&header(), 5, 3, "16UC1", true, 12, &rows);
        assert_eq!(read_image(&msg).unwrap().1, ThermalImage::Counts(counts));
    }

    #[test]
    fn bad_images_are_refused_with_reasons() {
        let rgb = write_image_layout(&header(), 1, 1, "rgb8", false, 3, &[1, 2, 3]);
        assert!(read_image(&rgb).unwrap_err().contains("rgb8"));
        let good = write_image(&header(), &ThermalImage::Grey(GrayImage::new(8, 8)));
        // Cut short: the pixel count promises more bytes than are left.
        let err = read_image(&good[..good.len() - 10]).unwrap_err();
        assert!(err.contains("64") && err.contains("bytes left"), "{err}");
    }

    #[test]
    fn clouds_round_trip_with_any_layout_and_skip_nan() {
        let pts = vec![[1.0, 2.0, 3.0], [-4.5, 0.25, 9.0]];
        assert_eq!(read_cloud(&write_cloud(&header(), &pts)).unwrap(), (header(), pts.clone()));
        // Big endian, fields z, intensity, x, y at other offsets in a 20-byte point, a NaN point.
        let mut data = Vec::new();
        for p in [pts[0], [f32::NAN, 0.0, 0.0], pts[1]] {
            let mut point = [0u8; 20];
            for (v, off) in [(p[2], 0), (7.0, 4), (p[0], 8), (p[1], 16)] {
                point[off..off + 4].copy_from_slice(&f32::to_be_bytes(v));
            }
            data.extend(point);
        }
        let msg = write_cloud_layout(&header(), &[("z", 0), ("intensity", 4), ("x", 8), ("y", 16)], true, 20, &data);
        assert_eq!(read_cloud(&msg).unwrap().1, pts);
    }

    #[test]
    fn clouds_without_xyz_are_refused() {
        let msg = write_cloud_layout(&header(), &[("range", 0)], false, 4, &[0; 4]);
        let err = read_cloud(&msg).unwrap_err();
        assert!(err.contains("no `x` field") && err.contains("range"), "{err}");
    }
}
