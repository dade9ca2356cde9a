//! Heatshrink, the LZSS variant of binary G-code's compression types 2 and 3 (window 2^11 or
//! 2^12 bytes, lookahead 2^4). The stream is a sequence of bit-packed items, most significant
//! bit first: a tag bit 1 and 8 bits of a literal byte, or a tag bit 0, `window_bits` bits of
//! offset − 1 and `lookahead_bits` bits of length − 1 of a copy from the bytes already
//! decoded. The last byte is padded with zero bits, too few to make another item.
//!
//! Written here because the one heatshrink crate (`heatshrink` 0.2) needs an output buffer
//! larger than the result, asserts in its encoder and misreads lookaheads over 8 bits.

/// The two parameters of a heatshrink stream, as powers of two.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Params {
    /// Bits of a back-reference's offset: the window is `1 << window_bits` bytes.
    pub window_bits: u8,
    /// Bits of a back-reference's length: copies are at most `1 << lookahead_bits` bytes.
    pub lookahead_bits: u8,
}

/// Why a heatshrink stream could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The stream holds more data than the block header announced.
    #[error("heatshrink data decodes to more than the {0} bytes the block header gives")]
    TooLong(usize),
}

/// Most significant bit first, as heatshrink writes.
struct BitReader<'a> {
    data: &'a [u8],
    bit: usize,
}

impl BitReader<'_> {
    /// The next `n` (≤ 16) bits, or `None` when fewer remain (the end of the stream).
    fn take(&mut self, n: u8) -> Option<u16> {
        let n = usize::from(n);
        if self.bit + n > self.data.len() * 8 {
            return None;
        }
        let mut value = 0u16;
        for _ in 0..n {
            let byte = self.data[self.bit / 8];
            let b = (byte >> (7 - self.bit % 8)) & 1;
            value = (value << 1) | u16::from(b);
            self.bit += 1;
        }
        Some(value)
    }
}

/// Decodes `input`, which must decode to at most `max_len` bytes (the block header's size).
///
/// A reference before the start of the output reads zero bytes, as heatshrink's own decoder
/// (whose window starts zeroed) does.
pub fn decode(input: &[u8], params: Params, max_len: usize) -> Result<Vec<u8>, DecodeError> {
    let mut reader = BitReader {
        data: input,
        bit: 0,
    };
    // A bound on the output: every 9 bits of input give at most one literal byte, every
    // back-reference at most 2^lookahead bytes.
    let mut out = Vec::with_capacity(max_len.min(input.len().saturating_mul(16)));
    while let Some(tag) = reader.take(1) {
        if tag == 1 {
            let Some(byte) = reader.take(8) else { break };
            out.push(byte as u8);
        } else {
            let Some(index) = reader.take(params.window_bits) else {
                break;
            };
            let Some(count) = reader.take(params.lookahead_bits) else {
                break;
            };
            let offset = usize::from(index) + 1;
            for _ in 0..=count {
                let byte = out.len().checked_sub(offset).map_or(0, |k| out[k]);
                out.push(byte);
            }
        }
        if out.len() > max_len {
            return Err(DecodeError::TooLong(max_len));
        }
    }
    Ok(out)
}

/// Most significant bit first; the last byte is padded with zeros.
struct BitWriter {
    out: Vec<u8>,
    used: u8,
}

impl BitWriter {
    fn put(&mut self, value: u16, n: u8) {
        for k in (0..n).rev() {
            if self.used == 0 {
                self.out.push(0);
            }
            let bit = ((value >> k) & 1) as u8;
            if let Some(last) = self.out.last_mut() {
                *last |= bit << (7 - self.used);
            }
            self.used = (self.used + 1) % 8;
        }
    }
}

/// Where to look for earlier occurrences: the last position of every pair of bytes, and for
/// each position the previous one with the same pair (a hash chain over the window).
struct Matcher {
    head: Vec<u32>,
    prev: Vec<u32>,
}

/// How many earlier candidates are tried per position: enough for G-code, whose repeats are
/// short and close, while keeping encoding linear.
const CHAIN_LIMIT: usize = 64;
const NONE: u32 = u32::MAX;

impl Matcher {
    fn new(len: usize) -> Self {
        Matcher {
            head: vec![NONE; 1 << 16],
            prev: vec![NONE; len],
        }
    }

    fn key(input: &[u8], pos: usize) -> Option<usize> {
        let pair = input.get(pos..pos + 2)?;
        Some(usize::from(pair[0]) << 8 | usize::from(pair[1]))
    }

