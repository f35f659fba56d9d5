//! Answers written piece by piece, as the socket takes them, in JSON or CBOR: the memory
//! an answer holds is one piece, whether its client reads fast, slowly or not at all.
//!
//! An answer's arrays of samples are its size; everything else is small. So the answer is
//! serialized once by serde with those arrays empty (the *template*), and the samples are
//! written into the holes one by one when hyper asks for the next piece. The bytes are
//! those serde writes for the whole answer (`tests`, and `tests/http/streaming.rs`).

use std::convert::Infallible;

use axum::body::Body;
use bytes::Bytes;

use super::encode::{Syntax, Written};

/// Bytes written per piece: enough that a piece costs far more to format than to hand
/// over, small enough that thousands of stalled clients hold little.
pub const PIECE: usize = 64 * 1024;

/// Where a hole is: the template's bytes `start..end` (`[]` in JSON, `0x80` in CBOR),
/// to be filled with the items of `keys[key]`.
#[derive(Debug, Clone, Copy)]
struct Hole {
    start: usize,
    end: usize,
    key: usize,
}

/// The holes of a JSON template: each `"key":[]`, searched in order. A JSON text can
/// hold `"key":[]` outside a key only inside a string, where its quotes are escaped.
fn json_holes(template: &[u8], keys: &[&str]) -> Vec<Hole> {
    let mut holes = Vec::with_capacity(keys.len());
    let mut from = 0;
    for (key, name) in keys.iter().enumerate() {
        let needle = format!("\"{name}\":[]");
        if let Some(at) = find(&template[from..], needle.as_bytes()) {
            let end = from + at + needle.len();
            holes.push(Hole {
                start: end - 2,
                end,
                key,
            });
            from = end;
        }
    }
    holes
}

/// The holes of a CBOR template: the empty arrays (0x80) of its top-level map's `keys`,
/// found by decoding the map.
fn cbor_holes(template: &[u8], keys: &[&str]) -> Vec<Hole> {
    let mut decoder = minicbor::Decoder::new(template);
    let mut holes = Vec::with_capacity(keys.len());
    let Ok(Some(entries)) = decoder.map() else {
        return holes;
    };
    for _ in 0..entries {
        let Ok(name) = decoder.str() else {
            break;
        };
        let key = keys.iter().position(|k| *k == name);
        let start = decoder.position();
        if decoder.skip().is_err() {
            break;
        }
        let end = decoder.position();
        if let Some(key) = key.filter(|_| template[start..end] == [0x80]) {
            holes.push(Hole { start, end, key });
        }
    }
    holes
}

/// An answer as a sequence of pieces: the template, with the items of each hole written
/// where the hole's empty array was.
pub struct Spliced<F> {
    syntax: Syntax,
    template: Vec<u8>,
    holes: Vec<Hole>,
    /// Items per hole.
    len: usize,
    /// `item(key, k, out)` appends the k-th item of the hole of `keys[key]`.
    item: F,
    hole: usize,
    next: usize,
    copied: usize,
    opened: bool,
    done: bool,
    written: Written,
}

impl<F: FnMut(usize, usize, &mut Vec<u8>) -> Written> Spliced<F> {
    /// `template` (in `syntax`) with a hole at each top-level field of `keys` whose value
    /// is an empty array (a key the template lacks, an omitted field, has no hole),
    /// each to be filled with `len` items. For JSON, `keys` must be written before any
    /// free text of the template (true of every answer here: warnings come last).
    pub fn new(syntax: Syntax, template: Vec<u8>, keys: &[&str], len: usize, item: F) -> Self {
        let holes = match syntax {
            Syntax::Json => json_holes(&template, keys),
            Syntax::Cbor => cbor_holes(&template, keys),
        };
        Self {
            syntax,
            template,
            holes,
            len,
            item,
            hole: 0,
            next: 0,
            copied: 0,
            opened: false,
            done: false,
            written: Written::default(),
        }
    }

    /// The whole answer in one buffer (for small answers: one write, a Content-Length),
    /// allocated for `expected` bytes beyond the template, and what its writer noticed.
    pub fn collect_all(mut self, expected: usize) -> (Vec<u8>, Written) {
        let mut all = Vec::with_capacity(self.template.len() + expected);
        self.fill(&mut all, usize::MAX);
        (all, self.written)
    }

    /// Append the answer's next bytes to `out` until it holds at least `limit` bytes
    /// or the answer has ended.
    fn fill(&mut self, out: &mut Vec<u8>, limit: usize) {
        while out.len() < limit {
            let Some(&hole) = self.holes.get(self.hole) else {
                out.extend_from_slice(&self.template[self.copied..]);
                self.done = true;
                return;
            };
            if !self.opened {
                out.extend_from_slice(&self.template[self.copied..hole.start]);
                match self.syntax {
                    Syntax::Json => out.push(b'['),
                    Syntax::Cbor => {
                        // An array header of the right length, as minicbor writes it.
                        let mut header = minicbor::Encoder::new(&mut *out);
                        let _ = header.array(self.len as u64);
                    }
                }
                self.opened = true;
            }
            if self.next < self.len {
                if self.next > 0 && self.syntax == Syntax::Json {
                    out.push(b',');
                }
                let written = (self.item)(hole.key, self.next, out);
                self.written = self.written.and(written);
                self.next += 1;
            } else {
                if self.syntax == Syntax::Json {
                    out.push(b']');
                }
                self.copied = hole.end;
                self.hole += 1;
                self.next = 0;
                self.opened = false;
            }
        }
    }

