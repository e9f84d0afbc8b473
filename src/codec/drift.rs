//! Luma drift: damage that decodes as valid data, found in the picture.
//!
//! JPEG codes each block's DC coefficient as the difference from the
//! previous block's (T.81 F.1.2.1). A flipped bit among a difference's
//! magnitude bits is still a valid difference, so the validator cannot see
//! it; but every later block of the scan (up to the next restart marker)
//! gets the same brightness offset. In the picture that is a staircase
//! along the MCU grid: from MCU `j` on, row by row, everything is `Δ`
//! levels brighter or darker. It can move a hat's color out of the
//! classifier's range while the face under it decodes clearly: of 207
//! single-bit flips of one `crossing` frame that decoded, 2 lost the hat's
//! ellipse and 2 had it shrunk, all through a luma offset of 34-58 levels.
//!
//! # The test
//!
//! A drift's border with the rest of the picture lies exactly on MCU
//! boundaries, and the picture is smooth across a boundary at the scale of
//! one pixel, so the test looks at the step between the two pixel rows on
//! either side of each MCU's top edge, less the steps just inside (the
//! picture's own gradient), and takes the median over the MCU's width.
//! For a drift starting at MCU `(r, c)`, that value is about `Δ` on the top
//! edges of row `r` from column `c` on (the `right` run) and on the top
//! edges of row `r + 1` left of column `c` (the `left` run), and about 0
//! elsewhere. A drift is reported when both runs have at least [`MIN_RUN`]
//! MCUs, at least [`MIN_AGREEING`] of each run lie within [`tolerance`] of
//! one offset, that offset is at least [`MIN_DRIFT_LEVELS`], and at most
//! [`MAX_ELSEWHERE`] of the MCUs beside the two runs (row `r` left of `c`,
//! row `r + 1` from `c` on, which a drift leaves without a step) show it.
//!
//! Two runs on two rows are what tell a drift from the picture's own edges
//! and overlays: a timestamp band or a letterbox bar is one straight edge
//! (the `left` run of any staircase along it steps at random), and so is a
//! box from some column to the right edge. So a drift that starts within
//! [`MIN_RUN`] MCUs of either end of a row, or in the first row, is not
//! found. Measured on 457 real photos (the two real footage sets) and 1420
//! frames of four suite scenarios: no false alarm, in either build. Of the
//! 207 single-bit flips above that decode, it refuses 10 (12 with
//! libjpeg-turbo's YCbCr planes), among them 3 of the 4 that hid or shrank
//! the hat's ellipse; the fourth drifts from the first MCU row on.
//!
//! Cost: one pass over 4 pixel rows per MCU row, and a median of an MCU's
//! width of steps only where enough of them are large one way for the
//! median to be (`shown_median`). In YCbCr planes of a 640x480 frame of
//! the pipeline bench's scene (sensor noise) the three planes' tests take
//! about 0.17 ms (the libjpeg-turbo decode to planes less the bare decode
//! and the validation, fastest of 60), 0.24 ms when the median was taken
//! wherever half the steps were large either way.
//!
//! Only baseline frames with one interleaved scan and no restart markers
//! are checked: with restart intervals a drift ends at the interval's end,
//! and progressive or non-interleaved scans order their blocks otherwise.
//!
//! # Chroma
//!
//! A damaged Cb or Cr DC difference is the same staircase in a chroma
//! plane: a color cast over everything after it. That moves a hat's color
//! out of the classifier's range just as a luma offset does, and the face
//! under it keeps its shape. Of 425 single-bit flips of 40 frames of
//! `hardhat-workers-3x2-yellow` that the validator and the luma test let
//! through, one left two wearers' faces bare: a cast of -118 levels of Cr
//! from MCU row 2, column 7 on, which the luma test does not look at.
//! So the test runs on each of Y, Cb and Cr ([`Plane`]), with the same
//! limits.
//!
//! Chroma is read at the MCU grid of its own plane. From YCbCr 4:2:0
//! planes (libjpeg-turbo) it is read as it is, at 8x8 per MCU. From a
//! picture decoded to every pixel, the decoder's upsampling has blended
//! each pixel row 3:1 with the nearer chroma row, which spreads a step
//! over the rows beside the MCU edge: read row by row, the test (which
//! subtracts the steps just inside, the picture's own gradient) saw a
//! quarter of a cast, so only casts of 40 levels or more. The two pixel
//! rows of each chroma row are averaged instead, which shows five eighths
//! of a cast.
//!
//! The pure-Rust backend decodes color frames to YCbCr and converts them to
//! RGB after the test ([`check_ycbcr`]), because from RGB ([`check_rgb`]) a
//! strong cast is partly lost: the case above pushes most pixels' red to
//! 0, the Cr read back from the clipped RGB varies from MCU to MCU
//! by more than [`tolerance`], and it was not found. Neither build refuses
//! any frame of the two real footage sets (457 photos) for a cast, and the
//! suite's frames decode in both.

