//! JSON answers written piece by piece, as the socket takes them: the memory an answer
//! holds is one piece, whether its client reads fast, slowly or not at all.
//!
//! An answer's arrays of samples are its size; everything else is small. So the answer is
//! serialized once by serde with those arrays empty (the *template*), and the samples are
//! written into the holes one by one when hyper asks for the next piece. The bytes are
//! those serde writes for the whole answer (`tests`, and `tests/http_streaming.rs`).

use std::convert::Infallible;

use axum::body::Body;
use bytes::Bytes;
use serde::Serialize;

use super::negotiate::Compact;

/// Bytes written per piece: enough that a piece costs far more to format than to hand
/// over, small enough that thousands of stalled clients hold little.
pub const PIECE: usize = 64 * 1024;

/// `value` appended to `out` as compact JSON, −0.0 written as 0.0 (`negotiate.rs`).
/// The values written here are the wire types, which serialize without failing.
pub fn write_json<T: Serialize + ?Sized>(out: &mut Vec<u8>, value: &T) {
    let _ = value.serialize(&mut serde_json::Serializer::with_formatter(
        &mut *out, Compact,
    ));
}

/// A JSON answer as a sequence of pieces: the template, with the items of each hole
/// written in where the hole's `[]` was.
pub struct Spliced<F> {
    template: Vec<u8>,
    /// Offsets in the template between a hole's `[` and `]`, in order.
    cuts: Vec<usize>,
    /// Items per hole.
    len: usize,
    /// `item(hole, k, out)` appends the k-th item of a hole.
    item: F,
    hole: usize,
    next: usize,
    copied: usize,
    done: bool,
}

impl<F: FnMut(usize, usize, &mut Vec<u8>)> Spliced<F> {
    /// `template` with a hole at each `"key":[]` of `keys` that it holds, searched in
    /// order (a key the template lacks, an omitted field, has no hole), each to be
    /// filled with `len` items. `keys` must name top-level fields written before any
    /// free text of the template (true of every answer here: warnings come last).
    pub fn new(template: Vec<u8>, keys: &[&str], len: usize, item: F) -> Self {
        let mut cuts = Vec::with_capacity(keys.len());
        let mut from = 0;
        for key in keys {
            let needle = format!("\"{key}\":[]");
            if let Some(at) = find(&template[from..], needle.as_bytes()) {
                let cut = from + at + needle.len() - 1;
                cuts.push(cut);
                from = cut;
            }
        }
        Self {
            template,
            cuts,
            len,
            item,
            hole: 0,
            next: 0,
            copied: 0,
            done: false,
        }
    }

    /// The whole answer in one buffer (for small answers: one write, a Content-Length),
    /// allocated for `expected` bytes beyond the template.
    pub fn collect_all(mut self, expected: usize) -> Vec<u8> {
        let mut all = Vec::with_capacity(self.template.len() + expected);
        self.fill(&mut all, usize::MAX);
        all
    }

    /// Append the answer's next bytes to `out` until it holds at least `limit` bytes
    /// or the answer has ended.
    fn fill(&mut self, out: &mut Vec<u8>, limit: usize) {
        while out.len() < limit {
            let Some(&cut) = self.cuts.get(self.hole) else {
                out.extend_from_slice(&self.template[self.copied..]);
                self.done = true;
                return;
            };
            if self.copied < cut {
                out.extend_from_slice(&self.template[self.copied..cut]);
                self.copied = cut;
            }
            if self.next < self.len {
                if self.next > 0 {
                    out.push(b',');
                }
                (self.item)(self.hole, self.next, out);
                self.next += 1;
            } else {
                self.hole += 1;
                self.next = 0;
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

impl<F: FnMut(usize, usize, &mut Vec<u8>)> Iterator for Spliced<F> {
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

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    fn spliced(n: usize, camera: bool) -> Spliced<impl FnMut(usize, usize, &mut Vec<u8>)> {
        let full = answer(n, camera);
        let mut template = Vec::new();
        write_json(
            &mut template,
            &Answer {
                samples: Vec::new(),
                camera: full.camera.as_ref().map(|_| Vec::new()),
                ..answer(0, false)
            },
        );
        Spliced::new(
            template,
            &["samples", "camera"],
            n,
            move |hole, k, out| match hole {
                0 => write_json(out, &full.samples[k]),
                _ => write_json(out, &full.camera.as_ref().unwrap()[k]),
            },
        )
    }

    #[test]
    fn the_pieces_are_the_bytes_serde_writes_for_the_whole_answer() {
        for n in [0, 1, 2, 5000] {
            for camera in [false, true] {
                let mut whole = Vec::new();
                write_json(&mut whole, &answer(n, camera));
                let pieces: Vec<Bytes> = spliced(n, camera).collect();
                assert!(pieces.iter().all(|p| p.len() < PIECE + 1024));
                assert_eq!(pieces.concat(), whole, "n = {n}, camera = {camera}");
                assert_eq!(spliced(n, camera).collect_all(0), whole);
            }
        }
        assert!(
            spliced(5000, true).count() > 2,
            "a large answer is cut in pieces"
        );
    }
}