    fn insert(&mut self, input: &[u8], pos: usize) {
        if let Some(k) = Self::key(input, pos) {
            self.prev[pos] = self.head[k];
            self.head[k] = pos as u32;
        }
    }

    /// The longest earlier match at `pos` within `window` bytes, at most `max_len` long:
    /// (offset, length).
    fn longest(&self, input: &[u8], pos: usize, window: usize, max_len: usize) -> (usize, usize) {
        let Some(k) = Self::key(input, pos) else {
            return (0, 0);
        };
        let limit = max_len.min(input.len() - pos);
        let mut best = (0, 0);
        let mut cand = self.head[k];
        for _ in 0..CHAIN_LIMIT {
            if cand == NONE || pos - cand as usize > window {
                break;
            }
            let c = cand as usize;
            let len = input[c..]
                .iter()
                .zip(&input[pos..pos + limit])
                .take_while(|(a, b)| a == b)
                .count();
            if len > best.1 {
                best = (pos - c, len);
                if len == limit {
                    break;
                }
            }
            cand = self.prev[c];
        }
        best
    }
}

/// Encodes `input` (greedy longest matches).
pub fn encode(input: &[u8], params: Params) -> Vec<u8> {
    let window = 1usize << params.window_bits;
    let max_len = 1usize << params.lookahead_bits;
    // A back-reference is worth it when it costs fewer bits than its bytes as literals.
    let reference_bits = 1 + usize::from(params.window_bits) + usize::from(params.lookahead_bits);
    let min_len = reference_bits / 9 + 1;
    let mut writer = BitWriter {
        out: Vec::with_capacity(input.len() / 2 + 16),
        used: 0,
    };
    let mut matcher = Matcher::new(input.len());
    let mut pos = 0;
    while pos < input.len() {
        let (offset, len) = matcher.longest(input, pos, window, max_len);
        let step = if len >= min_len.max(2) {
            writer.put(0, 1);
            writer.put((offset - 1) as u16, params.window_bits);
            writer.put((len - 1) as u16, params.lookahead_bits);
            len
        } else {
            writer.put(1, 1);
            writer.put(u16::from(input[pos]), 8);
            1
        };
        for p in pos..pos + step {
            matcher.insert(input, p);
        }
        pos += step;
    }
    writer.out
}

#[cfg(test)]
mod tests {
    use super::*;

    const P11: Params = Params {
        window_bits: 11,
        lookahead_bits: 4,
    };
    const P12: Params = Params {
        window_bits: 12,
        lookahead_bits: 4,
    };

    #[test]
    fn known_vector_decodes_literals_and_an_overlapping_reference() {
        // "abc" as literals, then a reference of offset 3, length 6: "abcabcabc".
        let mut w = BitWriter {
            out: Vec::new(),
            used: 0,
        };
        for b in b"abc" {
            w.put(1, 1);
            w.put(u16::from(*b), 8);
        }
        w.put(0, 1);
        w.put(2, 12);
        w.put(5, 4);
        assert_eq!(w.out.len(), 6); // 27 + 17 = 44 bits, padded to 48
        assert_eq!(decode(&w.out, P12, 100).unwrap(), b"abcabcabc");
        // The same bits by hand: 1 01100001 1 01100010 1 01100011 0 000000000010 0101 0000.
        assert_eq!(w.out, [0xb0, 0xd8, 0xac, 0x60, 0x02, 0x50]);
    }

    #[test]
    fn round_trips_with_both_windows() {
        let mut text = String::new();
        for k in 0..3000 {
            text.push_str(&format!("G1 X{}.{} Y{} E{}\n", k % 97, k % 7, k % 13, k));
        }
        for params in [P11, P12] {
            let packed = encode(text.as_bytes(), params);
            assert!(packed.len() < text.len() / 2, "{}", packed.len());
            assert_eq!(
                decode(&packed, params, text.len()).unwrap(),
                text.as_bytes()
            );
        }
        for short in [
            &b""[..],
            b"a",
            b"aa",
            b"aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa",
        ] {
            let packed = encode(short, P11);
            assert_eq!(decode(&packed, P11, short.len()).unwrap(), short);
        }
    }

    #[test]
    fn more_output_than_announced_is_refused_and_garbage_does_not_panic() {
        let packed = encode(&[7u8; 500], P12);
        assert_eq!(decode(&packed, P12, 100), Err(DecodeError::TooLong(100)));
        let mut state = 12345u32;
        for _ in 0..200 {
            let noise: Vec<u8> = (0..64)
                .map(|_| {
                    state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                    (state >> 16) as u8
                })
                .collect();
            let _ = decode(&noise, P11, 4096);
        }
    }
}