use super::JpegSummary;
#[cfg(feature = "turbojpeg")]
use super::Pixels;
use image::RgbImage;

/// The least MCUs on each of the two rows.
pub const MIN_RUN: usize = 3;
/// The share of each run's MCUs that must show the offset.
pub const MIN_AGREEING: f32 = 0.8;
/// The most of the MCUs beside a staircase's two steps that may show the
/// offset too (a drift leaves them without one; a straight edge does not).
pub const MAX_ELSEWHERE: f32 = 0.5;
/// The least offset reported, in levels of the plane (0-255).
pub const MIN_DRIFT_LEVELS: f32 = 10.0;

/// The least step that can show an offset of [`MIN_DRIFT_LEVELS`] or more:
/// `MIN_DRIFT_LEVELS - tolerance(MIN_DRIFT_LEVELS)`, and less than any
/// larger offset less its tolerance.
const SHOWN_LEVELS: f32 = 7.0;

/// How far an MCU's step may be from the offset and still show it:
/// 3 levels or a fifth of the offset.
pub fn tolerance(levels: f32) -> f32 {
    (0.2 * levels.abs()).max(3.0)
}

/// A plane of the picture a drift can be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    Luma,
    Cb,
    Cr,
}

impl Plane {
    pub fn name(self) -> &'static str {
        match self {
            Plane::Luma => "luma",
            Plane::Cb => "blue-difference chroma (Cb)",
            Plane::Cr => "red-difference chroma (Cr)",
        }
    }
}

impl std::fmt::Display for Plane {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A drift found in a decoded picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "damaged JPEG: from MCU row {mcu_row}, column {mcu_col} to the end, the picture is {levels:+} levels \
     of {plane} off along the MCU grid (a damaged DC difference that decodes as valid data)"
)]
pub struct DcDrift {
    pub plane: Plane,
    pub mcu_row: u32,
    pub mcu_col: u32,
    pub levels: i16,
}

/// Whether the drift test applies to a frame with these headers (module
/// docs), and its MCU size in pixels.
pub fn mcu_size(summary: &JpegSummary) -> Option<(u32, u32)> {
    let applies = !summary.progressive && summary.scans == 1 && summary.components == 3 && !summary.restarts;
    applies.then(|| (8 * u32::from(summary.max_sampling.0), 8 * u32::from(summary.max_sampling.1)))
}

/// Looks for a drift in one plane of a `width` x `height` picture with
/// `mcu` sized MCUs (in that plane's pixels); `luma_row(y, out)` writes row
/// `y` of the plane into `out` (`width` values). The drift found is
/// reported as [`Plane::Luma`]; callers name the plane they read.
pub fn find(width: u32, height: u32, mcu: (u32, u32), mut luma_row: impl FnMut(u32, &mut [f32])) -> Option<DcDrift> {
    let (unit_w, unit_h) = (mcu.0 as usize, mcu.1 as usize);
    if unit_w == 0 || unit_h < 2 {
        return None;
    }
    let (cols, rows) = (width as usize / unit_w, height as usize / unit_h);
    if cols < 2 * MIN_RUN || rows < 3 {
        return None;
    }
    SCRATCH.with_borrow_mut(|s| find_in(s, width as usize, (cols, rows), (unit_w, unit_h), &mut luma_row))
}

