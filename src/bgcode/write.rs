//! From [`BinaryGcode`] to bytes, with the file's own settings.

use super::blocks::{write_block, write_header};
use super::{meatpack, BinaryGcode, BlockKind, FormatError, GcodeEncoding, Metadata};

/// The smallest text per G-code block: a file whose blocks were tiny must not turn a
/// rewritten print into thousands of blocks.
const MIN_BLOCK_TEXT: usize = 4096;

impl BinaryGcode {
    /// The file as bytes: the same checksum type, the same compression for every kind of
    /// block and the same G-code encoding as it was read with, and G-code blocks cut at line
    /// ends holding at most as much text as the largest block read (at least 4 KiB).
    pub fn to_bytes(&self) -> Result<Vec<u8>, FormatError> {
        let mut out = Vec::with_capacity(self.gcode.len() / 2 + 4096);
        write_header(&mut out, self.checksum);
        let ini = [0u8, 0];
        let metadata = |out: &mut Vec<u8>, kind, m: &Metadata| {
            write_block(out, self.checksum, kind, m.compression, &ini, &ini_text(m))
        };
        if let Some(m) = &self.file_metadata {
            metadata(&mut out, BlockKind::FileMetadata, m)?;
        }
        metadata(&mut out, BlockKind::PrinterMetadata, &self.printer_metadata)?;
        for t in &self.thumbnails {
            let mut params = Vec::with_capacity(6);
            for v in [t.format as u16, t.width, t.height] {
                params.extend_from_slice(&v.to_le_bytes());
            }
            let kind = BlockKind::Thumbnail;
            write_block(
                &mut out,
                self.checksum,
                kind,
                t.compression,
                &params,
                &t.image,
            )?;
        }
        metadata(&mut out, BlockKind::PrintMetadata, &self.print_metadata)?;
        metadata(&mut out, BlockKind::SlicerMetadata, &self.slicer_metadata)?;
        let layout = self.gcode_layout;
        let params = (layout.encoding as u16).to_le_bytes();
        let limit = layout.block_text_bytes.max(MIN_BLOCK_TEXT);
        for chunk in line_chunks(&self.gcode, limit) {
            let data = match layout.encoding {
                GcodeEncoding::None => chunk.as_bytes().to_vec(),
                GcodeEncoding::MeatPack => meatpack::encode(chunk, false),
                GcodeEncoding::MeatPackComments => meatpack::encode(chunk, true),
            };
            let kind = BlockKind::Gcode;
            write_block(
                &mut out,
                self.checksum,
                kind,
                layout.compression,
                &params,
                &data,
            )?;
        }
        Ok(out)
    }
}

fn ini_text(m: &Metadata) -> Vec<u8> {
    let mut s = String::new();
    for (k, v) in &m.entries {
        s.push_str(k);
        s.push('=');
        s.push_str(v);
        s.push('\n');
    }
    s.into_bytes()
}

/// `text` cut after newlines into pieces of at most `limit` bytes (a longer line is a piece
/// of its own); at least one piece, so that a file always has a G-code block.
fn line_chunks(text: &str, limit: usize) -> Vec<&str> {
    let mut chunks = Vec::new();
    let mut start = 0;
    let mut end = 0;
    for line in text.split_inclusive('\n') {
        if end > start && end - start + line.len() > limit {
            chunks.push(&text[start..end]);
            start = end;
        }
        end += line.len();
    }
    if end > start || chunks.is_empty() {
        chunks.push(&text[start..end]);
    }
    chunks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_end_at_lines_and_respect_the_limit() {
        let text = "G1 X1\nG1 X22\nG1 X333\nM84";
        assert_eq!(line_chunks(text, 13), ["G1 X1\nG1 X22\n", "G1 X333\nM84"]);
        assert_eq!(
            line_chunks(text, 3),
            ["G1 X1\n", "G1 X22\n", "G1 X333\n", "M84"]
        );
        assert_eq!(line_chunks("", 10), [""]);
        assert_eq!(line_chunks(text, 1000).concat(), text);
    }
}
