//! ULog encoder, PX4's flight-log format (docs.px4.io `dev_log/ulog_file_format`, version 1):
//! file header, flag bits, format definitions, info and parameter messages, then subscriptions,
//! data, logged strings, parameter changes and sync markers, all little-endian.
//!
//! Pure: [`UlogEncoder`] appends bytes to its own buffer and the caller moves them to a file
//! ([`UlogEncoder::write_to`]); it owns no file or clock (timestamps are arguments). It checks
//! what a reader relies on (definitions before data, every data payload exactly its format's
//! size, names a parser accepts), so a bad call is an error here rather than a file that
//! pyulog, PlotJuggler or Flight Review refuse.

use std::fmt;
use std::io::{self, Write};

use crate::types::ParamValue;

/// The first 7 bytes of every ULog file.
pub const MAGIC: [u8; 7] = [0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35];
/// File format version written after the magic (1: adds flag bits and info-multiple).
pub const VERSION: u8 = 1;
/// Payload of a synchronisation message: a reader that lost its place finds the next message here.
pub const SYNC_MAGIC: [u8; 8] = [0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12];
/// Largest payload a message can carry (its size field is a u16).
pub const MAX_PAYLOAD: usize = u16::MAX as usize;

/// Message types (the byte after the size).
#[allow(
    missing_docs,
    reason = "the ULog specification's message type letters under its names"
)]
pub mod msg_type {
    pub const FLAG_BITS: u8 = b'B';
    pub const FORMAT: u8 = b'F';
    pub const INFO: u8 = b'I';
    pub const PARAMETER: u8 = b'P';
    pub const ADD_LOGGED: u8 = b'A';
    pub const DATA: u8 = b'D';
    pub const LOGGING: u8 = b'L';
    pub const SYNC: u8 = b'S';
}

/// A field's base type, named as in the format strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    /// `uint8_t`.
    U8,
    /// `int8_t`.
    I8,
    /// `uint16_t`.
    U16,
    /// `int16_t`.
    I16,
    /// `uint32_t`.
    U32,
    /// `int32_t`.
    I32,
    /// `uint64_t`.
    U64,
    /// `int64_t`.
    I64,
    /// `float`.
    F32,
    /// `double`.
    F64,
    /// `bool` (one byte).
    Bool,
    /// `char` (one byte).
    Char,
}

impl FieldType {
    /// The type's name in a format string (`"uint8_t"`, `"float"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            FieldType::U8 => "uint8_t",
            FieldType::I8 => "int8_t",
            FieldType::U16 => "uint16_t",
            FieldType::I16 => "int16_t",
            FieldType::U32 => "uint32_t",
            FieldType::I32 => "int32_t",
            FieldType::U64 => "uint64_t",
            FieldType::I64 => "int64_t",
            FieldType::F32 => "float",
            FieldType::F64 => "double",
            FieldType::Bool => "bool",
            FieldType::Char => "char",
        }
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            FieldType::U8 | FieldType::I8 | FieldType::Bool | FieldType::Char => 1,
            FieldType::U16 | FieldType::I16 => 2,
            FieldType::U32 | FieldType::I32 | FieldType::F32 => 4,
            FieldType::U64 | FieldType::I64 | FieldType::F64 => 8,
        }
    }
}

/// One field of a format: a scalar (`array: None`) or a fixed-size array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Base type.
    pub ty: FieldType,
    /// Array length, `None` for a scalar.
    pub array: Option<usize>,
    /// Field name (ASCII letters, digits, `_`).
    pub name: &'static str,
}

impl Field {
    /// A scalar field.
    pub const fn scalar(ty: FieldType, name: &'static str) -> Field {
        Field {
            ty,
            array: None,
            name,
        }
    }

    /// A fixed-size array field of `n` elements.
    pub const fn array(ty: FieldType, n: usize, name: &'static str) -> Field {
        Field {
            ty,
            array: Some(n),
            name,
        }
    }

    /// Size in bytes of the field in a data payload.
    pub fn size(&self) -> usize {
        self.ty.size() * self.array.unwrap_or(1)
    }
}

/// A message format (one uORB-like topic). Fields are packed in order, without padding: the
/// format string is the layout, so a reader needs no alignment rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Format {
    /// Topic name.
    pub name: &'static str,
    /// Fields in payload order; the first must be `uint64_t timestamp`.
    pub fields: &'static [Field],
}