/// Per thread, reused: the buffers of [`find`], so a stream of frames does
/// not allocate per frame.
#[derive(Debug, Default)]
struct Scratch {
    /// `steps[r * cols + c]`: the median corrected step at the top edge of
    /// MCU (r, c), r >= 1.
    steps: Vec<f32>,
    /// Luma of the rows y0 - 2, y0 - 1, y0 and y0 + 1 around an MCU edge.
    lines: [Vec<f32>; 4],
    unit: Vec<f32>,
    candidates: Vec<f32>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// [`find`] on `cols` x `rows` whole MCUs of `unit_w` x `unit_h` pixels.
fn find_in(
    s: &mut Scratch,
    width: usize,
    (cols, rows): (usize, usize),
    (unit_w, unit_h): (usize, usize),
    luma_row: &mut impl FnMut(u32, &mut [f32]),
) -> Option<DcDrift> {
    let Scratch { steps, lines, unit, candidates: scratch } = s;
    steps.clear();
    steps.resize(rows * cols, 0.0);
    for line in lines.iter_mut() {
        line.clear();
        line.resize(width, 0.0);
    }
    unit.clear();
    unit.resize(unit_w, 0.0);
    for r in 1..rows {
        let y0 = (r * unit_h) as u32;
        for (k, line) in lines.iter_mut().enumerate() {
            luma_row(y0 + k as u32 - 2, line);
        }
        let [above2, above, below, below2] = &*lines;
        for c in 0..cols {
            for (i, v) in unit.iter_mut().enumerate() {
                let x = c * unit_w + i;
                let inside = 0.5 * ((above[x] - above2[x]) + (below2[x] - below[x]));
                *v = (below[x] - above[x]) - inside;
            }
            steps[r * cols + c] = shown_median(unit);
        }
    }
    let mut best: Option<(usize, DcDrift)> = None;
    for r in 1..rows - 1 {
        let (top, next) = (&steps[r * cols..(r + 1) * cols], &steps[(r + 1) * cols..(r + 2) * cols]);
        let suggested = [candidates(top, scratch), candidates(next, scratch)];
        for levels in suggested.into_iter().flatten().flatten() {
            let tol = tolerance(levels);
            let shows = |s: f32| (s - levels).abs() <= tol;
            // Prefix counts of the MCUs showing it: in row r + 1 left of c
            // (`left`, a drift's lower step) and in row r from c on
            // (`right`, its upper step); and the two complements, row r
            // left of c and row r + 1 from c on, which a drift leaves
            // without a step (outside it, and inside it).
            let (mut left, mut above_left) = (0usize, 0usize);
            let mut right = top.iter().filter(|&&s| shows(s)).count();
            let mut below_right = next.iter().filter(|&&s| shows(s)).count();
            for c in 0..=cols - MIN_RUN {
                if c >= MIN_RUN {
                    let (n_left, n_right) = (c as f32, (cols - c) as f32);
                    let stepped = left as f32 >= MIN_AGREEING * n_left && right as f32 >= MIN_AGREEING * n_right;
                    // A straight edge across the row steps on both sides of c.
                    let only_there =
                        above_left as f32 <= MAX_ELSEWHERE * n_left && below_right as f32 <= MAX_ELSEWHERE * n_right;
                    if stepped && only_there {
                        let evidence = left + right;
                        if best.is_none_or(|(e, _)| evidence > e) {
                            let levels = levels.round().clamp(f32::from(i16::MIN), f32::from(i16::MAX)) as i16;
                            best = Some((
                                evidence,
                                DcDrift { plane: Plane::Luma, mcu_row: r as u32, mcu_col: c as u32, levels },
                            ));
                        }
                    }
                }
                left += usize::from(shows(next[c]));
                above_left += usize::from(shows(top[c]));
                right -= usize::from(shows(top[c]));
                below_right -= usize::from(shows(next[c]));
            }
        }
    }
    best.map(|(_, d)| d)
}

/// The offsets a row of steps suggests: the median of its steps of at
/// least [`MIN_DRIFT_LEVELS`] up, and of those down.
fn candidates(steps: &[f32], scratch: &mut Vec<f32>) -> [Option<f32>; 2] {
    let mut pick = |keep: &dyn Fn(f32) -> bool| {
        scratch.clear();
        scratch.extend(steps.iter().copied().filter(|&s| keep(s)));
        (scratch.len() >= MIN_RUN).then(|| median(scratch))
    };
    [pick(&|s| s >= MIN_DRIFT_LEVELS), pick(&|s| s <= -MIN_DRIFT_LEVELS)]
}

/// The test on a decoded RGB picture with `summary`'s headers, in each of
/// Y, Cb and Cr.
pub fn check_rgb(image: &RgbImage, summary: &JpegSummary) -> Result<(), DcDrift> {
    let (w, h) = image.dimensions();
    check_interleaved(image.as_raw(), w, h, summary, Interleaved::Rgb)
}

/// The test on a decoded picture in interleaved YCbCr, 3 bytes a pixel
/// with the chroma upsampled to every pixel (zune-jpeg's output before its
/// color conversion), with `summary`'s headers; `ycbcr` holds `width` x
/// `height` pixels (callers check). Unlike [`check_rgb`] it sees a cast
/// strong enough to clip the RGB picture.
pub fn check_ycbcr(ycbcr: &[u8], width: u32, height: u32, summary: &JpegSummary) -> Result<(), DcDrift> {
    check_interleaved(ycbcr, width, height, summary, Interleaved::Ycbcr)
}

/// What the 3 bytes of an interleaved pixel are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Interleaved {
    Rgb,
    Ycbcr,
}

