//! What utm writes into a bag for each thermal frame: `vision_msgs/msg/Detection2DArray` (the
//! boxes in the thermal frame's pixels, centre and size, class name and score),
//! `foxglove_msgs/msg/ImageAnnotations` (each box as a closed outline with its label, which
//! Foxglove's Image panel draws over the thermal image), and 32-bit float images
//! (`sensor_msgs/msg/Image`, `32FC1`) for the variance maps. Readers of the first and last are
//! here too, for tests and for programs that read utm's bags back.

use super::cdr::{CdrReader, CdrResult, CdrWriter};
use super::msgs::{write_image_layout, write_time, Header};
use crate::detector::Detection;
use crate::pre::Letterbox;
use crate::tensor::Tensor;

/// `foxglove_msgs/msg/PointsAnnotation` type of a closed polygon.
const LINE_LOOP: u8 = 2;
/// Outline and label colours (RGBA, 0-1): the annotated pictures' box colour.
const BOX_COLOUR: [f64; 4] = [1.0, 0.22, 0.22, 1.0];
const TEXT_COLOUR: [f64; 4] = [1.0, 1.0, 1.0, 1.0];

/// One box of a `Detection2DArray` as read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection2D {
    /// The first hypothesis's class id (utm writes the class name, `person`).
    pub class_id: String,
    /// That hypothesis's score (the detection's confidence, 0-1).
    pub score: f64,
    /// The box's centre (x, y), in the thermal frame's pixels.
    pub centre: [f64; 2],
    /// The box's width and height, pixels.
    pub size: [f64; 2],
}

/// Encode detections (in the frame's pixels) as a `vision_msgs/msg/Detection2DArray` with the
/// thermal frame's header, each detection's pose left at the identity.
pub fn write_detections(header: &Header, dets: &[Detection]) -> Vec<u8> {
    let mut w = CdrWriter::default();
    header.write(&mut w);
    w.count(dets.len());
    for (i, d) in dets.iter().enumerate() {
        header.write(&mut w);
        w.count(1);
        w.string(&d.name);
        w.f64(f64::from(d.score));
        w.f64s(&[0.0, 0.0, 0.0]); // pose.position
        w.f64s(&[0.0, 0.0, 0.0, 1.0]); // pose.orientation
        w.f64s(&[0.0; 36]); // covariance
        let (x1, y1, x2, y2) = (f64::from(d.x1), f64::from(d.y1), f64::from(d.x2), f64::from(d.y2));
        w.f64s(&[(x1 + x2) / 2.0, (y1 + y2) / 2.0, 0.0, x2 - x1, y2 - y1]);
        w.string(&i.to_string());
    }
    w.finish()
}

/// Decode a `vision_msgs/msg/Detection2DArray`: its header and each detection's first hypothesis.
pub fn read_detections(data: &[u8]) -> CdrResult<(Header, Vec<Detection2D>)> {
    let mut r = CdrReader::new(data)?;
    let header = Header::read(&mut r)?;
    let dets = r.seq(60, |r| {
        Header::read(r)?;
        let mut hyps = r.seq(300, |r| {
            let class_id = r.string()?;
            let score = r.f64()?;
            r.f64s::<43>()?; // pose and covariance
            Ok((class_id, score))
        })?;
        let [cx, cy, _theta, sx, sy] = r.f64s::<5>()?;
        r.string()?;
        if hyps.is_empty() {
            return Err("a detection has no hypothesis".into());
        }
        let (class_id, score) = hyps.swap_remove(0);
        Ok(Detection2D { class_id, score, centre: [cx, cy], size: [sx, sy] })
    })?;
    Ok((header, dets))
}

fn colour(w: &mut CdrWriter, c: [f64; 4]) {
    w.f64s(&c);
}

