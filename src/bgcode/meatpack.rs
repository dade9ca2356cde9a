//! MeatPack, binary G-code's encodings 1 and 2 of G-code text: the fifteen most common
//! characters of G-code take four bits, two to a byte (first character in the low nibble);
//! nibble `0xF` says the character follows as a whole byte. Signals `FF FF cc` switch the
//! packing on (`FB`) and off (`FA`), the no-spaces mode on (`F7`: the code of the space then
//! means `E`) and off (`F6`), or reset both (`F9`). A newline in the low nibble ends the line
//! and the high nibble is padding.
//!
//! What Prusa's libbgcode (the reference decoder, `from_binary_to_ascii`) does beyond the
//! packing, and so what this decoder does too: it drops empty lines, and on a line starting
//! with `G` it puts a space before every parameter letter (`A C E F H I J P R S W X Y Z`)
//! that does not follow one, which restores the spaces the no-spaces mode left out. Its
//! encoder drops inline comments; MeatPack-with-comments keeps whole-line comments, sent
//! with the packing switched off.

const SIGNAL: u8 = 0xFF;
const ENABLE_PACKING: u8 = 0xFB;
const DISABLE_PACKING: u8 = 0xFA;
const RESET: u8 = 0xF9;
const ENABLE_NO_SPACES: u8 = 0xF7;
const DISABLE_NO_SPACES: u8 = 0xF6;
/// The nibble that says "a whole byte follows".
const LITERAL: u8 = 0xF;
/// Codes 0–14; code 11 is `E` in the no-spaces mode.
const TABLE: &[u8; 15] = b"0123456789. \nGX";
const NEWLINE_CODE: u8 = 12;
/// Letters before which libbgcode's decoder restores a space on `G` lines.
const G_PARAMETERS: &[u8] = b"ACEFHIJPRSWXYZ";

/// Why MeatPack data could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// A signal other than those of the format.
    #[error("unknown MeatPack signal 0x{0:02X}")]
    UnknownSignal(u8),
    /// The data ends inside a signal or before a character it announced.
    #[error("MeatPack data ends inside a character or signal")]
    Truncated,
}

/// The text output with libbgcode's two rules (see the module's documentation).
struct Output {
    text: Vec<u8>,
    add_spaces: bool,
}

impl Output {
    fn push(&mut self, c: u8) {
        let last = self.text.last().copied();
        if c == b'G' && last.is_none_or(|l| l == b'\n') {
            self.add_spaces = true;
        } else if c == b'\n' {
            self.add_spaces = false;
        }
        if self.add_spaces && last != Some(b' ') && G_PARAMETERS.contains(&c) {
            self.text.push(b' ');
        }
        if c != b'\n' || last.is_some_and(|l| l != b'\n') {
            self.text.push(c);
        }
    }
}

/// Decodes one G-code block's MeatPack data (each block starts with packing off).
pub fn decode(data: &[u8]) -> Result<Vec<u8>, DecodeError> {
    let mut out = Output {
        text: Vec::with_capacity(data.len() * 2),
        add_spaces: false,
    };
    let (mut packing, mut no_spaces) = (false, false);
    let mut i = 0;
    let next = |i: &mut usize| -> Result<u8, DecodeError> {
        let b = *data.get(*i).ok_or(DecodeError::Truncated)?;
        *i += 1;
        Ok(b)
    };
    while i < data.len() {
        let b = next(&mut i)?;
        if b == SIGNAL && data.get(i) == Some(&SIGNAL) {
            i += 1;
            match next(&mut i)? {
                ENABLE_PACKING => packing = true,
                DISABLE_PACKING => packing = false,
                ENABLE_NO_SPACES => no_spaces = true,
                DISABLE_NO_SPACES => no_spaces = false,
                RESET => (packing, no_spaces) = (false, false),
                other => return Err(DecodeError::UnknownSignal(other)),
            }
            continue;
        }
        if !packing {
            out.push(b);
            continue;
        }
        let char_of = |code: u8| match code {
            11 if no_spaces => b'E',
            c => TABLE[usize::from(c)],
        };
        let (low, high) = (b & 0xF, b >> 4);
        if low == LITERAL {
            out.push(next(&mut i)?);
        } else {
            out.push(char_of(low));
            if low == NEWLINE_CODE {
                continue;
            }
        }
        if high == LITERAL {
            out.push(next(&mut i)?);
        } else {
            out.push(char_of(high));
        }
    }
    Ok(out.text)
}