thread_local! {
    /// Per thread, reused: one channel of a row of interleaved pixels
    /// ([`plane_line`]), and a second line of values for the row pairs.
    static LINES: std::cell::RefCell<(Vec<u8>, Vec<f32>)> = std::cell::RefCell::default();
}

/// One plane's values of a row of interleaved pixels, into `out`.
///
/// In YCbCr a plane's value is one byte of the pixel. Those bytes are
/// first copied out into a line, and the line then converted: on 3-byte
/// pixels the compiler converts one value at a time, on a line of bytes
/// several at once (measured, default build, 640x480: the test's cost
/// down by about a quarter). In RGB each value needs all three bytes, and
/// copying the three channels out first cost more than it saved, so it is
/// computed from the pixel directly. Either way each value is computed by
/// the same expression as before.
fn plane_line(form: Interleaved, plane: Plane, row: &[u8], line: &mut Vec<u8>, out: &mut [f32]) {
    let n = out.len().min(row.len() / 3);
    let out = &mut out[..n];
    match form {
        Interleaved::Ycbcr => {
            line.resize(n, 0);
            match plane {
                Plane::Luma => gather::<0>(row, line),
                Plane::Cb => gather::<1>(row, line),
                Plane::Cr => gather::<2>(row, line),
            }
            for (o, &v) in out.iter_mut().zip(line.iter()) {
                *o = f32::from(v);
            }
        }
        Interleaved::Rgb => {
            for (o, px) in out.iter_mut().zip(row.chunks_exact(3)) {
                *o = plane_of_rgb(plane, px[0], px[1], px[2]);
            }
        }
    }
}

/// Byte `K` of each 3-byte pixel of `row`, into `out`.
fn gather<const K: usize>(row: &[u8], out: &mut [u8]) {
    for (o, px) in out.iter_mut().zip(row.chunks_exact(3)) {
        *o = px[K];
    }
}