impl Format {
    /// Bytes of one data payload.
    pub fn size(&self) -> usize {
        self.fields.iter().map(Field::size).sum()
    }

    /// The definition text, `name:type field;type[n] field;...`.
    pub fn text(&self) -> String {
        let mut s = format!("{}:", self.name);
        for f in self.fields {
            match f.array {
                Some(n) => s.push_str(&format!("{}[{n}] {};", f.ty.name(), f.name)),
                None => s.push_str(&format!("{} {};", f.ty.name(), f.name)),
            }
        }
        s
    }
}

/// Index of a defined format, from [`UlogEncoder::define`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FormatId(usize);

/// msg_id of a subscription, from [`UlogEncoder::subscribe`]; data messages carry it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgId(pub u16);

/// The value of an info message (`I`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InfoValue<'a> {
    /// A `char[n]` value.
    Str(&'a str),
    /// A `uint32_t` value.
    U32(u32),
    /// An `int32_t` value.
    I32(i32),
    /// A `uint64_t` value.
    U64(u64),
}

/// A call the encoder refused (nothing was written).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UlogError {
    /// A topic, field, info or parameter name a reader would not parse (empty, or characters
    /// other than ASCII letters, digits and `_`; info keys may not contain spaces either).
    BadName(String),
    /// A format's first field must be `uint64_t timestamp` (readers index data by it).
    NoTimestamp(&'static str),
    /// The same topic name defined twice.
    DuplicateFormat(&'static str),
    /// A format definition after the first subscription (definitions end where data starts).
    DefinitionAfterData(&'static str),
    /// A msg_id or format id this encoder never issued.
    Unknown(u16),
    /// A data payload whose length is not its format's size.
    SizeMismatch {
        /// Topic of the payload.
        topic: &'static str,
        /// The format's size (bytes).
        expected: usize,
        /// The payload's length (bytes).
        got: usize,
    },
    /// A message longer than [`MAX_PAYLOAD`].
    TooLong {
        /// What was too long (message kind or name).
        what: &'static str,
        /// Its length in bytes.
        len: usize,
    },
    /// More than 65535 subscriptions.
    TooManySubscriptions,
}

impl fmt::Display for UlogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UlogError::BadName(n) => write!(f, "ulog: name {n:?} is not [A-Za-z0-9_]+"),
            UlogError::NoTimestamp(t) => write!(
                f,
                "ulog: format {t}: first field must be uint64_t timestamp"
            ),
            UlogError::DuplicateFormat(t) => write!(f, "ulog: format {t} defined twice"),
            UlogError::DefinitionAfterData(t) => {
                write!(f, "ulog: format {t} defined after the data section began")
            }
            UlogError::Unknown(id) => write!(f, "ulog: unknown id {id}"),
            UlogError::SizeMismatch {
                topic,
                expected,
                got,
            } => {
                write!(
                    f,
                    "ulog: {topic}: payload of {got} bytes, format says {expected}"
                )
            }
            UlogError::TooLong { what, len } => {
                write!(f, "ulog: {what} of {len} bytes exceeds {MAX_PAYLOAD}")
            }
            UlogError::TooManySubscriptions => write!(f, "ulog: more than 65535 subscriptions"),
        }
    }
}

impl std::error::Error for UlogError {}

fn check_name(n: &str) -> Result<(), UlogError> {
    if n.is_empty() || !n.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
        return Err(UlogError::BadName(n.to_string()));
    }
    Ok(())
}

/// Builds one data payload field by field (little-endian, packed), e.g.
/// `Record::new().u64(t).f32(x)`; pass [`Record::bytes`] to [`UlogEncoder::data`].
#[derive(Debug, Clone, Default)]
pub struct Record {
    bytes: Vec<u8>,
}

impl Record {
    /// An empty record.
    pub fn new() -> Record {
        Record {
            bytes: Vec::with_capacity(128),
        }
    }

    /// Empties the record, keeping its allocation.
    pub fn clear(&mut self) -> &mut Record {
        self.bytes.clear();
        self
    }

    /// The payload written so far.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Appends a `uint8_t` field.
    pub fn u8(&mut self, v: u8) -> &mut Record {
        self.bytes.push(v);
        self
    }