/// Encode detections as `foxglove_msgs/msg/ImageAnnotations` stamped with the frame's stamp:
/// one closed outline per box and a `name score` label above its top-left corner.
pub fn write_annotations(stamp_ns: u64, dets: &[Detection]) -> Vec<u8> {
    let mut w = CdrWriter::default();
    w.count(0); // circles
    w.count(dets.len());
    for d in dets {
        write_time(&mut w, stamp_ns);
        w.u8(LINE_LOOP);
        w.count(4);
        let (x1, y1, x2, y2) = (f64::from(d.x1), f64::from(d.y1), f64::from(d.x2), f64::from(d.y2));
        w.f64s(&[x1, y1, x2, y1, x2, y2, x1, y2]);
        colour(&mut w, BOX_COLOUR);
        w.count(0); // outline_colors
        colour(&mut w, [0.0; 4]);
        w.f64(2.0);
    }
    w.count(dets.len());
    for d in dets {
        write_time(&mut w, stamp_ns);
        w.f64s(&[f64::from(d.x1), f64::from(d.y1) - 2.0]);
        w.string(&format!("{} {:.2}", d.name, d.score));
        w.f64(12.0);
        colour(&mut w, TEXT_COLOUR);
        colour(&mut w, BOX_COLOUR);
    }
    w.finish()
}

/// What an `ImageAnnotations` message draws, as read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Annotations {
    /// Each outline's points.
    pub outlines: Vec<Vec<[f64; 2]>>,
    /// Each label's text (`name score`).
    pub texts: Vec<String>,
}

/// Decode `foxglove_msgs/msg/ImageAnnotations` into its outlines' points and its labels.
pub fn read_annotations(data: &[u8]) -> CdrResult<Annotations> {
    let mut r = CdrReader::new(data)?;
    r.seq(16, |r| {
        r.i32()?;
        r.u32()?;
        r.f64s::<11>()?; // position, diameter, thickness, two colours
        Ok(())
    })?;
    let outlines = r.seq(16, |r| {
        r.i32()?;
        r.u32()?;
        r.u8()?;
        let points = r.seq(16, |r| r.f64s::<2>())?;
        r.f64s::<4>()?;
        r.seq(32, |r| r.f64s::<4>())?;
        r.f64s::<5>()?; // fill colour, thickness
        Ok(points)
    })?;
    let texts = r.seq(16, |r| {
        r.i32()?;
        r.u32()?;
        r.f64s::<2>()?;
        let text = r.string()?;
        r.f64s::<9>()?; // font size, two colours
        Ok(text)
    })?;
    Ok(Annotations { outlines, texts })
}

/// Encode a `width x height` row-major float map as a little-endian `32FC1` image.
pub fn write_float_image(header: &Header, width: u32, height: u32, values: &[f32]) -> Vec<u8> {
    let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    write_image_layout(header, width, height, "32FC1", false, 4 * width, &data)
}

