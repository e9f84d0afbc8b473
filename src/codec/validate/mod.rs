//! Strict JPEG validation: a damaged camera frame is an error, never a
//! picture.
//!
//! Why: both decoders are built to show *something* for a damaged file.
//! With restart markers, zune-jpeg and libjpeg-turbo resynchronise at the
//! next RSTn, so garbage inside one interval still decodes, and a frame cut
//! short decodes with its missing rows filled grey. For this proxy that is
//! a leak: garbage over the rows with the colored marker (the paper's
//! section 6 cue) hides the marker while the rows with the face decode
//! cleanly, so the face is served in the clear (issue 10). The pipeline
//! turns any decode error into a privacy hold, so every backend calls
//! [`validate_jpeg`] first and decodes only what it accepts.
//!
//! What is checked, against ITU-T T.81 (the JPEG standard):
//!
//! * the marker structure (B.1): SOI, segments whose lengths stay inside
//!   the data, only the markers allowed where they are, EOI after the last
//!   scan, with named caps on segments and scans;
//! * the headers' consistency (B.2): one SOF0/1/2 frame header with 8-bit
//!   samples and 1 or 3 components within [`DecodeLimits`], quantisation
//!   and Huffman tables defined (and valid codes, C) before a scan uses
//!   them, scan components in frame order, sequential scans covering each
//!   component once, progressive scans following a valid progression
//!   (G.1.1.1) and covering every coefficient of every component down to
//!   the last refinement bit;
//! * every scan's entropy-coded data, decoded without dequantisation or
//!   IDCT (`scan`): each restart interval holds exactly its MCUs, ends in
//!   1-bit padding directly followed by RST0..7 in sequence, and there are
//!   exactly ceil(MCUs / restart interval) intervals. Progressive scans are
//!   decoded too, refinements included.
//!
//! Frames that leave out their Huffman tables (the MJPEG convention, see
//! `mjpeg`: no DHT before the first scan) use T.81 K.3's tables for slots 0
//! and 1, as both backends then do. A frame with tables of its own must
//! define every one it uses.
//!
//! Bytes after EOI are accepted (cameras pad frames, and some append a
//! second image); neither decoder reads past EOI, so they are never
//! decoded, and the proxy serves its own encode, never the camera's bytes.
//! [`JpegSummary::trailing_bytes`] counts them.
//!
//! Not supported (an error, like in the decoders): arithmetic coding,
//! lossless and hierarchical JPEG, 12-bit samples, DNL-defined heights, CMYK.
//!
//! What no validator can see: damage that turns valid data into other
//! valid data (a flipped bit inside a coefficient's magnitude bits). Such a
//! frame decodes to a slightly different, complete picture. Where the bit
//! was in a DC difference, everything after it is offset in brightness;
//! the backends look for that in the decoded picture (`codec::drift`).

mod bits;
mod damage;
mod huffman;
mod scan;
#[cfg(test)]
mod tests;

pub use damage::{DamageKind, JpegDamage, ScanPos};

use super::{CodecError, DecodeLimits};
use huffman::{HuffTable, NO_CODES, cached_table, standard_tables};
use scan::{Bounds, ScanInput, ScanKind, check_scan, marker_at};
use std::cell::RefCell;
use std::rc::Rc;

/// Cap on the scans of one frame (a baseline frame has 1 to 3, libjpeg's
/// progressive script 10).
pub const MAX_SCANS: usize = 128;
/// Cap on the marker segments of one frame other than scans (tables,
/// APPn, COM). Cameras send fewer than 20.
pub const MAX_SEGMENTS: usize = 1024;
/// Cap on Huffman table definitions in one frame (progressive encoders
/// may redefine them before each scan).
pub const MAX_HUFFMAN_TABLES: usize = 256;
/// Progressive history kept allocated between frames, in blocks (2 MiB);
/// a larger one is freed after its frame.
const HISTORY_KEEP_BLOCKS: usize = 1 << 18;

thread_local! {
    /// Per thread, reused: the nonzero-coefficient bitmaps of progressive
    /// frames, so a stream of them does not allocate per frame.
    static HISTORY: RefCell<Vec<u64>> = const { RefCell::new(Vec::new()) };
}