/// The four-bit code of `c` in the no-spaces mode, which the encoder always uses.
fn code(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'.' => Some(10),
        b'E' => Some(11),
        b'\n' => Some(NEWLINE_CODE),
        b'G' => Some(13),
        b'X' => Some(14),
        _ => None,
    }
}

/// The characters of a command line to pack: on a `G` line, the spaces that the decoder puts
/// back are left out. When the decoder would also put spaces where the line has none (a
/// macro such as `GET_POSITION`), the line goes out with a leading space, which turns the
/// decoder's rule off and is harmless to firmware.
fn command_chars(line: &str, drop_spaces: bool) -> Vec<u8> {
    let bytes = line.as_bytes();
    if !drop_spaces || bytes.first() != Some(&b'G') {
        return bytes.to_vec();
    }
    let mut kept = Vec::with_capacity(bytes.len());
    for (k, &c) in bytes.iter().enumerate() {
        let drop = c == b' '
            && k > 0
            && bytes[k - 1] != b' '
            && bytes.get(k + 1).is_some_and(|n| G_PARAMETERS.contains(n));
        if !drop {
            kept.push(c);
        }
    }
    let mut check = Output {
        text: Vec::with_capacity(bytes.len() + 4),
        add_spaces: false,
    };
    kept.iter().for_each(|&c| check.push(c));
    if check.text == bytes {
        kept
    } else {
        let mut spaced = vec![b' '];
        spaced.extend_from_slice(bytes);
        spaced
    }
}

/// Packs `chars` and a newline, two codes to a byte, whole bytes after the byte that
/// announces them.
fn pack_line(chars: &[u8], out: &mut Vec<u8>) {
    let mut all = chars.to_vec();
    all.push(b'\n');
    for pair in all.chunks(2) {
        let low = code(pair[0]).unwrap_or(LITERAL);
        // An odd line ends with the newline in the low nibble: the high one is padding.
        let high = pair
            .get(1)
            .map_or(NEWLINE_CODE, |&c| code(c).unwrap_or(LITERAL));
        out.push(low | high << 4);
        for (&c, nibble) in pair.iter().zip([low, high]) {
            if nibble == LITERAL {
                out.push(c);
            }
        }
    }
}

/// Encodes one G-code block's text as libbgcode does: packing and no-spaces on, empty lines
/// and inline comments left out, whole-line comments kept (unpacked) when `keep_comments`.
/// Commands are trimmed and `\r\n` line ends become `\n`.
///
/// Prusa's decoder holds a block's text in a buffer of twice the packed size and loses
/// characters beyond it, which G-code of short numbers without its spaces can exceed: such
/// a block keeps its spaces (as whole bytes), which makes it larger.
pub fn encode(text: &str, keep_comments: bool) -> Vec<u8> {
    let packed = encode_with(text, keep_comments, true);
    let fits = decode(&packed).is_ok_and(|t| t.len() < 2 * packed.len());
    if fits {
        packed
    } else {
        encode_with(text, keep_comments, false)
    }
}

