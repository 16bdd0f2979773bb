//! Linux IIO buffered scans, decoded without any I/O.
//!
//! A buffered IIO device (`/dev/iio:deviceN`) delivers *scans*: one record
//! per trigger holding every enabled channel, laid out by scan index with
//! each element aligned to its own size, as the kernel's
//! `iio_compute_scan_bytes` does. Each element is described by
//! `scan_elements/in_<channel>_type`, e.g. `le:s12/16>>4` (little endian,
//! signed, 12 significant bits stored in 16, shifted left by 4), and turned
//! into SI by `(raw + offset) * scale` (`in_<channel>_scale`, `_offset`)
//! and the unit of the IIO ABI (m/s², rad/s, gauss, kPa, m°C, ns).
//!
//! This module parses those strings, computes the layout, maps device axes
//! onto the body frame FRD, and decodes a scan into a fixed [`Scan`]
//! without allocating, so the live reader can decode every sample into a
//! preallocated buffer. A short scan is an error the caller counts and
//! flags; a raw value at the limit of its bits is reported as saturated.

use std::fmt;

/// Byte order of a scan element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endian {
    /// `le`.
    Little,
    /// `be`.
    Big,
}

/// A parsed `in_*_type`: `le|be:s|u<bits>/<storagebits>[X<repeat>]>><shift>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanType {
    /// Byte order.
    pub endian: Endian,
    /// Two's complement signed.
    pub signed: bool,
    /// Significant bits.
    pub bits: u8,
    /// Bits the element occupies in the scan (8, 16, 32 or 64).
    pub storage_bits: u8,
    /// Right shift to apply before masking.
    pub shift: u8,
    /// Number of repeated values (1 for an ordinary channel).
    pub repeat: u8,
}

/// Why a `in_*_type` string cannot be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanTypeError {
    /// The text.
    pub text: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl fmt::Display for ScanTypeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "scan type {:?}: {} (expected e.g. le:s12/16>>4)",
            self.text, self.reason
        )
    }
}

impl std::error::Error for ScanTypeError {}

impl ScanType {
    /// Parses the content of a `scan_elements/in_*_type` file (surrounding
    /// whitespace ignored).
    pub fn parse(text: &str) -> Result<Self, ScanTypeError> {
        let trimmed = text.trim();
        let err = |reason| ScanTypeError {
            text: trimmed.to_owned(),
            reason,
        };
        let (endian, rest) = trimmed
            .split_once(':')
            .ok_or_else(|| err("no ':' after the byte order"))?;
        let endian = match endian {
            "le" => Endian::Little,
            "be" => Endian::Big,
            _ => return Err(err("byte order is neither le nor be")),
        };
        let mut chars = rest.chars();
        let signed = match chars.next() {
            Some('s') => true,
            Some('u') => false,
            _ => return Err(err("sign is neither s nor u")),
        };
        let rest = chars.as_str();
        let (sizes, shift) = rest
            .split_once(">>")
            .ok_or_else(|| err("no '>>' before the shift"))?;
        let shift: u8 = shift.parse().map_err(|_| err("shift is not a number"))?;
        let (bits, storage) = sizes
            .split_once('/')
            .ok_or_else(|| err("no '/' between bits and storage bits"))?;
        let (storage, repeat) = match storage.split_once('X') {
            Some((s, r)) => (
                s,
                r.parse::<u8>().map_err(|_| err("repeat is not a number"))?,
            ),
            None => (storage, 1),
        };
        let bits: u8 = bits.parse().map_err(|_| err("bits is not a number"))?;
        let storage_bits: u8 = storage
            .parse()
            .map_err(|_| err("storage bits is not a number"))?;
        if !matches!(storage_bits, 8 | 16 | 32 | 64) {
            return Err(err("storage bits must be 8, 16, 32 or 64"));
        }
        if bits == 0 || bits > storage_bits {
            return Err(err("bits must be within 1..storage bits"));
        }
        if u16::from(shift) + u16::from(bits) > u16::from(storage_bits) {
            return Err(err("shift + bits exceed the storage bits"));
        }
        if repeat == 0 {
            return Err(err("repeat must be at least 1"));
        }
        Ok(Self {
            endian,
            signed,
            bits,
            storage_bits,
            shift,
            repeat,
        })
    }

    /// Bytes the element takes in a scan (all repeats).
    pub fn storage_bytes(&self) -> usize {
        usize::from(self.storage_bits / 8) * usize::from(self.repeat)
    }

