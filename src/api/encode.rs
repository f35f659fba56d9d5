//! Writing an answer's bytes, the bottom of the HTTP layer: JSON (serde_json, −0.0 as
//! 0.0) and CBOR (minicbor_serde for the whole, [`CborItems`] by hand for the sample
//! items, every double 64 bits, −0.0 as 0.0, a non-finite number noted).

use serde::Serialize;

use minicbor::Encoder;

/// The encodings an answer is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Syntax {
    Json,
    /// RFC 8949, every number a 64-bit float as the JSON one would read.
    Cbor,
}

/// What a [`Syntax`] writer noticed: a number that is not finite (NaN, ±∞).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Written {
    pub non_finite: bool,
}

impl Written {
    #[inline]
    pub fn and(self, other: Written) -> Written {
        Written {
            non_finite: self.non_finite || other.non_finite,
        }
    }
}

/// `value` appended to `out` as compact JSON, −0.0 written as 0.0 (`negotiate.rs`).
/// The values written here are the wire types, which serialize without failing.
pub fn write_json<T: Serialize + ?Sized>(out: &mut Vec<u8>, value: &T) {
    let _ = value.serialize(&mut serde_json::Serializer::with_formatter(
        &mut *out, Compact,
    ));
}

/// `value` appended to `out` as CBOR: maps with text keys, every float 64 bits, −0.0 as
/// 0.0 as in JSON, and whether a number is not finite. minicbor_serde writes the items;
/// the doubles are then found by reading the items' heads as RFC 8949 lays them out
/// (`unsigned_doubles`), whatever calls minicbor made to write them.
pub fn write_cbor<T: Serialize + ?Sized>(out: &mut Vec<u8>, value: &T) -> Written {
    let start = out.len();
    let _ = value.serialize(&mut minicbor_serde::Serializer::new(&mut *out));
    unsigned_doubles(&mut out[start..])
}

/// Every 64-bit float of the CBOR items in `bytes` with its zero made unsigned, and
/// whether one is not finite: one pass over the items' heads (RFC 8949 §3), stepping
/// over arguments and string payloads. Stops at a head that is not CBOR.
fn unsigned_doubles(bytes: &mut [u8]) -> Written {
    let mut written = Written::default();
    let mut i = 0;
    while let Some(&b) = bytes.get(i) {
        if b == F64 {
            let Some(double) = bytes.get_mut(i + 1..i + 9) else {
                break;
            };
            let mut be = [0; 8];
            be.copy_from_slice(double);
            let v = f64::from_be_bytes(be);
            written.non_finite |= !v.is_finite();
            if v == 0.0 {
                double.copy_from_slice(&0.0f64.to_be_bytes());
            }
            i += 9;
            continue;
        }
        let (major, info) = (b >> 5, b & 0x1f);
        let argument_len = match info {
            0..=23 | 31 => 0,
            24..=27 => 1usize << (info - 24),
            _ => break,
        };
        i += 1;
        if (major == 2 || major == 3) && info != 31 {
            let Some(argument) = bytes.get(i..i + argument_len) else {
                break;
            };
            let len = if info < 24 {
                u64::from(info)
            } else {
                argument.iter().fold(0, |n, &b| (n << 8) | u64::from(b))
            };
            i = i.saturating_add(usize::try_from(len).unwrap_or(usize::MAX));
        }
        i = i.saturating_add(argument_len);
    }
    written
}

/// `value` appended to `out` in `syntax`.
pub fn write<T: Serialize + ?Sized>(syntax: Syntax, out: &mut Vec<u8>, value: &T) -> Written {
    match syntax {
        Syntax::Json => {
            write_json(out, value);
            Written::default()
        }
        Syntax::Cbor => write_cbor(out, value),
    }
}

/// A sample item appended to `out` in `syntax`: JSON by serde, CBOR by [`CborItems`]
/// (the same bytes as [`write()`], faster).
pub fn write_item<T: Serialize + WriteCbor>(
    syntax: Syntax,
    out: &mut Vec<u8>,
    value: &T,
) -> Written {
    match syntax {
        Syntax::Json => {
            write_json(out, value);
            Written::default()
        }
        Syntax::Cbor => {
            let mut w = CborItems::new(out);
            value.write_cbor(&mut w);
            w.written()
        }
    }
}

/// −0.0 as 0.0, every other value unchanged (−0.0 + 0.0 is +0.0). The sign of a zero
/// is an accident of the arithmetic (Ġ of a motion `none` is −0.0 inside (0, 1)); JSON
/// does not tell the two apart, and a client comparing responses as text expects `0`.
/// Every representation (JSON here, CSV in the endpoints' `render.rs`) writes its numbers through it.
#[inline]
pub fn unsigned_zero(v: f64) -> f64 {
    v + 0.0
}