/// The test on 3-byte pixels of the given form.
fn check_interleaved(
    pixels: &[u8],
    width: u32,
    height: u32,
    summary: &JpegSummary,
    form: Interleaved,
) -> Result<(), DcDrift> {
    let Some(mcu) = mcu_size(summary) else { return Ok(()) };
    let row_bytes = width as usize * 3;
    let row = |y: u32| &pixels[y as usize * row_bytes..][..row_bytes];
    LINES.with_borrow_mut(|(line, second)| {
        let luma = |y: u32, out: &mut [f32]| plane_line(form, Plane::Luma, row(y), line, out);
        if let Some(d) = find(width, height, mcu, luma) {
            return Err(d);
        }
        // Vertically subsampled chroma (4:2:0) was upsampled by blending each
        // pixel row 3:1 with the nearer chroma row, which spreads a step over
        // the rows beside the edge: the test, which subtracts the steps just
        // inside, would see a quarter of a cast. The two pixel rows of one
        // chroma row, averaged, show five eighths of it (in a picture half as
        // tall, with MCUs half as tall).
        let pairs = mcu.1 % 2 == 0 && summary.max_sampling.1 == 2;
        let (rows, unit_h) = if pairs { (height / 2, mcu.1 / 2) } else { (height, mcu.1) };
        for plane in [Plane::Cb, Plane::Cr] {
            let read = |y: u32, out: &mut [f32]| {
                if pairs {
                    plane_line(form, plane, row(2 * y), line, out);
                    second.resize(out.len(), 0.0);
                    plane_line(form, plane, row(2 * y + 1), line, second);
                    for (o, &q) in out.iter_mut().zip(second.iter()) {
                        *o = 0.5 * (*o + q);
                    }
                } else {
                    plane_line(form, plane, row(y), line, out);
                }
            };
            if let Some(d) = find(width, rows, (mcu.0, unit_h), read) {
                return Err(DcDrift { plane, ..d });
            }
        }
        Ok(())
    })
}

/// The test on decoded pixels (RGB, or YCbCr 4:2:0 planes read as they are).
#[cfg(feature = "turbojpeg")]
pub fn check_pixels(pixels: &Pixels, summary: &JpegSummary) -> Result<(), DcDrift> {
    let planes = match pixels {
        Pixels::Rgb(image) => return check_rgb(image, summary),
        Pixels::Yuv420(planes) => planes,
    };
    let Some(mcu) = mcu_size(summary) else { return Ok(()) };
    let (w, h) = planes.dimensions();
    let (luma, cb, cr) = planes.planes();
    fn read(plane: &[u8], stride: usize, width: u32) -> impl FnMut(u32, &mut [f32]) + '_ {
        move |y: u32, out: &mut [f32]| {
            for (o, &v) in out.iter_mut().zip(&plane[y as usize * stride..][..width as usize]) {
                *o = f32::from(v);
            }
        }
    }
    if let Some(d) = find(w, h, mcu, read(luma, planes.luma_stride(), w)) {
        return Err(d);
    }
    // 4:2:0: an MCU of 16x16 pixels is 8x8 of each chroma plane.
    if mcu == (16, 16) {
        let (cw, ch) = super::Yuv420::chroma_size(w, h);
        for (plane, data) in [(Plane::Cb, cb), (Plane::Cr, cr)] {
            if let Some(d) = find(cw, ch, (8, 8), read(data, planes.chroma_stride(), cw)) {
                return Err(DcDrift { plane, ..d });
            }
        }
    }
    Ok(())
}

/// The median of an edge's steps where it is at least [`SHOWN_LEVELS`] in
/// size, else 0: a smaller one can neither suggest an offset nor show one
/// (see [`tolerance`]), and 0 does neither either.
///
/// The median (`steps[mid]` once sorted) is at least `SHOWN_LEVELS`
/// exactly when `len - mid` steps are, and at most `-SHOWN_LEVELS` exactly
/// when `mid + 1` are. Counting them tells, so the median is taken only
/// then. Most edges are smooth, and noise steps both ways, so it rarely is.
fn shown_median(steps: &mut [f32]) -> f32 {
    let (up, down) = steps
        .iter()
        .fold((0, 0), |(up, down), &v| (up + usize::from(v >= SHOWN_LEVELS), down + usize::from(v <= -SHOWN_LEVELS)));
    let mid = steps.len() / 2;
    if up >= steps.len() - mid || down > mid { median(steps) } else { 0.0 }
}