    /// The first value of the element stored at the start of `bytes`:
    /// shifted, masked and sign-extended. None when `bytes` is too short.
    pub fn extract(&self, bytes: &[u8]) -> Option<i128> {
        let n = usize::from(self.storage_bits / 8);
        let raw = bytes.get(..n)?;
        let mut word = [0u8; 8];
        let value = match self.endian {
            Endian::Little => {
                word.get_mut(..n)?.copy_from_slice(raw);
                u64::from_le_bytes(word)
            }
            Endian::Big => {
                word.get_mut(8 - n..)?.copy_from_slice(raw);
                u64::from_be_bytes(word)
            }
        };
        let value = value >> self.shift;
        let bits = u32::from(self.bits);
        let masked = if bits >= 64 {
            value
        } else {
            value & ((1u64 << bits) - 1)
        };
        Some(if self.signed {
            let unused = 64 - bits;
            i128::from(((masked << unused) as i64) >> unused)
        } else {
            i128::from(masked)
        })
    }

    /// The smallest and largest raw value the element can hold.
    pub fn limits(&self) -> (i128, i128) {
        let bits = u32::from(self.bits);
        if self.signed {
            (-(1i128 << (bits - 1)), (1i128 << (bits - 1)) - 1)
        } else {
            (0, (1i128 << bits) - 1)
        }
    }
}

/// What a channel measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// `accel`: specific force; IIO unit m/s².
    Accel,
    /// `anglvel`: angular rate; IIO unit rad/s.
    AnglVel,
    /// `magn`: magnetic field; IIO unit gauss.
    Magn,
    /// `pressure`: IIO unit kPa.
    Pressure,
    /// `temp`: IIO unit m°C.
    Temp,
    /// `timestamp`: ns of the device's clock (`current_timestamp_clock`).
    Timestamp,
}

impl Quantity {
    /// The IIO channel type name.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Accel => "accel",
            Quantity::AnglVel => "anglvel",
            Quantity::Magn => "magn",
            Quantity::Pressure => "pressure",
            Quantity::Temp => "temp",
            Quantity::Timestamp => "timestamp",
        }
    }

    /// Factor from the IIO ABI unit to PNS's: µT per gauss, Pa per kPa, °C per m°C.
    pub fn to_pns_unit(self) -> f64 {
        match self {
            Quantity::Magn => 100.0,
            Quantity::Pressure => 1000.0,
            Quantity::Temp => 1e-3,
            Quantity::Accel | Quantity::AnglVel | Quantity::Timestamp => 1.0,
        }
    }

    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "accel" => Quantity::Accel,
            "anglvel" => Quantity::AnglVel,
            "magn" => Quantity::Magn,
            "pressure" => Quantity::Pressure,
            "temp" => Quantity::Temp,
            "timestamp" => Quantity::Timestamp,
            _ => return None,
        })
    }
}

/// A channel PNS uses: a quantity and, for vectors, the device axis (0..3 = x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId {
    /// What it measures.
    pub quantity: Quantity,
    /// Device axis of a vector quantity.
    pub axis: Option<usize>,
}

impl ChannelId {
    /// Recognises a scan element by its sysfs stem (`in_accel_x`,
    /// `in_anglvel_z`, `in_magn_y`, `in_pressure`, `in_pressure0`,
    /// `in_temp`, `in_timestamp`); None for channels PNS does not use.
    pub fn from_stem(stem: &str) -> Option<Self> {
        let rest = stem.strip_prefix("in_")?;
        let (kind, modifier) = match rest.split_once('_') {
            Some((k, m)) => (k, Some(m)),
            None => (rest, None),
        };
        let kind = kind.trim_end_matches(|c: char| c.is_ascii_digit());
        let quantity = Quantity::from_name(kind)?;
        let vector = matches!(
            quantity,
            Quantity::Accel | Quantity::AnglVel | Quantity::Magn
        );
        let axis = match (vector, modifier) {
            (true, Some("x")) => Some(0),
            (true, Some("y")) => Some(1),
            (true, Some("z")) => Some(2),
            (false, None) => None,
            _ => return None,
        };
        Some(Self { quantity, axis })
    }

