//! The outputs of the static detector that the tracker consumes.

use crate::geometry::MarkerBox;

/// The per-pixel marker probability η = P(I_i(u, v)) of paper section 6.2.1
/// (eq. 9), quantized to a byte: a value `q` means η ≈ `q / 255`.
///
/// The detector builds it once per frame; the tracker's observation model
/// (eqs. 14-18) reads it through an integral image.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EtaMap {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl EtaMap {
    /// A map from row-major bytes; `None` if `data` is not `width * height` long.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(Self { width, height, data })
    }

    /// A map of `width` x `height` where every pixel is `q`.
    pub fn filled(width: u32, height: u32, q: u8) -> Self {
        Self { width, height, data: vec![q; width as usize * height as usize] }
    }

    /// Makes this a `width` x `height` map, keeping its buffer: no
    /// allocation while the size stays the same. Pixel values are left as
    /// they were (the detector overwrites every one).
    pub fn reshape(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        self.data.resize(width as usize * height as usize, 0);
    }

    /// A map whose pixel `(u, v)` is `f(u, v)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> u8) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for v in 0..height {
            for u in 0..width {
                data.push(f(u, v));
            }
        }
        Self { width, height, data }
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Row-major quantized probabilities.
    pub fn as_raw(&self) -> &[u8] {
        &self.data
    }
    pub fn as_raw_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }
    /// Quantized probability at `(u, v)`.
    pub fn get(&self, u: u32, v: u32) -> u8 {
        self.data[v as usize * self.width as usize + u as usize]
    }
    /// η at `(u, v)` as a probability in `[0, 1]`.
    pub fn probability(&self, u: u32, v: u32) -> f32 {
        self.get(u, v) as f32 / 255.0
    }
}

/// A marker found in one frame by the static detector (paper phase B).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// The connected component's bounding box.
    pub bbox: MarkerBox,
    /// Number of marker pixels in the component.
    pub pixels: u32,
    /// Mean η over the component's pixels, in `[0, 1]`.
    pub confidence: f32,
}