/// What a valid JPEG is, as its headers say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JpegSummary {
    pub width_px: u32,
    pub height_px: u32,
    /// Color components (1 gray, 3 color).
    pub components: u8,
    pub progressive: bool,
    pub scans: u16,
    /// Offset just past the EOI marker.
    pub end_bytes: usize,
    /// Bytes after EOI: accepted, never decoded.
    pub trailing_bytes: usize,
    /// The largest horizontal and vertical sampling factors (4:2:0 is
    /// (2, 2), 4:1:1 is (4, 1)).
    pub max_sampling: (u8, u8),
    /// Some scan has restart intervals that do not end at the end of an
    /// MCU row (or are in a non-interleaved scan of a color frame).
    pub restarts_mid_row: bool,
    /// Some scan has restart intervals.
    pub restarts: bool,
}

/// Checks that `jpeg` is one complete, undamaged JPEG within `limits`
/// (see the module docs for what that means). Runs before every decode.
pub fn validate_jpeg(jpeg: &[u8], limits: &DecodeLimits) -> Result<JpegSummary, CodecError> {
    limits.check_jpeg_input(jpeg)?;
    HISTORY.with_borrow_mut(|history| {
        let result = Validator::new(jpeg, limits, history).run();
        if history.capacity() > HISTORY_KEEP_BLOCKS {
            *history = Vec::new();
        }
        result
    })
}

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Component {
    id: u8,
    h: u32,
    v: u32,
    quant_table: u8,
    /// The component's size in 8x8 blocks (T.81 A.1.1), what a
    /// single-component scan codes.
    blocks_wide: u32,
    blocks_high: u32,
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Frame {
    progressive: bool,
    components: [Component; 4],
    count: usize,
    mcus_wide: u32,
    mcus_high: u32,
    max_sampling: (u8, u8),
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Scan {
    index: u16,
    count: usize,
    /// Indices into the frame's components, in frame order.
    components: [usize; 4],
    ss: u8,
    se: u8,
}

fn damage(offset: usize, kind: DamageKind) -> CodecError {
    CodecError::Damaged(JpegDamage { offset, kind })
}

struct Validator<'a> {
    data: &'a [u8],
    limits: &'a DecodeLimits,
    history: &'a mut Vec<u64>,
    width_px: u32,
    height_px: u32,
    frame: Option<Frame>,
    /// Quantisation tables by slot, zigzag order; `None` until defined.
    quant: [Option<[u16; 64]>; 4],
    /// Each component's table as its first scan found it (libjpeg latches
    /// it there too): progressive refinements are bounded by the same one.
    latched_quant: [Option<[u16; 64]>; 4],
    dc: [Option<Rc<HuffTable>>; 4],
    ac: [Option<Rc<HuffTable>>; 4],
    huffman_tables: usize,
    /// No DHT came before the first scan: slots 0 and 1 default to T.81 K.3.
    standard_tables: bool,
    restart_interval: u32,
    /// See [`JpegSummary::restarts_mid_row`].
    restarts_mid_row: bool,
    /// See [`JpegSummary::restarts`].
    restarts: bool,
    scans: u16,
    segments: usize,
    /// Sequential: which components a scan has coded.
    coded: [bool; 4],
    /// Progressive: per component and coefficient (zigzag), the point
    /// transform Al of the last scan that coded it, -1 before any.
    progress: [[i8; 64]; 4],
    history_offsets: [usize; 5],
}

impl<'a> Validator<'a> {
    fn new(data: &'a [u8], limits: &'a DecodeLimits, history: &'a mut Vec<u64>) -> Self {
        Self {
            data,
            limits,
            history,
            width_px: 0,
            height_px: 0,
            frame: None,
            quant: [None; 4],
            latched_quant: [None; 4],
            dc: [None, None, None, None],
            ac: [None, None, None, None],
            huffman_tables: 0,
            standard_tables: false,
            restart_interval: 0,
            restarts_mid_row: false,
            restarts: false,
            scans: 0,
            segments: 0,
            coded: [false; 4],
            progress: [[-1; 64]; 4],
            history_offsets: [0; 5],
        }
    }

    fn run(mut self) -> Result<JpegSummary, CodecError> {
        let data = self.data;
        let mut pos = 2; // after SOI, checked by check_jpeg_input
        loop {
            let Some((marker, after)) = marker_at(data, pos) else {
                if data.get(pos..).is_none_or(|rest| rest.iter().all(|&b| b == 0xFF)) {
                    let kind = if self.scans > 0 { DamageKind::MissingEoi } else { DamageKind::EndsInHeaders };
                    return Err(damage(pos, kind));
                }
                let found = data.get(pos).copied().filter(|&b| b != 0xFF).unwrap_or(0x00);
                return Err(damage(pos, DamageKind::NotAMarker { found }));
            };
            pos = match marker {
                0xD9 => return self.finish(pos, after),
                0xDA => self.scan(pos, after)?,
                0xC0..=0xC2 => {
                    let (payload, end) = self.segment(marker, pos, after)?;
                    self.frame_header(marker, payload, pos)?;
                    end
                }
                0xC4 => {
                    let (payload, end) = self.segment(marker, pos, after)?;
                    self.huffman_segment(payload, pos)?;
                    end
                }
                0xDB => {
                    let (payload, end) = self.segment(marker, pos, after)?;
                    self.quant_segment(payload, pos)?;
                    end
                }
                0xDD => {
                    let (payload, end) = self.segment(marker, pos, after)?;
                    let &[hi, lo] = payload else {
                        return Err(damage(pos, DamageKind::BadSegment { marker, what: "DRI length is not 4" }));
                    };
                    self.restart_interval = u32::from(u16::from_be_bytes([hi, lo]));
                    end
                }
                0xE0..=0xEF | 0xFE => self.segment(marker, pos, after)?.1,
                0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF | 0xCC | 0xDE | 0xDF => {
                    return Err(CodecError::Unsupported("lossless, hierarchical or arithmetic-coded JPEG".into()));
                }
                0xDC => return Err(CodecError::Unsupported("JPEG whose height is set by a DNL marker".into())),
                _ => {
                    let context = if self.scans > 0 { "between scans" } else { "among the headers" };
                    return Err(damage(pos, DamageKind::UnexpectedMarker { marker, context }));
                }
            };
        }
    }

    /// A marker segment's payload and the offset after it.
    fn segment(&mut self, marker: u8, pos: usize, after: usize) -> Result<(&'a [u8], usize), CodecError> {
        self.segments += 1;
        if self.segments > MAX_SEGMENTS {
            return Err(damage(pos, DamageKind::TooMany { what: "marker segments", max: MAX_SEGMENTS }));
        }
        let data = self.data;
        let Some(&[hi, lo]) = data.get(after..after + 2) else {
            return Err(damage(pos, DamageKind::EndsInHeaders));
        };
        let len = usize::from(u16::from_be_bytes([hi, lo]));
        if len < 2 {
            return Err(damage(pos, DamageKind::BadSegment { marker, what: "length under 2" }));
        }
        match data.get(after + 2..after + len) {
            Some(payload) => Ok((payload, after + len)),
            None => Err(damage(pos, DamageKind::SegmentPastEnd { marker, len })),
        }
    }

    /// SOF0 (baseline), SOF1 (extended sequential) or SOF2 (progressive),
    /// all Huffman-coded (T.81 B.2.2).
    fn frame_header(&mut self, marker: u8, p: &[u8], pos: usize) -> Result<(), CodecError> {
        let bad = |what| Err(damage(pos, DamageKind::BadSegment { marker, what }));
        if self.frame.is_some() {
            return Err(damage(pos, DamageKind::UnexpectedMarker { marker, context: "a second frame header" }));
        }
        let [precision, y_hi, y_lo, x_hi, x_lo, count, rest @ ..] = p else {
            return bad("frame header too short");
        };
        let count = usize::from(*count);
        if rest.len() != 3 * count {
            return bad("frame header length does not match its component count");
        }
        if *precision != 8 {
            return Err(CodecError::Unsupported(format!("{precision}-bit JPEG samples")));
        }
        let (height, width) = (u16::from_be_bytes([*y_hi, *y_lo]), u16::from_be_bytes([*x_hi, *x_lo]));
        if height == 0 {
            return Err(CodecError::Unsupported("JPEG whose height is set by a DNL marker".into()));
        }
        self.limits.check_dimensions(u32::from(width), u32::from(height))?;
        if count != 1 && count != 3 {
            return Err(CodecError::Unsupported(format!("JPEG with {count} color components")));
        }
        let mut components = [Component::default(); 4];
        for (i, c) in rest.chunks_exact(3).enumerate() {
            let (h, v) = (u32::from(c[1] >> 4), u32::from(c[1] & 15));
            if !(1..=4).contains(&h) || !(1..=4).contains(&v) {
                return bad("sampling factor outside 1..=4");
            }
            if c[2] > 3 {
                return bad("quantization table id over 3");
            }
            if components[..i].iter().any(|other| other.id == c[0]) {
                return bad("two components with one id");
            }
            components[i] = Component { id: c[0], h, v, quant_table: c[2], ..Component::default() };
        }
        let components_used = &mut components[..count];
        let h_max = components_used.iter().map(|c| c.h).max().unwrap_or(1);
        let v_max = components_used.iter().map(|c| c.v).max().unwrap_or(1);
        let (width, height) = (u32::from(width), u32::from(height));
        for c in components_used.iter_mut() {
            if h_max % c.h != 0 || v_max % c.v != 0 {
                return Err(CodecError::Unsupported("fractional chroma subsampling".into()));
            }
            c.blocks_wide = (width * c.h).div_ceil(h_max).div_ceil(8);
            c.blocks_high = (height * c.v).div_ceil(v_max).div_ceil(8);
        }
        let progressive = marker == 0xC2;
        if progressive {
            // One bitmap per block of each component, for AC refinement.
            let mut total = 0;
            for (i, c) in components_used.iter().enumerate() {
                self.history_offsets[i] = total;
                total += c.blocks_wide as usize * c.blocks_high as usize;
            }
            self.history_offsets[count] = total;
            self.history.clear();
            self.history.resize(total, 0);
        }
        self.width_px = width;
        self.height_px = height;
        self.frame = Some(Frame {
            progressive,
            components,
            count,
            mcus_wide: width.div_ceil(8 * h_max),
            mcus_high: height.div_ceil(8 * v_max),
            max_sampling: (h_max as u8, v_max as u8),
        });
        Ok(())
    }

    /// DHT (T.81 B.2.4.2): one or more tables.
    fn huffman_segment(&mut self, mut p: &[u8], pos: usize) -> Result<(), CodecError> {
        let bad = |what| Err(damage(pos, DamageKind::BadSegment { marker: 0xC4, what }));
        while let [class_slot, rest @ ..] = p {
            self.huffman_tables += 1;
            if self.huffman_tables > MAX_HUFFMAN_TABLES {
                return Err(damage(pos, DamageKind::TooMany { what: "Huffman tables", max: MAX_HUFFMAN_TABLES }));
            }
            let (class, slot) = (class_slot >> 4, usize::from(class_slot & 15));
            if class > 1 || slot > 3 {
                return bad("Huffman table class over 1 or slot over 3");
            }
            let Some((counts, rest)) = rest.split_first_chunk::<16>() else {
                return bad("Huffman table runs past its segment");
            };
            let total: usize = counts.iter().map(|&n| usize::from(n)).sum();
            let Some(values) = rest.get(..total) else {
                return bad("Huffman table runs past its segment");
            };
            // libjpeg and zune-jpeg both refuse DC categories over 15 here.
            if class == 0 && values.iter().any(|&v| v > 15) {
                return bad("DC Huffman table with a category over 15");
            }
            let table = match cached_table(class, counts, values) {
                Ok(table) => table,
                Err(what) => return bad(what),
            };
            if class == 0 {
                self.dc[slot] = Some(table);
            } else {
                self.ac[slot] = Some(table);
            }
            p = &rest[total..];
        }
        Ok(())
    }

    /// DQT (T.81 B.2.4.1): one or more tables, 8- or 16-bit, no zero entry.
    fn quant_segment(&mut self, mut p: &[u8], pos: usize) -> Result<(), CodecError> {
        let bad = |what| Err(damage(pos, DamageKind::BadSegment { marker: 0xDB, what }));
        while let [precision_slot, rest @ ..] = p {
            let (precision, slot) = (precision_slot >> 4, usize::from(precision_slot & 15));
            if precision > 1 || slot > 3 {
                return bad("quantization table precision over 1 or slot over 3");
            }
            let size = 64 * (1 + usize::from(precision));
            let Some(values) = rest.get(..size) else {
                return bad("quantization table runs past its segment");
            };
            let table: [u16; 64] = if precision == 0 {
                std::array::from_fn(|k| u16::from(values[k]))
            } else {
                std::array::from_fn(|k| u16::from_be_bytes([values[2 * k], values[2 * k + 1]]))
            };
            if table.contains(&0) {
                return bad("zero quantization value");
            }
            self.quant[slot] = Some(table);
            p = &rest[size..];
        }
        Ok(())
    }

    /// SOS (T.81 B.2.3) and its entropy-coded data; returns the offset of
    /// the marker after the data.
    fn scan(&mut self, pos: usize, after: usize) -> Result<usize, CodecError> {
        let Some(frame) = self.frame else {
            return Err(damage(
                pos,
                DamageKind::UnexpectedMarker { marker: 0xDA, context: "scan before the frame header" },
            ));
        };
        if usize::from(self.scans) >= MAX_SCANS {
            return Err(damage(pos, DamageKind::TooMany { what: "scans", max: MAX_SCANS }));
        }
        let index = self.scans;
        let (p, data_start) = self.segment(0xDA, pos, after)?;
        let header = |what| Err(damage(pos, DamageKind::BadScanHeader { scan: index, what }));
        let progression = |what| Err(damage(pos, DamageKind::BadProgression { scan: index, what }));
        let Some((&count, rest)) = p.split_first() else {
            return header("empty scan header");
        };
        let count = usize::from(count);
        if count == 0 || count > frame.count || rest.len() != 2 * count + 3 {
            return header("component count does not fit the frame or the header length");
        }
        let mut scan = Scan { index, count, components: [0; 4], ss: 0, se: 0 };
        let mut tables = [(0usize, 0usize); 4];
        for (i, sel) in rest[..2 * count].chunks_exact(2).enumerate() {
            let Some(ci) = frame.components[..frame.count].iter().position(|c| c.id == sel[0]) else {
                return header("component not in the frame");
            };
            if i > 0 && ci <= scan.components[i - 1] {
                return header("components out of frame order or repeated");
            }
            scan.components[i] = ci;
            tables[i] = (usize::from(sel[1] >> 4), usize::from(sel[1] & 15));
            if tables[i].0 > 3 || tables[i].1 > 3 {
                return header("Huffman table slot over 3");
            }
            if self.latched_quant[ci].is_none() {
                self.latched_quant[ci] = self.quant[usize::from(frame.components[ci].quant_table)];
            }
            if self.latched_quant[ci].is_none() {
                return header("quantization table not defined");
            }
        }
        let [ss, se, approx] = [rest[2 * count], rest[2 * count + 1], rest[2 * count + 2]];
        let (ah, al) = (approx >> 4, approx & 15);
        (scan.ss, scan.se) = (ss, se);
        if count > 1 {
            let blocks: u32 =
                scan.components[..count].iter().map(|&ci| frame.components[ci].h * frame.components[ci].v).sum();
            if blocks > 10 {
                return header("more than 10 blocks per MCU");
            }
        }
        let kind = if !frame.progressive {
            if (ss, se, ah, al) != (0, 63, 0, 0) {
                return header("sequential scan with spectral selection or successive approximation");
            }
            for &ci in &scan.components[..count] {
                if std::mem::replace(&mut self.coded[ci], true) {
                    return progression("a component coded twice");
                }
            }
            ScanKind::Sequential
        } else {
            let kind = match (ss, ah) {
                (0, 0) => ScanKind::DcFirst,
                (0, _) => ScanKind::DcRefine,
                (_, 0) => ScanKind::AcFirst,
                _ => ScanKind::AcRefine,
            };
            if ss == 0 && se != 0 {
                return header("DC scan that also codes AC coefficients");
            }
            if ss > 0 && (se < ss || se > 63 || count != 1) {
                return header("AC scan with a bad band or more than one component");
            }
            if ah > 13 || al > 13 {
                return header("successive approximation bit over 13");
            }
            if ah != 0 && al + 1 != ah {
                return progression("refinement scan that does not refine by one bit");
            }
            for &ci in &scan.components[..count] {
                let state = &mut self.progress[ci];
                if ss > 0 && state[0] < 0 {
                    return progression("AC scan before the component's DC scan");
                }
                let expected = if ah == 0 { -1 } else { ah as i8 };
                for coefficient in &mut state[usize::from(ss)..=usize::from(se)] {
                    if *coefficient != expected {
                        return progression("coefficient coded twice or refined out of order");
                    }
                    *coefficient = al as i8;
                }
            }
            kind
        };
        if index == 0 {
            self.standard_tables = self.huffman_tables == 0;
        }
        let standard: &[HuffTable] = if self.standard_tables { standard_tables() } else { &[] };
        let mut dc_tables = [&NO_CODES; 4];
        let mut ac_tables = [&NO_CODES; 4];
        for i in 0..count {
            let (dc, ac) = tables[i];
            if matches!(kind, ScanKind::Sequential | ScanKind::DcFirst) {
                match self.dc[dc].as_deref().or_else(|| standard.get(2 * dc)) {
                    Some(table) => dc_tables[i] = table,
                    None => return header("DC Huffman table not defined"),
                }
            }
            if matches!(kind, ScanKind::Sequential | ScanKind::AcFirst | ScanKind::AcRefine) {
                match self.ac[ac].as_deref().or_else(|| standard.get(2 * ac + 1)) {
                    Some(table) => ac_tables[i] = table,
                    None => return header("AC Huffman table not defined"),
                }
            }
        }
        let ci = scan.components[0];
        let history = match kind {
            ScanKind::AcFirst | ScanKind::AcRefine => {
                self.history.get_mut(self.history_offsets[ci]..self.history_offsets[ci + 1]).unwrap_or_default()
            }
            _ => &mut [],
        };
        let bounds = std::array::from_fn(|i| {
            let quant = self.latched_quant[scan.components[i]].unwrap_or([1; 64]);
            Bounds::new(&quant, al)
        });
        let mut input = ScanInput { dc: dc_tables, ac: ac_tables, bounds, history };
        let end = check_scan(self.data, data_start, &frame, &scan, kind, self.restart_interval, &mut input)?;
        let interleaved = scan.count == frame.count;
        self.restarts |= self.restart_interval != 0;
        if self.restart_interval != 0 && (!interleaved || !self.restart_interval.is_multiple_of(frame.mcus_wide)) {
            self.restarts_mid_row = true;
        }
        self.scans += 1;
        Ok(end)
    }

    fn finish(self, pos: usize, after: usize) -> Result<JpegSummary, CodecError> {
        let Some(frame) = &self.frame else {
            return Err(damage(pos, DamageKind::UnexpectedMarker { marker: 0xD9, context: "EOI before any frame" }));
        };
        if self.scans == 0 {
            return Err(damage(pos, DamageKind::UnexpectedMarker { marker: 0xD9, context: "EOI before any scan" }));
        }
        for (i, c) in frame.components[..frame.count].iter().enumerate() {
            let complete = if frame.progressive { self.progress[i].iter().all(|&al| al == 0) } else { self.coded[i] };
            if !complete {
                let what = if frame.progressive { "lacks coefficients or refinement bits" } else { "has no scan" };
                return Err(damage(pos, DamageKind::Incomplete { component: c.id, what }));
            }
        }
        Ok(JpegSummary {
            width_px: self.width_px,
            height_px: self.height_px,
            components: frame.count as u8,
            progressive: frame.progressive,
            scans: self.scans,
            end_bytes: after,
            trailing_bytes: self.data.len() - after,
            max_sampling: frame.max_sampling,
            restarts_mid_row: self.restarts_mid_row,
            restarts: self.restarts,
        })
    }
}