    /// The sysfs stem (`in_accel_x`).
    pub fn stem(&self) -> String {
        match self.axis {
            Some(a) => format!(
                "in_{}_{}",
                self.quantity.name(),
                ["x", "y", "z"].get(a).unwrap_or(&"x")
            ),
            None => format!("in_{}", self.quantity.name()),
        }
    }
}

/// One enabled channel as sysfs describes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelSpec {
    /// Which channel.
    pub id: ChannelId,
    /// `in_*_index`: its position in the scan.
    pub index: u32,
    /// `in_*_type`.
    pub scan_type: ScanType,
    /// `in_*_scale` (1 when the device has none).
    pub scale: f64,
    /// `in_*_offset` (0 when the device has none).
    pub offset: f64,
}

/// A channel placed in the scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Element {
    /// The channel.
    pub spec: ChannelSpec,
    /// Its first byte in the scan.
    pub byte_offset: usize,
}

/// Why a set of channels has no layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LayoutError {
    /// No channel enabled.
    Empty,
    /// Two channels claim one scan index.
    DuplicateIndex(u32),
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LayoutError::Empty => write!(f, "no channel PNS uses is enabled"),
            LayoutError::DuplicateIndex(i) => write!(f, "two channels have scan index {i}"),
        }
    }
}

impl std::error::Error for LayoutError {}

/// The byte layout of one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanLayout {
    elements: Vec<Element>,
    scan_bytes: usize,
}

fn round_up(value: usize, to: usize) -> usize {
    if to == 0 {
        value
    } else {
        value.div_ceil(to) * to
    }
}

impl ScanLayout {
    /// Lays out the enabled channels as the kernel does: in scan-index
    /// order, each aligned to its own size, the whole scan padded to the
    /// largest element.
    pub fn new(mut channels: Vec<ChannelSpec>) -> Result<Self, LayoutError> {
        if channels.is_empty() {
            return Err(LayoutError::Empty);
        }
        channels.sort_by_key(|c| c.index);
        if let Some(pair) = channels.windows(2).find(|w| match w {
            [a, b] => a.index == b.index,
            _ => false,
        }) && let Some(first) = pair.first()
        {
            return Err(LayoutError::DuplicateIndex(first.index));
        }
        let mut bytes = 0;
        let mut largest = 0;
        let mut elements = Vec::with_capacity(channels.len());
        for spec in channels {
            let length = spec.scan_type.storage_bytes();
            bytes = round_up(bytes, length);
            elements.push(Element {
                spec,
                byte_offset: bytes,
            });
            bytes += length;
            largest = largest.max(length);
        }
        Ok(Self {
            elements,
            scan_bytes: round_up(bytes, largest),
        })
    }

    /// Bytes of one scan.
    pub fn scan_bytes(&self) -> usize {
        self.scan_bytes
    }

    /// The elements in scan order.
    pub fn elements(&self) -> &[Element] {
        &self.elements
    }

    /// True when a channel of `quantity` is in the scan.
    pub fn has(&self, quantity: Quantity) -> bool {
        self.elements.iter().any(|e| e.spec.id.quantity == quantity)
    }
}

/// How device axes map onto the body frame FRD: `frd[i] = sign[i] * device[source[i]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    /// Device axis feeding each FRD axis.
    pub source: [usize; 3],
    /// Its sign.
    pub sign: [f64; 3],
}

impl Default for AxisMap {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl AxisMap {
    /// Device axes are FRD axes.
    pub const IDENTITY: Self = Self {
        source: [0, 1, 2],
        sign: [1.0; 3],
    };

    /// Parses `["x", "-y", "-z"]`: the device axis (with sign) that is the
    /// FRD x (forward), y (right) and z (down) axis. Every device axis once.
    pub fn parse<S: AsRef<str>>(axes: &[S]) -> Result<Self, String> {
        let [x, y, z] = axes else {
            return Err(format!("{} axes given, expected 3", axes.len()));
        };
        let mut map = Self::IDENTITY;
        for (i, text) in [x, y, z].iter().enumerate() {
            let text = text.as_ref().trim();
            let (sign, name) = match text.strip_prefix('-') {
                Some(n) => (-1.0, n),
                None => (1.0, text.strip_prefix('+').unwrap_or(text)),
            };
            let source = match name {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                _ => {
                    return Err(format!(
                        "axis {text:?} is not x, y or z with an optional sign"
                    ));
                }
            };
            if let (Some(s), Some(g)) = (map.source.get_mut(i), map.sign.get_mut(i)) {
                *s = source;
                *g = sign;
            }
        }
        let mut seen = [false; 3];
        for s in map.source {
            if let Some(flag) = seen.get_mut(s) {
                *flag = true;
            }
        }
        if seen != [true; 3] {
            return Err("each of x, y and z must appear once".to_owned());
        }
        Ok(map)
    }

