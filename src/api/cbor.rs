//! The sample items of the planning answers in CBOR, written without serde: nearly all
//! their bytes are doubles, and serde's calls per value cost more than the bytes. The
//! bytes are those `stream::write_cbor` (minicbor_serde) writes for the same value, −0.0
//! as 0.0 and every double 64 bits (tested below and by `tests/http/cbor.rs`).

use minicbor::Encoder;

use super::stream::Written;
use super::types::{CameraWire, Matrix3, PathSampleWire, SampleView, Vector3};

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
    pub fn new(out: &'a mut Vec<u8>) -> Self {
        Self {
            out,
            written: Written::default(),
        }
    }

    pub fn written(&self) -> Written {
        self.written
    }

    fn map(&mut self, len: u64) {
        let _ = Encoder::new(&mut *self.out).map(len);
    }

    fn array(&mut self, len: u64) {
        let _ = Encoder::new(&mut *self.out).array(len);
    }

    fn key(&mut self, key: &str) {
        let _ = Encoder::new(&mut *self.out).str(key);
    }

    fn f64(&mut self, v: f64) {
        self.written.non_finite |= !v.is_finite();
        self.out.push(F64);
        self.out.extend_from_slice(&(v + 0.0).to_be_bytes());
    }

    /// A fixed-length array of doubles, in one copy (N ≤ 23: a one-byte array header).
    fn floats<const N: usize>(&mut self, values: &[f64; N]) {
        debug_assert!(N <= 23);
        self.out.push(0x80 | N as u8);
        for &v in values {
            self.f64(v);
        }
    }

    fn matrix(&mut self, m: &Matrix3) {
        self.array(3);
        for row in &m.0 {
            self.floats(row);
        }
    }

    fn vector(&mut self, v: &Vector3) {
        self.floats(&v.0);
    }

    /// `t` and, when present, `time_s`: the first fields of every sample item.
    fn times(&mut self, fields: u64, t: f64, time_s: Option<f64>) {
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

impl WriteCbor for PathSampleWire {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        w.times(4, self.t, self.time_s);
        w.key("q");
        w.f64(self.q);
        w.key("g");
        w.matrix(&self.g);
        w.key("g_dot");
        w.matrix(&self.g_dot);
    }
}

impl WriteCbor for CameraWire {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        w.times(4, self.t, self.time_s);
        w.key("rotation");
        w.vector(&self.rotation);
        w.key("translation");
        w.vector(&self.translation);
        w.key("centre");
        w.vector(&self.centre);
    }
}

impl WriteCbor for SampleView<'_> {
    fn write_cbor(&self, w: &mut CborItems<'_>) {
        w.times(4, self.t, self.time_s);
        for (key, points) in [("points", self.points), ("velocities", self.velocities)] {
            w.key(key);
            w.array(points.len() as u64);
            for p in points {
                w.floats(p);
            }
        }
        w.key("depth_ratios");
        w.array(self.depth_ratios.len() as u64);
        for &d in self.depth_ratios {
            w.f64(d);
        }
    }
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
    use crate::api::stream::write_cbor;
    use serde::Serialize;

    fn same_bytes<T: WriteCbor + Serialize>(value: &T) {
        let (mut by_hand, mut by_serde) = (Vec::new(), Vec::new());
        let mut w = CborItems::new(&mut by_hand);
        value.write_cbor(&mut w);
        let hand = w.written();
        assert_eq!(hand, write_cbor(&mut by_serde, value));
        assert_eq!(by_hand, by_serde);
    }

    fn m(seed: f64) -> Matrix3 {
        Matrix3([
            [seed, -0.0, 1e-300],
            [f64::MAX, -seed, 0.1],
            [3.0, 4.0, 5.5],
        ])
    }

    #[test]
    fn the_items_are_written_as_minicbor_serde_writes_them() {
        for time_s in [None, Some(2.5)] {
            same_bytes(&PathSampleWire {
                t: 0.25,
                time_s,
                q: 0.15625,
                g: m(1.0),
                g_dot: m(-7.0),
            });
            same_bytes(&Some(CameraWire {
                t: 1.0,
                time_s,
                rotation: Vector3([0.1, -0.0, 3.0]),
                translation: Vector3([1.0, 2.0, -3.0]),
                centre: Vector3([0.0, 0.0, 1e10]),
            }));
            same_bytes(&None::<CameraWire>);
            for n in [0, 1, 30] {
                let points: Vec<[f64; 2]> = (0..n).map(|i| [i as f64 / 3.0, -0.0]).collect();
                let depths: Vec<f64> = (0..n).map(|i| 1.0 + i as f64 / 7.0).collect();
                same_bytes(&SampleView {
                    t: 0.5,
                    time_s,
                    points: &points,
                    velocities: &points,
                    depth_ratios: &depths,
                });
            }
        }
    }

    #[test]
    fn a_non_finite_double_is_noted() {
        let mut out = Vec::new();
        let mut w = CborItems::new(&mut out);
        Some(CameraWire {
            t: 0.0,
            time_s: None,
            rotation: Vector3([f64::NAN, 0.0, 0.0]),
            translation: Vector3([0.0; 3]),
            centre: Vector3([0.0; 3]),
        })
        .write_cbor(&mut w);
        assert!(w.written().non_finite);
    }
}
