//! A frame made into a model's network input: the letterbox at the requested size, and the
//! channel map of a checkpoint that reads other channels than the frame's. [`InputSpec`] holds
//! what this needs of a model and is `Copy + Send`, so frames can be prepared on another thread
//! while the model runs ([`crate::Detector::run_stream`]).

use crate::error::{Result, UtmError};
use crate::pre::frame::Frame;
use crate::pre::letterbox::{Letterbox, RadarResize};
use crate::tensor::Tensor;

/// The largest letterbox size accepted: far beyond any thermal camera (the paper's is 640x512), and
/// small enough that the letterboxed picture of a frame fits in memory.
pub const MAX_SIZE: u32 = 8192;

/// What making a network input needs of a model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InputSpec {
    /// The letterbox size when a call names none (the checkpoint's training size, else 640).
    pub default_size: u32,
    /// The model's largest stride: the input's sides are multiples of it.
    pub stride: u32,
    /// Channels read from the frame's (a thermal-only detector reads `[2, 2, 2]`).
    pub channels: Option<[usize; 3]>,
    /// How the letterbox resizes channel 0 (the radar depth image of a UTM frame).
    pub radar: RadarResize,
}

/// A frame's network input (1, 3, H, W) and the letterbox that maps its boxes back.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The network input (1, 3, H, W), H and W multiples of the model's largest stride.
    pub input: Tensor,
    /// How the frame was letterboxed (the identity for a tensor frame), to map boxes back.
    pub letterbox: Letterbox,
}

impl InputSpec {
    /// The letterbox size of a call asking for `size`.
    pub fn size(&self, size: Option<u32>) -> u32 {
        size.unwrap_or(self.default_size)
    }

    /// Refuse a size outside stride..=[`MAX_SIZE`] for a picture (a tensor frame is used as is).
    pub fn check_size(&self, frame: &Frame, size: u32) -> Result<()> {
        if matches!(frame, Frame::Picture(_)) && !(self.stride..=MAX_SIZE).contains(&size) {
            let stride = self.stride;
            return Err(UtmError::setting("size", format!("{size} is outside {stride}..={MAX_SIZE} (the model's stride to the largest size utm accepts)")));
        }
        Ok(())
    }

    /// The network input's (height, width) of `frame` at `size`, found without allocating.
    pub fn input_hw(&self, frame: &Frame, size: u32) -> (usize, usize) {
        frame.input_hw(size, self.stride)
    }

    /// The network input of `frame` at `size` (checked).
    pub fn prepare(&self, frame: &Frame, size: Option<u32>) -> Result<Prepared> {
        let size = self.size(size);
        self.check_size(frame, size)?;
        let (input, letterbox) = frame.to_input(size, self.stride, self.radar)?;
        let input = match self.channels {
            Some(map) => remap_channels(&input, map),
            None => input,
        };
        Ok(Prepared { input, letterbox })
    }
}

/// The input with its channels taken from `map`.
fn remap_channels(input: &Tensor, map: [usize; 3]) -> Tensor {
    let plane = input.shape()[2] * input.shape()[3];
    let d = input.data();
    let data = map.iter().flat_map(|&c| d[c * plane..(c + 1) * plane].iter().copied()).collect();
    Tensor::new(input.shape().to_vec(), data).expect("same shape")
}