/// The median of `v` (the upper one of an even count); NaN-free input.
fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// One plane of an RGB pixel, as JPEG's color transform defines it
/// (T.871): Y, and Cb and Cr centred on 128.
#[inline(always)]
fn plane_of_rgb(plane: Plane, r: u8, g: u8, b: u8) -> f32 {
    let (kr, kg, kb, offset) = match plane {
        Plane::Luma => (0.299, 0.587, 0.114, 0.0),
        Plane::Cb => (-0.168_736, -0.331_264, 0.5, 128.0),
        Plane::Cr => (0.5, -0.418_688, -0.081_312, 128.0),
    };
    offset + kr * f32::from(r) + kg * f32::from(g) + kb * f32::from(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A luma picture from `f(x, y)`.
    fn picture(w: u32, h: u32, f: impl Fn(u32, u32) -> f32) -> Vec<f32> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    fn run(w: u32, h: u32, mcu: (u32, u32), p: &[f32]) -> Option<DcDrift> {
        find(w, h, mcu, |y, out| out.copy_from_slice(&p[(y * w) as usize..((y + 1) * w) as usize]))
    }

    /// Smooth shading with a little noise, as a camera sees a scene.
    fn scene(x: u32, y: u32) -> f32 {
        let noise = ((x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503)) % 7) as f32 - 3.0;
        60.0 + 0.2 * x as f32 + 0.15 * y as f32 + 20.0 * ((x as f32) / 37.0).sin() + noise
    }

    /// `p` with every MCU from (r, c) on, in coding order, offset by `delta`.
    fn drifted(w: u32, mcu: (u32, u32), p: &[f32], (r, c): (u32, u32), delta: f32) -> Vec<f32> {
        let cols = w / mcu.0;
        let start = r * cols + c;
        p.iter()
            .enumerate()
            .map(|(i, &v)| {
                let (x, y) = (i as u32 % w, i as u32 / w);
                let unit = (y / mcu.1) * cols + x / mcu.0;
                if unit >= start { (v + delta).clamp(0.0, 255.0) } else { v }
            })
            .collect()
    }

    #[test]
    fn a_drift_is_found_where_it_starts() {
        let (w, h, mcu) = (640, 480, (16, 16));
        let clean = picture(w, h, scene);
        assert_eq!(run(w, h, mcu, &clean), None);
        for (at, delta) in [((9, 5), 40.0), ((17, 20), -25.0), ((2, 33), 60.0)] {
            let d = run(w, h, mcu, &drifted(w, mcu, &clean, at, delta)).expect("found");
            assert_eq!((d.mcu_row, d.mcu_col), at, "{d:?}");
            assert!((f32::from(d.levels) - delta).abs() <= 3.0, "{d:?}");
        }
        // 4:4:4 MCUs are 8x8.
        let d = run(w, h, (8, 8), &drifted(w, (8, 8), &clean, (30, 41), -30.0)).expect("found at 8 px");
        assert_eq!((d.mcu_row, d.mcu_col), (30, 41));
    }

    #[test]
    fn edges_bands_and_boxes_of_the_picture_are_not_drifts() {
        let (w, h, mcu) = (640, 480, (16, 16));
        // A dark timestamp band over the top 32 rows, aligned to the grid.
        let band = picture(w, h, |x, y| if y < 32 { 10.0 } else { scene(x, y) });
        assert_eq!(run(w, h, mcu, &band), None);
        // A bright box from column 320 to the right edge, rows 160..256.
        let boxed = picture(w, h, |x, y| if x >= 320 && (160..256).contains(&y) { 230.0 } else { scene(x, y) });
        assert_eq!(run(w, h, mcu, &boxed), None);
        // A bright lower half (a floor), and a strong gradient.
        let floor = picture(w, h, |x, y| if y >= 240 { 200.0 } else { scene(x, y) });
        assert_eq!(run(w, h, mcu, &floor), None);
        let ramp = picture(w, h, |x, y| (y as f32 * 0.5 + scene(x, y) * 0.2).min(255.0));
        assert_eq!(run(w, h, mcu, &ramp), None);
        // A straight edge across the whole of row 11's top, and the same
        // step on the last three MCUs of row 10: one staircase's two runs,
        // but row 11 steps right of column 17 too, where a drift would not.
        let edge = picture(w, h, |x, y| {
            let strip = if y >= 160 && x >= 592 { 40.0 } else { 0.0 };
            let below = if y >= 176 { 40.0 } else { 0.0 };
            scene(x, y) + strip + below
        });
        assert_eq!(run(w, h, mcu, &edge), None);
        // A texture with power-of-two periods (an XOR of the coordinates)
        // steps along the grid all over; one such picture was flagged
        // before the test required the MCUs beside the runs to stay flat.
        let xor = picture(w, h, |x, y| {
            let v = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503) ^ 9) as u8;
            0.299 * 9.0 + 0.587 * f32::from(v) + 0.114 * f32::from(v.wrapping_mul(7))
        });
        assert_eq!(run(w, h, mcu, &xor), None);
        // A drift too small to matter.
        let clean = picture(w, h, scene);
        assert_eq!(run(w, h, mcu, &drifted(w, mcu, &clean, (10, 10), 6.0)), None);
    }

    /// A row's plane values as the test reads them are each pixel's own:
    /// its byte of the plane in YCbCr, JPEG's transform of it in RGB.
    #[test]
    fn plane_lines_hold_each_pixels_value() {
        let row: Vec<u8> = (0..3 * 37u32).map(|i| (i * 97 % 256) as u8).collect();
        let (mut line, mut out) = (Vec::new(), vec![0.0f32; 37]);
        for (k, plane) in [Plane::Luma, Plane::Cb, Plane::Cr].into_iter().enumerate() {
            plane_line(Interleaved::Ycbcr, plane, &row, &mut line, &mut out);
            let want: Vec<f32> = row.chunks_exact(3).map(|px| f32::from(px[k])).collect();
            assert_eq!(out, want, "{plane}");
            plane_line(Interleaved::Rgb, plane, &row, &mut line, &mut out);
            let want: Vec<f32> = row.chunks_exact(3).map(|px| plane_of_rgb(plane, px[0], px[1], px[2])).collect();
            assert_eq!(out, want, "{plane}");
        }
    }

    /// The counts stand for the median: against the median itself, over
    /// random edges of both MCU widths, many at the threshold.
    #[test]
    fn a_median_is_skipped_exactly_when_it_is_under_the_shown_size() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let levels = [-9.0, -7.5, -7.0, -6.5, 0.0, 3.0, 6.5, 7.0, 7.5, 12.0];
        for len in [8, 16, 7, 1] {
            for _ in 0..20_000 {
                let mut steps: Vec<f32> = (0..len).map(|_| levels[rng.random_range(0..levels.len())]).collect();
                let m = median(&mut steps.clone());
                let want = if m.abs() >= SHOWN_LEVELS { m } else { 0.0 };
                assert_eq!(shown_median(&mut steps), want, "{steps:?}");
            }
        }
    }

    #[test]
    fn the_skipped_medians_could_not_have_shown_an_offset() {
        for levels in [MIN_DRIFT_LEVELS, 12.0, 15.0, 20.0, 40.0, 200.0] {
            assert!(levels - tolerance(levels) >= SHOWN_LEVELS, "{levels}");
        }
    }

    #[test]
    fn drifts_near_a_row_end_and_tiny_pictures_are_let_through() {
        let (w, h, mcu) = (640, 480, (16, 16));
        let clean = picture(w, h, scene);
        assert_eq!(run(w, h, mcu, &drifted(w, mcu, &clean, (10, 1), 50.0)), None);
        assert_eq!(run(w, h, mcu, &drifted(w, mcu, &clean, (10, 39), 50.0)), None);
        assert_eq!(run(64, 32, mcu, &picture(64, 32, scene)), None);
    }

    /// Headers of a baseline 4:2:0 frame of `w` x `h` (one scan, no restarts).
    fn baseline_420(w: u32, h: u32) -> JpegSummary {
        JpegSummary {
            width_px: w,
            height_px: h,
            components: 3,
            progressive: false,
            scans: 1,
            end_bytes: 0,
            trailing_bytes: 0,
            max_sampling: (2, 2),
            restarts_mid_row: false,
            restarts: false,
        }
    }

    /// An RGB picture of `scene` in luma, with chroma `cb(x, y)`, `cr(x, y)`.
    fn rgb_from(w: u32, h: u32, cb: impl Fn(u32, u32) -> f32, cr: impl Fn(u32, u32) -> f32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            let rgb = crate::codec::ycbcr_to_rgb(
                (scene(x, y) + 40.0) as u8,
                cb(x, y).clamp(0.0, 255.0) as u8,
                cr(x, y).clamp(0.0, 255.0) as u8,
            );
            image::Rgb(rgb)
        })
    }

    #[test]
    fn a_color_cast_from_a_damaged_chroma_dc_is_found_in_its_plane() {
        let (w, h) = (640, 480);
        let summary = baseline_420(w, h);
        let cb = |x: u32, y: u32| 120.0 + 6.0 * ((x as f32) / 53.0).sin() + 0.02 * y as f32;
        let cr = |x: u32, y: u32| 135.0 + 5.0 * ((y as f32) / 41.0).cos() - 0.01 * x as f32;
        let clean = rgb_from(w, h, cb, cr);
        assert_eq!(check_rgb(&clean, &summary), Ok(()));
        // Everything from MCU (6, 12) on, in coding order, 30 levels less Cr
        // (green-cyan), then 25 more Cb (blue): a cast, luma untouched.
        let from = |x: u32, y: u32| (y / 16) * (w / 16) + x / 16 >= 6 * (w / 16) + 12;
        let cast = rgb_from(w, h, cb, |x, y| cr(x, y) - if from(x, y) { 30.0 } else { 0.0 });
        let d = check_rgb(&cast, &summary).expect_err("a Cr cast");
        assert_eq!((d.plane, d.mcu_row, d.mcu_col), (Plane::Cr, 6, 12), "{d:?}");
        assert!((f32::from(d.levels) + 30.0).abs() <= 6.0, "{d:?}");
        assert!(d.to_string().contains("levels of red-difference chroma (Cr)"), "{d}");
        let blue = rgb_from(w, h, |x, y| cb(x, y) + if from(x, y) { 25.0 } else { 0.0 }, cr);
        let d = check_rgb(&blue, &summary).expect_err("a Cb cast");
        assert_eq!((d.plane, d.mcu_row, d.mcu_col), (Plane::Cb, 6, 12), "{d:?}");
        // A colored object of its own (a hat's color over a box of the
        // grid, to the right edge) is no cast.
        let boxed = rgb_from(w, h, cb, |x, y| cr(x, y) + if x >= 320 && (160..256).contains(&y) { 60.0 } else { 0.0 });
        assert_eq!(check_rgb(&boxed, &summary), Ok(()));
    }

    #[cfg(feature = "turbojpeg")]
    #[test]
    fn a_color_cast_is_found_in_the_chroma_planes_as_they_are() {
        let (w, h) = (640, 480);
        let summary = baseline_420(w, h);
        let cr = |x: u32, y: u32| 135.0 + 5.0 * ((y as f32) / 41.0).cos() - 0.01 * x as f32;
        let from = |x: u32, y: u32| (y / 16) * (w / 16) + x / 16 >= 9 * (w / 16) + 20;
        // A strong cast, which clips the RGB picture but not the planes.
        let cast = rgb_from(w, h, |_, _| 128.0, |x, y| cr(x, y) - if from(x, y) { 90.0 } else { 0.0 });
        let mut planes = crate::codec::Yuv420::from_rgb(&cast).expect("planes");
        let stride = planes.chroma_stride();
        let (_, _, crp) = planes.planes_mut();
        for y in 0..h / 2 {
            for x in 0..w / 2 {
                let want = cr(2 * x, 2 * y) - if from(2 * x, 2 * y) { 90.0 } else { 0.0 };
                crp[y as usize * stride + x as usize] = want.clamp(0.0, 255.0) as u8;
            }
        }
        let d = check_pixels(&Pixels::Yuv420(planes), &summary).expect_err("a Cr cast");
        assert_eq!((d.plane, d.mcu_row, d.mcu_col), (Plane::Cr, 9, 20), "{d:?}");
        assert!((f32::from(d.levels) + 90.0).abs() <= 6.0, "{d:?}");
    }
}