    /// Appends an `int8_t` field.
    pub fn i8(&mut self, v: i8) -> &mut Record {
        self.bytes.push(v as u8);
        self
    }

    /// Appends a `bool` field.
    pub fn bool(&mut self, v: bool) -> &mut Record {
        self.bytes.push(u8::from(v));
        self
    }

    /// Appends a `uint16_t` field.
    pub fn u16(&mut self, v: u16) -> &mut Record {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// Appends a `uint32_t` field.
    pub fn u32(&mut self, v: u32) -> &mut Record {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// Appends an `int32_t` field.
    pub fn i32(&mut self, v: i32) -> &mut Record {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// Appends a `uint64_t` field.
    pub fn u64(&mut self, v: u64) -> &mut Record {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `float` field from an f64 (rounded to nearest, as MAVLink's float fields are).
    pub fn f32(&mut self, v: f64) -> &mut Record {
        self.bytes.extend_from_slice(&(v as f32).to_le_bytes());
        self
    }

    /// A `float[n]` field.
    pub fn f32s(&mut self, v: &[f64]) -> &mut Record {
        for x in v {
            self.f32(*x);
        }
        self
    }

    /// Appends a `double` field.
    pub fn f64(&mut self, v: f64) -> &mut Record {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `bool[n]` field.
    pub fn bools(&mut self, v: &[bool]) -> &mut Record {
        for b in v {
            self.bool(*b);
        }
        self
    }
}

/// Appends ULog messages to a buffer. Construction writes the file header and flag bits; then
/// formats, info and parameters (the definitions section), then subscriptions and data.
#[derive(Debug, Clone)]
pub struct UlogEncoder {
    buf: Vec<u8>,
    formats: Vec<Format>,
    /// Format index of each msg_id.
    subscriptions: Vec<usize>,
    data_started: bool,
}

impl UlogEncoder {
    /// A new log whose header timestamp is `start_us` (µs; PX4 writes its boot clock here).
    pub fn new(start_us: u64) -> UlogEncoder {
        let mut e = UlogEncoder {
            buf: Vec::with_capacity(64 * 1024),
            formats: Vec::new(),
            subscriptions: Vec::new(),
            data_started: false,
        };
        e.buf.extend_from_slice(&MAGIC);
        e.buf.push(VERSION);
        e.buf.extend_from_slice(&start_us.to_le_bytes());
        // Flag bits: no compatible or incompatible feature, no appended data (all zero), so any
        // version-1 reader accepts the file.
        e.message(msg_type::FLAG_BITS, &[0u8; 40]);
        e
    }

    fn message(&mut self, ty: u8, payload: &[u8]) {
        debug_assert!(payload.len() <= MAX_PAYLOAD);
        self.buf
            .extend_from_slice(&(payload.len() as u16).to_le_bytes());
        self.buf.push(ty);
        self.buf.extend_from_slice(payload);
    }

    /// Defines a topic's format (definitions section only).
    ///
    /// # Errors
    /// [`UlogError::BadName`], [`UlogError::NoTimestamp`], [`UlogError::DuplicateFormat`],
    /// [`UlogError::DefinitionAfterData`], [`UlogError::TooLong`].
    pub fn define(&mut self, f: &Format) -> Result<FormatId, UlogError> {
        if self.data_started {
            return Err(UlogError::DefinitionAfterData(f.name));
        }
        check_name(f.name)?;
        for fl in f.fields {
            check_name(fl.name)?;
        }
        match f.fields.first() {
            Some(Field {
                ty: FieldType::U64,
                array: None,
                name: "timestamp",
            }) => {}
            _ => return Err(UlogError::NoTimestamp(f.name)),
        }
        if self.formats.iter().any(|g| g.name == f.name) {
            return Err(UlogError::DuplicateFormat(f.name));
        }
        let text = f.text();
        if text.len() > MAX_PAYLOAD {
            return Err(UlogError::TooLong {
                what: "format",
                len: text.len(),
            });
        }
        self.message(msg_type::FORMAT, text.as_bytes());
        self.formats.push(*f);
        Ok(FormatId(self.formats.len() - 1))
    }

    /// Info message `I`, e.g. `sys_name`: key `char[len] name` for strings, `uint32_t name`, ...
    /// Allowed in either section (PX4 adds some during the flight).
    ///
    /// # Errors
    /// [`UlogError::BadName`], [`UlogError::TooLong`].
    pub fn info(&mut self, name: &str, v: InfoValue<'_>) -> Result<(), UlogError> {
        check_name(name)?;
        let mut value = Vec::new();
        let key = match v {
            InfoValue::Str(s) => {
                value.extend_from_slice(s.as_bytes());
                format!("char[{}] {name}", s.len())
            }
            InfoValue::U32(x) => {
                value.extend_from_slice(&x.to_le_bytes());
                format!("uint32_t {name}")
            }
            InfoValue::I32(x) => {
                value.extend_from_slice(&x.to_le_bytes());
                format!("int32_t {name}")
            }
            InfoValue::U64(x) => {
                value.extend_from_slice(&x.to_le_bytes());
                format!("uint64_t {name}")
            }
        };
        self.key_value(msg_type::INFO, "info", &key, &value)
    }

    fn key_value(
        &mut self,
        ty: u8,
        what: &'static str,
        key: &str,
        value: &[u8],
    ) -> Result<(), UlogError> {
        let len = 1 + key.len() + value.len();
        if key.len() > usize::from(u8::MAX) || len > MAX_PAYLOAD {
            return Err(UlogError::TooLong { what, len });
        }
        let mut p = Vec::with_capacity(len);
        p.push(key.len() as u8);
        p.extend_from_slice(key.as_bytes());
        p.extend_from_slice(value);
        self.message(ty, &p);
        Ok(())
    }

    /// Parameter `P` (`float NAME` or `int32_t NAME`): in the definitions section the initial
    /// value, in the data section a change (pyulog's `changed_parameters`).
    ///
    /// # Errors
    /// [`UlogError::BadName`], [`UlogError::TooLong`].
    pub fn param(&mut self, name: &str, v: ParamValue) -> Result<(), UlogError> {
        check_name(name)?;
        let (key, value) = match v {
            ParamValue::Real32(x) => (format!("float {name}"), x.to_le_bytes()),
            ParamValue::Int32(x) => (format!("int32_t {name}"), x.to_le_bytes()),
        };
        self.key_value(msg_type::PARAMETER, "parameter", &key, &value)
    }

    /// Subscribes to a defined format (`A`): starts the data section, returns the msg_id its
    /// data messages carry. `multi_id` tells instances of the same topic apart (0 for the first).
    ///
    /// # Errors
    /// [`UlogError::Unknown`], [`UlogError::TooManySubscriptions`].
    pub fn subscribe(&mut self, f: FormatId, multi_id: u8) -> Result<MsgId, UlogError> {
        let Some(fmt) = self.formats.get(f.0) else {
            return Err(UlogError::Unknown(f.0.min(usize::from(u16::MAX)) as u16));
        };
        let id =
            u16::try_from(self.subscriptions.len()).map_err(|_| UlogError::TooManySubscriptions)?;
        let name = fmt.name;
        let mut p = Vec::with_capacity(3 + name.len());
        p.push(multi_id);
        p.extend_from_slice(&id.to_le_bytes());
        p.extend_from_slice(name.as_bytes());
        self.message(msg_type::ADD_LOGGED, &p);
        self.subscriptions.push(f.0);
        self.data_started = true;
        Ok(MsgId(id))
    }

    /// One sample `D` of a subscribed topic; `payload` is the packed fields, timestamp first.
    ///
    /// # Errors
    /// [`UlogError::Unknown`], [`UlogError::SizeMismatch`].
    pub fn data(&mut self, id: MsgId, payload: &[u8]) -> Result<(), UlogError> {
        let fmt = self
            .subscriptions
            .get(usize::from(id.0))
            .map(|&i| self.formats[i])
            .ok_or(UlogError::Unknown(id.0))?;
        if payload.len() != fmt.size() {
            return Err(UlogError::SizeMismatch {
                topic: fmt.name,
                expected: fmt.size(),
                got: payload.len(),
            });
        }
        let len = 2 + payload.len();
        if len > MAX_PAYLOAD {
            return Err(UlogError::TooLong { what: "data", len });
        }
        self.buf.extend_from_slice(&(len as u16).to_le_bytes());
        self.buf.push(msg_type::DATA);
        self.buf.extend_from_slice(&id.0.to_le_bytes());
        self.buf.extend_from_slice(payload);
        Ok(())
    }

    /// A logged string `L` at `timestamp_us`. `severity` is MAV_SEVERITY (0 emergency .. 7
    /// debug), which is the syslog scale ULog uses, written as its ASCII digit ('0'..'7') as
    /// PX4 does; values above 7 count as debug. A text too long for one message is cut at a
    /// character boundary.
    pub fn log(&mut self, severity: u8, timestamp_us: u64, text: &str) {
        let max = MAX_PAYLOAD - 9;
        let mut end = text.len().min(max);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut p = Vec::with_capacity(9 + end);
        p.push(b'0' + severity.min(7));
        p.extend_from_slice(&timestamp_us.to_le_bytes());
        p.extend_from_slice(&text.as_bytes()[..end]);
        self.message(msg_type::LOGGING, &p);
    }

    /// A synchronisation marker `S` (PX4 writes one about every second).
    pub fn sync(&mut self) {
        self.message(msg_type::SYNC, &SYNC_MAGIC);
    }

    /// The format of a subscription.
    pub fn format_of(&self, id: MsgId) -> Option<&Format> {
        self.subscriptions
            .get(usize::from(id.0))
            .map(|&i| &self.formats[i])
    }

    /// Bytes encoded and not yet taken.
    pub fn pending(&self) -> &[u8] {
        &self.buf
    }

    /// Writes the pending bytes to `w` and forgets them.
    ///
    /// # Errors
    /// The I/O error of writing (the bytes stay pending).
    pub fn write_to(&mut self, w: &mut impl Write) -> io::Result<()> {
        w.write_all(&self.buf)?;
        self.buf.clear();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const POS: Format = Format {
        name: "pos",
        fields: &[
            Field::scalar(FieldType::U64, "timestamp"),
            Field::array(FieldType::F32, 2, "xy"),
            Field::scalar(FieldType::Bool, "valid"),
        ],
    };

    /// Walks a buffer message by message: (type, payload). Fails if a size field overruns.
    fn messages(b: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < b.len() {
            let n = usize::from(u16::from_le_bytes([b[i], b[i + 1]]));
            let ty = b[i + 2];
            assert!(i + 3 + n <= b.len(), "message at {i} overruns");
            out.push((ty, b[i + 3..i + 3 + n].to_vec()));
            i += 3 + n;
        }
        out
    }

    #[test]
    fn header_and_flag_bits() {
        let e = UlogEncoder::new(0x0807_0605_0403_0201);
        let b = e.pending();
        assert_eq!(&b[..8], b"ULog\x01\x12\x35\x01");
        assert_eq!(&b[8..16], &[1, 2, 3, 4, 5, 6, 7, 8]);
        // 40-byte payload: compat[8], incompat[8], appended_offsets[3] u64, all zero.
        assert_eq!(&b[16..19], &[40, 0, b'B']);
        assert_eq!(&b[19..], &[0u8; 40]);
    }

    #[test]
    fn format_text_and_size() {
        assert_eq!(POS.text(), "pos:uint64_t timestamp;float[2] xy;bool valid;");
        assert_eq!(POS.size(), 8 + 8 + 1);
        let mut e = UlogEncoder::new(0);
        e.define(&POS).unwrap();
        let m = messages(&e.pending()[16..]);
        assert_eq!(m[1], (b'F', POS.text().into_bytes()));
    }

    #[test]
    fn info_and_param_keys() {
        let mut e = UlogEncoder::new(0);
        e.info("sys_name", InfoValue::Str("tiltswarm")).unwrap();
        e.info("ver_sw_release", InfoValue::U32(0x0001_00FF))
            .unwrap();
        e.param("MC_K", ParamValue::Real32(1.5)).unwrap();
        e.param("MAV_SYS_ID", ParamValue::Int32(-3)).unwrap();
        let m = messages(&e.pending()[16..]);
        let mut want = vec![16u8];
        want.extend_from_slice(b"char[9] sys_name");
        want.extend_from_slice(b"tiltswarm");
        assert_eq!(m[1], (b'I', want));
        let mut want = vec![23u8];
        want.extend_from_slice(b"uint32_t ver_sw_release");
        want.extend_from_slice(&[0xFF, 0, 1, 0]);
        assert_eq!(m[2], (b'I', want));
        let mut want = vec![10u8];
        want.extend_from_slice(b"float MC_K");
        want.extend_from_slice(&1.5f32.to_le_bytes());
        assert_eq!(m[3], (b'P', want));
        let mut want = vec![18u8];
        want.extend_from_slice(b"int32_t MAV_SYS_ID");
        want.extend_from_slice(&(-3i32).to_le_bytes());
        assert_eq!(m[4], (b'P', want));
    }

    #[test]
    fn subscription_data_log_sync() {
        let mut e = UlogEncoder::new(0);
        let f = e.define(&POS).unwrap();
        let id = e.subscribe(f, 0).unwrap();
        assert_eq!(id, MsgId(0));
        let mut r = Record::new();
        r.u64(1_000_000).f32s(&[1.0, -2.5]).bool(true);
        e.data(id, r.bytes()).unwrap();
        e.log(4, 77, "Failsafe: offboard lost");
        e.sync();
        let m = messages(&e.pending()[16..]);
        assert_eq!(m[2], (b'A', vec![0, 0, 0, b'p', b'o', b's']));
        let mut want = vec![0u8, 0];
        want.extend_from_slice(&1_000_000u64.to_le_bytes());
        want.extend_from_slice(&1.0f32.to_le_bytes());
        want.extend_from_slice(&(-2.5f32).to_le_bytes());
        want.push(1);
        assert_eq!(m[3], (b'D', want));
        let mut want = vec![b'4'];
        want.extend_from_slice(&77u64.to_le_bytes());
        want.extend_from_slice(b"Failsafe: offboard lost");
        assert_eq!(m[4], (b'L', want));
        assert_eq!(m[5], (b'S', SYNC_MAGIC.to_vec()));
        let mut out = Vec::new();
        e.write_to(&mut out).unwrap();
        assert!(e.pending().is_empty());
        assert_eq!(
            out.len(),
            16 + 43 + (3 + POS.text().len()) + 9 + (3 + 2 + 17) + (3 + 9 + 23) + 11
        );
    }

    #[test]
    fn refusals() {
        let mut e = UlogEncoder::new(0);
        const NO_TS: Format = Format {
            name: "x",
            fields: &[Field::scalar(FieldType::F32, "timestamp")],
        };
        assert_eq!(e.define(&NO_TS), Err(UlogError::NoTimestamp("x")));
        const BAD: Format = Format {
            name: "a b",
            fields: &[Field::scalar(FieldType::U64, "timestamp")],
        };
        assert_eq!(e.define(&BAD), Err(UlogError::BadName("a b".into())));
        assert_eq!(
            e.info("with space", InfoValue::U32(1)),
            Err(UlogError::BadName("with space".into()))
        );
        let f = e.define(&POS).unwrap();
        assert_eq!(e.define(&POS), Err(UlogError::DuplicateFormat("pos")));
        let id = e.subscribe(f, 0).unwrap();
        assert_eq!(
            e.data(id, &[0u8; 16]),
            Err(UlogError::SizeMismatch {
                topic: "pos",
                expected: 17,
                got: 16
            })
        );
        assert_eq!(e.data(MsgId(5), &[0u8; 17]), Err(UlogError::Unknown(5)));
        const LATE: Format = Format {
            name: "late",
            fields: &[Field::scalar(FieldType::U64, "timestamp")],
        };
        assert_eq!(e.define(&LATE), Err(UlogError::DefinitionAfterData("late")));
        // Refused calls wrote nothing: the buffer still walks cleanly and ends with the 'A'.
        assert_eq!(messages(&e.pending()[16..]).last().map(|m| m.0), Some(b'A'));
    }

    #[test]
    fn long_log_string_cut_at_char_boundary() {
        let mut e = UlogEncoder::new(0);
        let text = "é".repeat(40_000); // 80,000 bytes
        e.log(9, 0, &text);
        let m = messages(&e.pending()[16..]);
        let (ty, p) = &m[1];
        assert_eq!(*ty, b'L');
        assert_eq!(p[0], b'7');
        assert!(p.len() <= MAX_PAYLOAD);
        assert!(std::str::from_utf8(&p[9..]).is_ok());
    }
}