    /// The FRD vector of a device vector.
    pub fn apply(&self, device: &[f64; 3]) -> [f64; 3] {
        let mut out = [f64::NAN; 3];
        for (o, (s, g)) in out.iter_mut().zip(self.source.iter().zip(self.sign)) {
            *o = device.get(*s).map_or(f64::NAN, |v| g * v);
        }
        out
    }
}

/// Axis maps of the three vector sensors of one device.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeviceAxes {
    /// Accelerometer.
    pub accel: AxisMap,
    /// Gyroscope.
    pub anglvel: AxisMap,
    /// Magnetometer.
    pub magn: AxisMap,
}

/// `Scan::present` bits.
pub mod present {
    /// Accelerometer (all three axes).
    pub const ACCEL: u32 = 1 << 0;
    /// Gyroscope.
    pub const ANGLVEL: u32 = 1 << 1;
    /// Magnetometer.
    pub const MAGN: u32 = 1 << 2;
    /// Pressure.
    pub const PRESSURE: u32 = 1 << 3;
    /// Temperature.
    pub const TEMP: u32 = 1 << 4;
    /// Timestamp.
    pub const TIMESTAMP: u32 = 1 << 5;
}

/// One decoded scan in PNS units and the body frame; NaN where the device
/// has no such channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scan {
    /// Specific force, m/s², FRD.
    pub acc_mps2: [f64; 3],
    /// Angular rate, rad/s, FRD.
    pub gyro_radps: [f64; 3],
    /// Magnetic field, µT, FRD.
    pub mag_ut: [f64; 3],
    /// Pressure, Pa.
    pub pressure_pa: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
    /// The device's timestamp, ns.
    pub timestamp_ns: i64,
    /// `present` bits: which quantities the scan carries.
    pub present: u32,
    /// A vector channel's raw value sits at the limit of its bits.
    pub saturated: bool,
}

impl Default for Scan {
    fn default() -> Self {
        let nan = f64::NAN;
        Self {
            acc_mps2: [nan; 3],
            gyro_radps: [nan; 3],
            mag_ut: [nan; 3],
            pressure_pa: nan,
            temperature_c: nan,
            timestamp_ns: 0,
            present: 0,
            saturated: false,
        }
    }
}

/// A scan shorter than the layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShortScan {
    /// Bytes there were.
    pub got: usize,
    /// Bytes a scan has.
    pub expected: usize,
}

impl fmt::Display for ShortScan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "truncated scan: {} of {} bytes", self.got, self.expected)
    }
}

impl std::error::Error for ShortScan {}

/// Decodes the scans of one device.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoder {
    layout: ScanLayout,
    axes: DeviceAxes,
    present: u32,
}

impl Decoder {
    /// A decoder for `layout` with the device's axis maps.
    pub fn new(layout: ScanLayout, axes: DeviceAxes) -> Self {
        let mut present = 0;
        for (q, bit) in [
            (Quantity::Accel, present::ACCEL),
            (Quantity::AnglVel, present::ANGLVEL),
            (Quantity::Magn, present::MAGN),
            (Quantity::Pressure, present::PRESSURE),
            (Quantity::Temp, present::TEMP),
            (Quantity::Timestamp, present::TIMESTAMP),
        ] {
            if layout.has(q) {
                present |= bit;
            }
        }
        Self {
            layout,
            axes,
            present,
        }
    }

    /// The layout.
    pub fn layout(&self) -> &ScanLayout {
        &self.layout
    }

    /// `present` bits of every scan.
    pub fn present(&self) -> u32 {
        self.present
    }