/// serde_json's compact output, but for −0.0, written `0.0` ([`unsigned_zero`]).
pub struct Compact;

impl serde_json::ser::Formatter for Compact {
    fn write_f64<W: ?Sized + std::io::Write>(
        &mut self,
        writer: &mut W,
        value: f64,
    ) -> std::io::Result<()> {
        serde_json::ser::CompactFormatter.write_f64(writer, unsigned_zero(value))
    }
}

/// CBOR's header of a 64-bit float (major type 7, additional information 27).
const F64: u8 = 0xfb;

/// CBOR's `null` (the `None` of an `Option`, as minicbor_serde writes it).
const NULL: u8 = 0xf6;

/// A CBOR writer for the sample items: headers by minicbor's encoder, doubles by hand.
pub struct CborItems<'a> {
    out: &'a mut Vec<u8>,
    written: Written,
}

impl<'a> CborItems<'a> {
    #[inline]
    pub fn new(out: &'a mut Vec<u8>) -> Self {
        Self {
            out,
            written: Written::default(),
        }
    }

    #[inline]
    pub fn written(&self) -> Written {
        self.written
    }

    #[inline]
    pub fn map(&mut self, len: u64) {
        let _ = Encoder::new(&mut *self.out).map(len);
    }

    #[inline]
    pub fn array(&mut self, len: u64) {
        let _ = Encoder::new(&mut *self.out).array(len);
    }

    #[inline]
    pub fn key(&mut self, key: &str) {
        let _ = Encoder::new(&mut *self.out).str(key);
    }

    #[inline]
    pub fn f64(&mut self, v: f64) {
        self.written.non_finite |= !v.is_finite();
        self.out.push(F64);
        self.out.extend_from_slice(&(v + 0.0).to_be_bytes());
    }

    /// A fixed-length array of doubles, in one copy (N ≤ 23: a one-byte array header).
    #[inline]
    pub fn floats<const N: usize>(&mut self, values: &[f64; N]) {
        debug_assert!(N <= 23);
        self.out.push(0x80 | N as u8);
        for &v in values {
            self.f64(v);
        }
    }

    #[inline]
    pub fn matrix(&mut self, m: &[[f64; 3]; 3]) {
        self.array(3);
        for row in m {
            self.floats(row);
        }
    }

    #[inline]
    pub fn vector(&mut self, v: &[f64; 3]) {
        self.floats(v);
    }

    /// `t` and, when present, `time_s`: the first fields of every sample item.
    #[inline]
    pub fn times(&mut self, fields: u64, t: f64, time_s: Option<f64>) {
        self.map(fields + u64::from(time_s.is_some()));
        self.key("t");
        self.f64(t);
        if let Some(s) = time_s {
            self.key("time_s");
            self.f64(s);
        }
    }
}

/// A value that [`CborItems`] writes: the same bytes as its `Serialize` in CBOR.
pub trait WriteCbor {
    fn write_cbor(&self, w: &mut CborItems<'_>);
}

impl<T: WriteCbor> WriteCbor for Option<T> {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        match self {
            Some(v) => v.write_cbor(w),
            None => w.out.push(NULL),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cbor_doubles_stay_64_bit_and_negative_zero_is_zero() {
        let mut out = Vec::new();
        let written = write_cbor(&mut out, &[1.0, -0.0, 0.5]);
        assert_eq!(written, Written::default());
        let mut expected = vec![0x83];
        for v in [1.0f64, 0.0, 0.5] {
            expected.push(0xfb);
            expected.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(out, expected);
        let mut out = Vec::new();
        assert!(write_cbor(&mut out, &[f64::NAN]).non_finite);
    }

    #[test]
    fn cbor_doubles_are_found_inside_maps_tags_and_strings_that_look_like_them() {
        #[derive(Serialize)]
        struct Nested {
            name: &'static str,
            values: Vec<(f64, Option<f64>)>,
            flag: bool,
            count: u64,
        }
        // 0xfb inside a text string and an integer, beside real doubles.
        let value = Nested {
            name: "\u{fb}\u{fb}",
            values: vec![(-0.0, None), (f64::INFINITY, Some(-0.0))],
            flag: true,
            count: 0xfb_fb,
        };
        let mut out = Vec::new();
        assert!(write_cbor(&mut out, &value).non_finite);
        let mut plain = Vec::new();
        let _ = Nested {
            values: vec![(0.0, None), (f64::INFINITY, Some(0.0))],
            ..value
        }
        .serialize(&mut minicbor_serde::Serializer::new(&mut plain));
        assert_eq!(out, plain, "only the zeros' signs change");
    }
}