/// [`encode`], leaving out the spaces of `G` lines when `drop_spaces`.
fn encode_with(text: &str, keep_comments: bool, drop_spaces: bool) -> Vec<u8> {
    let mut out = Vec::with_capacity(text.len() / 2 + 16);
    out.extend_from_slice(&[
        SIGNAL,
        SIGNAL,
        ENABLE_PACKING,
        SIGNAL,
        SIGNAL,
        ENABLE_NO_SPACES,
    ]);
    let mut packing = true;
    for line in text.lines() {
        let line = line.trim_start();
        if line.starts_with(';') {
            // Prusa's encoder keeps a comment's trailing spaces.
            let line = line.strip_suffix('\r').unwrap_or(line);
            if keep_comments {
                if packing {
                    out.extend_from_slice(&[SIGNAL, SIGNAL, DISABLE_PACKING]);
                    packing = false;
                }
                out.extend_from_slice(line.as_bytes());
                out.push(b'\n');
            }
            continue;
        }
        let command = line.split(';').next().unwrap_or("").trim_end();
        if command.is_empty() {
            continue;
        }
        if !packing {
            out.extend_from_slice(&[SIGNAL, SIGNAL, ENABLE_PACKING]);
            packing = true;
        }
        pack_line(&command_chars(command, drop_spaces), &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_vector_from_prusa_s_encoder() {
        // `M201 X500 Y500 Z500 E10000` as the fixture's first G-code block holds it.
        let packed = [
            0xFF, 0xFF, 0xFB, 0xFF, 0xFF, 0xF7, 0x2F, 0x4D, 0x10, 0xEF, 0x20, 0x05, 0xF0, 0x20,
            0x5F, 0x59, 0x00, 0xFF, 0x20, 0x5A, 0x05, 0xF0, 0x20, 0x1B, 0x00, 0x00, 0xCC,
        ];
        assert_eq!(decode(&packed).unwrap(), b"M201 X500 Y500 Z500 E10000\n");
        assert_eq!(encode("M201 X500 Y500 Z500 E10000\n", true), packed);
    }

    #[test]
    fn g_lines_lose_their_spaces_and_get_them_back() {
        let text = "G1 X98.082 Y117.189 F9000\n";
        let packed = encode(text, true);
        // G1X98.082Y117.189F9000: no literal space byte.
        assert!(!packed[6..].contains(&b' '));
        assert_eq!(decode(&packed).unwrap(), text.as_bytes());
    }

    #[test]
    fn dense_blocks_keep_their_spaces_for_prusa_s_decoder() {
        let text = "G1 X1 Y2 E.1\n".repeat(100);
        let packed = encode(&text, true);
        let decoded = decode(&packed).unwrap();
        assert_eq!(decoded, text.as_bytes());
        assert!(decoded.len() < 2 * packed.len());
        assert!(packed.contains(&b' '));
    }

    #[test]
    fn comments_and_empty_lines_follow_the_encoding() {
        let text = ";TYPE:Custom\nG28 ; home\n\n  M104 S200\nG1 X1 Y2\n; done \n";
        let with = decode(&encode(text, true)).unwrap();
        assert_eq!(with, b";TYPE:Custom\nG28\nM104 S200\nG1 X1 Y2\n; done \n");
        let without = decode(&encode(text, false)).unwrap();
        assert_eq!(without, b"G28\nM104 S200\nG1 X1 Y2\n");
    }

    #[test]
    fn odd_lines_keep_their_text() {
        for line in [
            "GET_POSITION",
            "G1  X1",
            "G29 L1 T2",
            "M117 Héllo wörld",
            "G1\tX1",
            "T0",
        ] {
            let decoded = decode(&encode(&format!("{line}\n"), true)).unwrap();
            let decoded = String::from_utf8(decoded).unwrap();
            assert_eq!(decoded.trim_start(), format!("{line}\n"), "{line}");
        }
    }

    #[test]
    fn bad_signals_and_truncation_are_errors() {
        assert_eq!(
            decode(&[0xFF, 0xFF, 0x01]),
            Err(DecodeError::UnknownSignal(0x01))
        );
        assert_eq!(decode(&[0xFF, 0xFF]), Err(DecodeError::Truncated));
        // Packing on, then a byte announcing a whole character that is missing.
        assert_eq!(
            decode(&[0xFF, 0xFF, 0xFB, 0x1F]),
            Err(DecodeError::Truncated)
        );
    }
}