    /// Decodes one scan (the first `scan_bytes` of `bytes`); no allocation.
    pub fn decode(&self, bytes: &[u8]) -> Result<Scan, ShortScan> {
        let expected = self.layout.scan_bytes;
        if bytes.len() < expected {
            return Err(ShortScan {
                got: bytes.len(),
                expected,
            });
        }
        let nan = f64::NAN;
        let mut device = [[nan; 3]; 3];
        let mut out = Scan {
            present: self.present,
            ..Scan::default()
        };
        for e in &self.layout.elements {
            let t = &e.spec.scan_type;
            let Some(raw) = bytes.get(e.byte_offset..).and_then(|b| t.extract(b)) else {
                continue;
            };
            let q = e.spec.id.quantity;
            if q == Quantity::Timestamp {
                out.timestamp_ns = i64::try_from(raw).unwrap_or(i64::MAX);
                continue;
            }
            let value = (raw as f64 + e.spec.offset) * e.spec.scale * q.to_pns_unit();
            let slot = match q {
                Quantity::Accel => 0,
                Quantity::AnglVel => 1,
                Quantity::Magn => 2,
                Quantity::Pressure => {
                    out.pressure_pa = value;
                    continue;
                }
                Quantity::Temp => {
                    out.temperature_c = value;
                    continue;
                }
                Quantity::Timestamp => continue,
            };
            let (lo, hi) = t.limits();
            out.saturated |= raw <= lo || raw >= hi;
            if let Some(v) = device
                .get_mut(slot)
                .and_then(|d| d.get_mut(e.spec.id.axis.unwrap_or(0)))
            {
                *v = value;
            }
        }
        let [acc, gyro, mag] = device;
        out.acc_mps2 = self.axes.accel.apply(&acc);
        out.gyro_radps = self.axes.anglvel.apply(&gyro);
        out.mag_ut = self.axes.magn.apply(&mag);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;
    use approx::assert_relative_eq;

    fn spec(stem: &str, index: u32, ty: &str, scale: f64, offset: f64) -> ChannelSpec {
        ChannelSpec {
            id: ChannelId::from_stem(stem).unwrap(),
            index,
            scan_type: ScanType::parse(ty).unwrap(),
            scale,
            offset,
        }
    }

    #[test]
    fn iio_scan_types_parse_as_the_kernel_prints_them() {
        let t = ScanType::parse("le:s12/16>>4\n").unwrap();
        assert_eq!(
            t,
            ScanType {
                endian: Endian::Little,
                signed: true,
                bits: 12,
                storage_bits: 16,
                shift: 4,
                repeat: 1
            }
        );
        let t = ScanType::parse("be:u16/16>>0").unwrap();
        assert_eq!(
            (t.endian, t.signed, t.bits, t.shift),
            (Endian::Big, false, 16, 0)
        );
        let t = ScanType::parse("le:s16/16X4>>0").unwrap();
        assert_eq!((t.repeat, t.storage_bytes()), (4, 8));
        assert_eq!(ScanType::parse("le:s64/64>>0").unwrap().storage_bytes(), 8);
    }

    #[test]
    fn iio_bad_scan_types_say_what_is_wrong() {
        for (text, reason) in [
            ("xe:s16/16>>0", "byte order"),
            ("le:q16/16>>0", "sign"),
            ("le:s16/16", ">>"),
            ("le:s16/24>>0", "storage bits must be"),
            ("le:s17/16>>0", "bits must be"),
            ("le:s12/16>>6", "shift + bits"),
            ("le:sx/16>>0", "bits is not"),
            ("", "':'"),
        ] {
            let err = ScanType::parse(text).unwrap_err();
            assert!(err.to_string().contains(reason), "{text:?}: {err}");
        }
    }

    #[test]
    fn iio_extract_shifts_masks_and_sign_extends() {
        let t = ScanType::parse("le:s12/16>>4").unwrap();
        // -5 in 12 bits, shifted left by 4, low nibble garbage.
        let word = (((-5i16 as u16) & 0x0fff) << 4) | 0x000f;
        assert_eq!(t.extract(&word.to_le_bytes()), Some(-5));
        let t = ScanType::parse("be:u12/16>>4").unwrap();
        let word: u16 = (0xabc << 4) | 0x3;
        assert_eq!(t.extract(&word.to_be_bytes()), Some(0xabc));
        let t = ScanType::parse("be:s16/16>>0").unwrap();
        assert_eq!(t.extract(&(-1234i16).to_be_bytes()), Some(-1234));
        let t = ScanType::parse("le:s64/64>>0").unwrap();
        assert_eq!(
            t.extract(&(-7_000_000_000i64).to_le_bytes()),
            Some(-7_000_000_000)
        );
        let t = ScanType::parse("le:u32/32>>0").unwrap();
        assert_eq!(
            t.extract(&u32::MAX.to_le_bytes()),
            Some(i128::from(u32::MAX))
        );
        assert_eq!(t.extract(&[1, 2]), None);
        assert_eq!(
            ScanType::parse("le:s12/16>>4").unwrap().limits(),
            (-2048, 2047)
        );
    }

    #[test]
    fn iio_layout_aligns_each_element_to_its_size_like_the_kernel() {
        // u8 at 0, s16 at 2, s32 at 4, timestamp s64 at 8: 16 bytes.
        let layout = ScanLayout::new(vec![
            spec("in_timestamp", 9, "le:s64/64>>0", 1.0, 0.0),
            spec("in_accel_x", 0, "le:u8/8>>0", 1.0, 0.0),
            spec("in_accel_y", 1, "le:s16/16>>0", 1.0, 0.0),
            spec("in_accel_z", 2, "le:s32/32>>0", 1.0, 0.0),
        ])
        .unwrap();
        let offsets: Vec<usize> = layout.elements().iter().map(|e| e.byte_offset).collect();
        assert_eq!(offsets, vec![0, 2, 4, 8]);
        assert_eq!(layout.scan_bytes(), 16);
        // Three 16-bit channels and a timestamp: 6 bytes, padded to 8, + 8.
        let layout = ScanLayout::new(vec![
            spec("in_anglvel_x", 0, "le:s16/16>>0", 1.0, 0.0),
            spec("in_anglvel_y", 1, "le:s16/16>>0", 1.0, 0.0),
            spec("in_anglvel_z", 2, "le:s16/16>>0", 1.0, 0.0),
            spec("in_timestamp", 3, "le:s64/64>>0", 1.0, 0.0),
        ])
        .unwrap();
        assert_eq!(layout.elements()[3].byte_offset, 8);
        assert_eq!(layout.scan_bytes(), 16);
        // Without the timestamp the scan is padded to the largest element only.
        let layout = ScanLayout::new(vec![
            spec("in_pressure", 0, "le:u32/32>>0", 1.0, 0.0),
            spec("in_temp", 1, "le:s16/16>>0", 1.0, 0.0),
        ])
        .unwrap();
        assert_eq!(layout.scan_bytes(), 8);
        assert_eq!(
            ScanLayout::new(vec![
                spec("in_temp", 1, "le:s16/16>>0", 1.0, 0.0),
                spec("in_pressure", 1, "le:u32/32>>0", 1.0, 0.0),
            ]),
            Err(LayoutError::DuplicateIndex(1))
        );
        assert_eq!(ScanLayout::new(vec![]), Err(LayoutError::Empty));
    }

    #[test]
    fn iio_channel_stems_are_recognised() {
        let id = ChannelId::from_stem("in_anglvel_z").unwrap();
        assert_eq!((id.quantity, id.axis), (Quantity::AnglVel, Some(2)));
        assert_eq!(id.stem(), "in_anglvel_z");
        assert_eq!(
            ChannelId::from_stem("in_pressure0").unwrap().quantity,
            Quantity::Pressure
        );
        assert_eq!(ChannelId::from_stem("in_timestamp").unwrap().axis, None);
        for other in [
            "in_voltage0",
            "in_accel_w",
            "in_accel",
            "in_temp_x",
            "out_x",
            "in_rot_quaternion",
        ] {
            assert_eq!(ChannelId::from_stem(other), None, "{other}");
        }
    }

    #[test]
    fn iio_axis_maps_put_device_axes_into_frd() {
        // A device mounted with x forward, y left, z up.
        let map = AxisMap::parse(&["x", "-y", "-z"]).unwrap();
        assert_eq!(map.apply(&[1.0, 2.0, 9.81]), [1.0, -2.0, -9.81]);
        let map = AxisMap::parse(&["+y", "x", "-z"]).unwrap();
        assert_eq!(map.apply(&[1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert!(
            AxisMap::parse(&["x", "x", "z"])
                .unwrap_err()
                .contains("once")
        );
        assert!(AxisMap::parse(&["x", "y"]).is_err());
        assert!(
            AxisMap::parse(&["x", "y", "w"])
                .unwrap_err()
                .contains("\"w\"")
        );
    }

    #[test]
    fn iio_decodes_a_scan_into_si_in_the_body_frame() {
        let layout = ScanLayout::new(vec![
            spec("in_accel_x", 0, "le:s16/16>>0", 0.000598, 0.0),
            spec("in_accel_y", 1, "le:s16/16>>0", 0.000598, 0.0),
            spec("in_accel_z", 2, "le:s16/16>>0", 0.000598, 0.0),
            spec("in_magn_x", 3, "be:s12/16>>4", 0.0015, 0.0),
            spec("in_magn_y", 4, "be:s12/16>>4", 0.0015, 0.0),
            spec("in_magn_z", 5, "be:s12/16>>4", 0.0015, 0.0),
            spec("in_temp", 6, "le:u16/16>>0", 125.0, -2000.0),
            spec("in_timestamp", 7, "le:s64/64>>0", 1.0, 0.0),
        ])
        .unwrap();
        assert_eq!(layout.scan_bytes(), 24);
        let axes = DeviceAxes {
            accel: AxisMap::parse(&["x", "-y", "-z"]).unwrap(),
            magn: AxisMap::parse(&["y", "x", "-z"]).unwrap(),
            ..DeviceAxes::default()
        };
        let decoder = Decoder::new(layout, axes);
        let mut scan = Vec::new();
        for raw in [100i16, -200, 16400] {
            scan.extend_from_slice(&raw.to_le_bytes());
        }
        for raw in [200i16, -100, 300] {
            scan.extend_from_slice(&(((raw as u16) & 0x0fff) << 4).to_be_bytes());
        }
        scan.extend_from_slice(&2200u16.to_le_bytes());
        scan.extend_from_slice(&[0, 0]); // padding before the timestamp
        scan.extend_from_slice(&123_456_789i64.to_le_bytes());
        let s = decoder.decode(&scan).unwrap();
        assert_relative_eq!(s.acc_mps2[0], 100.0 * 0.000598);
        assert_relative_eq!(s.acc_mps2[1], 200.0 * 0.000598);
        assert_relative_eq!(s.acc_mps2[2], -16400.0 * 0.000598);
        // Gauss to µT: x_frd = y_dev, y_frd = x_dev, z_frd = -z_dev.
        assert_relative_eq!(s.mag_ut[0], -100.0 * 0.0015 * 100.0, epsilon = 1e-9);
        assert_relative_eq!(s.mag_ut[1], 200.0 * 0.0015 * 100.0, epsilon = 1e-9);
        assert_relative_eq!(s.mag_ut[2], -300.0 * 0.0015 * 100.0, epsilon = 1e-9);
        // (2200 - 2000) * 125 m°C = 25 °C.
        assert_relative_eq!(s.temperature_c, 25.0);
        assert_eq!(s.timestamp_ns, 123_456_789);
        assert!(s.gyro_radps.iter().all(|g| g.is_nan()));
        assert!(s.pressure_pa.is_nan());
        assert_eq!(
            s.present,
            present::ACCEL | present::MAGN | present::TEMP | present::TIMESTAMP
        );
        assert!(!s.saturated);
        assert_eq!(
            decoder.decode(&scan[..20]),
            Err(ShortScan {
                got: 20,
                expected: 24
            })
        );
    }

    #[test]
    fn iio_a_raw_value_at_its_limit_is_saturated() {
        let layout =
            ScanLayout::new(vec![spec("in_anglvel_x", 0, "le:s16/16>>0", 0.001, 0.0)]).unwrap();
        let decoder = Decoder::new(layout, DeviceAxes::default());
        assert!(decoder.decode(&i16::MAX.to_le_bytes()).unwrap().saturated);
        assert!(decoder.decode(&i16::MIN.to_le_bytes()).unwrap().saturated);
        assert!(!decoder.decode(&1000i16.to_le_bytes()).unwrap().saturated);
    }

    #[test]
    fn iio_pressure_in_kpa_becomes_pa() {
        let layout = ScanLayout::new(vec![spec(
            "in_pressure",
            0,
            "le:u32/32>>0",
            0.001 / 256.0,
            0.0,
        )])
        .unwrap();
        let decoder = Decoder::new(layout, DeviceAxes::default());
        // BMP280 style: 1/256 Pa per LSB, scale given in kPa.
        let raw = (96_325.0f64 * 256.0) as u32;
        let s = decoder.decode(&raw.to_le_bytes()).unwrap();
        assert_relative_eq!(s.pressure_pa, 96_325.0, epsilon = 1e-6);
        assert_eq!(s.present, present::PRESSURE);
    }
}