/// Decode a `32FC1` image (either byte order): header, width, height and the values.
pub fn read_float_image(data: &[u8]) -> CdrResult<(Header, u32, u32, Vec<f32>)> {
    let mut r = CdrReader::new(data)?;
    let header = Header::read(&mut r)?;
    let (height, width) = (r.u32()?, r.u32()?);
    let encoding = r.string()?;
    if encoding != "32FC1" {
        return Err(format!("encoding `{encoding}` is not 32FC1"));
    }
    let big = r.u8()? != 0;
    let step = r.u32()? as usize;
    let bytes = r.bytes()?;
    let (w, h) = (width as usize, height as usize);
    if step < 4 * w || bytes.len() < step * h {
        return Err(format!("a {width}x{height} 32FC1 image with step {step} needs {} bytes, it has {}", step * h, bytes.len()));
    }
    let value = |b: &[u8]| {
        let b = [b[0], b[1], b[2], b[3]];
        if big {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    };
    let values = (0..h).flat_map(|y| bytes[y * step..y * step + 4 * w].chunks_exact(4).map(value)).collect();
    Ok((header, width, height, values))
}

/// A (1, C, h, w) map over the network input (UTM's variance at layer 4's resolution) as the
/// thermal frame's pixels see it: the channel mean, each frame pixel taking the map cell under
/// its centre once the letterbox is undone. Row-major, `letterbox.orig` in size.
pub fn map_on_frame(map: &Tensor, letterbox: &Letterbox) -> Vec<f32> {
    let mean = crate::draw::channel_mean(map);
    let (mh, mw) = (map.shape()[2], map.shape()[3]);
    let (ow, oh) = letterbox.orig;
    let (iw, ih) = (f64::from(letterbox.input.0), f64::from(letterbox.input.1));
    let (sx, sy) = (f64::from(letterbox.resized.0) / f64::from(ow), f64::from(letterbox.resized.1) / f64::from(oh));
    let cell = |p: u32, scale: f64, pad: u32, input: f64, cells: usize| {
        let at = f64::from(pad) + (f64::from(p) + 0.5) * scale;
        ((at / input * cells as f64) as usize).min(cells - 1)
    };
    let cols: Vec<usize> = (0..ow).map(|x| cell(x, sx, letterbox.left, iw, mw)).collect();
    let mut out = Vec::with_capacity(ow as usize * oh as usize);
    for y in 0..oh {
        let row = cell(y, sy, letterbox.top, ih, mh) * mw;
        out.extend(cols.iter().map(|c| mean[row + c]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x1: f32, score: f32) -> Detection {
        Detection { x1, y1: 20.5, x2: x1 + 30.0, y2: 140.0, score, class_id: 0, name: "person".into() }
    }

    #[test]
    fn detections_round_trip_as_centre_and_size() {
        let header = Header { stamp_ns: 1_700_000_000_111_111_111, frame_id: "thermal".into() };
        let dets = [det(10.0, 0.875), det(300.25, 0.5)];
        let (h, back) = read_detections(&write_detections(&header, &dets)).unwrap();
        assert_eq!(h, header);
        assert_eq!(back.len(), 2);
        assert_eq!(back[0], Detection2D { class_id: "person".into(), score: 0.875, centre: [25.0, 80.25], size: [30.0, 119.5] });
        assert_eq!(back[1].centre[0], 315.25);
        assert!(read_detections(&write_detections(&header, &[])).unwrap().1.is_empty());
    }

    #[test]
    fn annotations_outline_each_box_with_a_label() {
        let a = read_annotations(&write_annotations(5, &[det(10.0, 0.875)])).unwrap();
        assert_eq!(a.outlines, vec![vec![[10.0, 20.5], [40.0, 20.5], [40.0, 140.0], [10.0, 140.0]]]);
        assert_eq!(a.texts, ["person 0.88"]);
    }

    #[test]
    fn maps_are_seen_through_the_letterbox() {
        // A 320x160 frame letterboxed into 320x192 (16 rows of padding above), a 2-channel map
        // at stride 8 (24x40 cells) whose cell value is its row index (mean of r and r).
        let lb = Letterbox { orig: (320, 160), input: (320, 192), resized: (320, 160), left: 0, top: 16 };
        let data: Vec<f32> = (0..2).flat_map(|_| (0..24).flat_map(|r| std::iter::repeat_n(r as f32, 40))).collect();
        let map = Tensor::new(vec![1, 2, 24, 40], data).unwrap();
        let seen = map_on_frame(&map, &lb);
        assert_eq!(seen.len(), 320 * 160);
        assert_eq!(seen[0], 2.0, "frame row 0 is input row 16, cell row 2");
        assert_eq!(seen[159 * 320 + 5], 21.0, "frame row 159 is input row 175");
    }

    #[test]
    fn float_images_round_trip() {
        let header = Header { stamp_ns: 9, frame_id: "thermal".into() };
        let values: Vec<f32> = (0..12).map(|i| i as f32 * 0.25).collect();
        assert_eq!(read_float_image(&write_float_image(&header, 4, 3, &values)).unwrap(), (header, 4, 3, values));
    }
}