    /// The answer as a body that writes the next piece only when hyper asks for it.
    pub fn into_body(self) -> Body
    where
        F: Send + 'static,
    {
        Body::from_stream(futures_util::stream::iter(self.map(Ok::<_, Infallible>)))
    }
}

impl<F: FnMut(usize, usize, &mut Vec<u8>) -> Written> Iterator for Spliced<F> {
    type Item = Bytes;

    fn next(&mut self) -> Option<Bytes> {
        if self.done {
            return None;
        }
        let mut out = Vec::with_capacity(PIECE + PIECE / 8);
        self.fill(&mut out, PIECE);
        Some(Bytes::from(out))
    }
}

/// A table (CSV) as a sequence of pieces: its header, then the rows of each item, written
/// as the socket takes them, so that a client that does not read holds one piece.
pub struct Rows<F> {
    header: Option<String>,
    len: usize,
    next: usize,
    /// `row(k, out)` appends the rows of item k.
    row: F,
}

impl<F: FnMut(usize, &mut String)> Rows<F> {
    pub fn new(header: String, len: usize, row: F) -> Self {
        Self {
            header: Some(header),
            len,
            next: 0,
            row,
        }
    }

    /// The answer as a body that writes the next piece only when hyper asks for it.
    pub fn into_body(self) -> Body
    where
        F: Send + 'static,
    {
        Body::from_stream(futures_util::stream::iter(self.map(Ok::<_, Infallible>)))
    }
}

impl<F: FnMut(usize, &mut String)> Iterator for Rows<F> {
    type Item = Bytes;

    fn next(&mut self) -> Option<Bytes> {
        let mut out = self.header.take().unwrap_or_default();
        if out.is_empty() && self.next >= self.len {
            return None;
        }
        out.reserve(PIECE + PIECE / 8);
        while out.len() < PIECE && self.next < self.len {
            (self.row)(self.next, &mut out);
            self.next += 1;
        }
        Some(Bytes::from(out))
    }
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::encode::write;
    use serde::Serialize;

    #[derive(Serialize)]
    struct Answer {
        name: &'static str,
        samples: Vec<[f64; 2]>,
        #[serde(skip_serializing_if = "Option::is_none")]
        camera: Option<Vec<f64>>,
        warnings: Vec<String>,
    }

    fn answer(n: usize, camera: bool) -> Answer {
        Answer {
            name: "x",
            samples: (0..n).map(|k| [k as f64 / 3.0, -0.0]).collect(),
            camera: camera.then(|| (0..n).map(|k| k as f64 * 1e-300).collect()),
            warnings: vec!["\"samples\":[] in a warning".into()],
        }
    }

    fn spliced(
        syntax: Syntax,
        n: usize,
        camera: bool,
    ) -> Spliced<impl FnMut(usize, usize, &mut Vec<u8>) -> Written> {
        let full = answer(n, camera);
        let mut template = Vec::new();
        write(
            syntax,
            &mut template,
            &Answer {
                samples: Vec::new(),
                camera: full.camera.as_ref().map(|_| Vec::new()),
                ..answer(0, false)
            },
        );
        Spliced::new(
            syntax,
            template,
            &["samples", "camera"],
            n,
            move |key, k, out| match key {
                0 => write(syntax, out, &full.samples[k]),
                _ => write(syntax, out, &full.camera.as_ref().unwrap()[k]),
            },
        )
    }

    #[test]
    fn the_pieces_are_the_bytes_serde_writes_for_the_whole_answer() {
        for syntax in [Syntax::Json, Syntax::Cbor] {
            for n in [0, 1, 2, 5000] {
                for camera in [false, true] {
                    let mut whole = Vec::new();
                    write(syntax, &mut whole, &answer(n, camera));
                    let pieces: Vec<Bytes> = spliced(syntax, n, camera).collect();
                    assert!(pieces.iter().all(|p| p.len() < PIECE + 1024));
                    let label = format!("{syntax:?}, n = {n}, camera = {camera}");
                    assert_eq!(pieces.concat(), whole, "{label}");
                    assert_eq!(
                        spliced(syntax, n, camera).collect_all(0).0,
                        whole,
                        "{label}"
                    );
                }
            }
            assert!(spliced(syntax, 5000, true).count() > 2, "cut in pieces");
        }
    }

    #[test]
    fn a_table_comes_in_pieces_that_make_the_whole() {
        let row = |k: usize, out: &mut String| out.push_str(&format!("{k},{}\n", k * k));
        let whole: String = std::iter::once("k,square\n".to_string())
            .chain((0..20_000).map(|k| format!("{k},{}\n", k * k)))
            .collect();
        let pieces: Vec<Bytes> = Rows::new("k,square\n".into(), 20_000, row).collect();
        assert!(pieces.len() > 2, "cut in pieces");
        assert!(pieces.iter().all(|p| p.len() < PIECE + 64));
        assert_eq!(pieces.concat(), whole.as_bytes());
        let empty: Vec<Bytes> = Rows::new("k\n".into(), 0, row).collect();
        assert_eq!(empty.concat(), b"k\n");
    }
}
