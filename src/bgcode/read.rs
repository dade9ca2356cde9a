//! From blocks to [`BinaryGcode`]: block order, metadata, thumbnails and G-code text.

use super::blocks::{self, RawBlock};
use super::{
    meatpack, BinaryGcode, BlockKind, BlockProblem, Code, FormatError, GcodeEncoding, GcodeLayout,
    Metadata, Thumbnail, ThumbnailFormat,
};

/// Metadata blocks have one parameter, the encoding: 0 is INI, the only one defined.
const INI: u16 = 0;

impl BinaryGcode {
    /// Reads a whole file. Every block is checked: type, compression, encoding, CRC (when
    /// the file has checksums), sizes, and the order of the specification.
    pub fn read(bytes: &[u8]) -> Result<Self, FormatError> {
        let (checksum, raw) = blocks::read(bytes)?;
        check_order(&raw)?;
        let mut file_metadata = None;
        let mut metadata = [None, None, None];
        let mut thumbnails = Vec::new();
        for block in raw.iter().filter(|b| b.kind != BlockKind::Gcode) {
            match block.kind {
                BlockKind::FileMetadata => file_metadata = Some(read_metadata(block)?),
                BlockKind::PrinterMetadata => metadata[0] = Some(read_metadata(block)?),
                BlockKind::PrintMetadata => metadata[1] = Some(read_metadata(block)?),
                BlockKind::SlicerMetadata => metadata[2] = Some(read_metadata(block)?),
                _ => thumbnails.push(read_thumbnail(block)?),
            }
        }
        let gcode_blocks: Vec<&RawBlock> =
            raw.iter().filter(|b| b.kind == BlockKind::Gcode).collect();
        let (gcode, gcode_layout) = read_gcode(&gcode_blocks)?;
        // check_order made sure that each of the three is there.
        let [Some(printer_metadata), Some(print_metadata), Some(slicer_metadata)] = metadata else {
            return Err(FormatError::Order("a metadata block is missing".into()));
        };
        Ok(BinaryGcode {
            checksum,
            file_metadata,
            printer_metadata,
            thumbnails,
            print_metadata,
            slicer_metadata,
            gcode,
            gcode_layout,
        })
    }
}

/// The specification's order: file metadata (optional), printer metadata, thumbnails, print
/// metadata, slicer metadata, G-code; each metadata block once, G-code at least once.
fn check_order(raw: &[RawBlock]) -> Result<(), FormatError> {
    let mut last: Option<&RawBlock> = None;
    for block in raw {
        if let Some(prev) = last {
            let repeated = prev.kind == block.kind
                && !matches!(block.kind, BlockKind::Thumbnail | BlockKind::Gcode);
            if block.kind.rank() < prev.kind.rank() || repeated {
                return Err(FormatError::Order(format!(
                    "block {} ({}) at byte {} comes after a {} block",
                    block.index, block.kind, block.offset, prev.kind
                )));
            }
        }
        last = Some(block);
    }
    for kind in [
        BlockKind::PrinterMetadata,
        BlockKind::PrintMetadata,
        BlockKind::SlicerMetadata,
        BlockKind::Gcode,
    ] {
        if !raw.iter().any(|b| b.kind == kind) {
            return Err(FormatError::Order(format!("no {kind} block")));
        }
    }
    Ok(())
}

fn text(block: &RawBlock, bytes: Vec<u8>) -> Result<String, FormatError> {
    String::from_utf8(bytes).map_err(|_| block.problem(BlockProblem::NotUtf8))
}

fn read_metadata(block: &RawBlock) -> Result<Metadata, FormatError> {
    let encoding = block.param(0);
    if encoding != INI {
        return Err(block.problem(BlockProblem::UnknownEncoding(encoding)));
    }
    let content = text(block, block.data.clone())?;
    let mut entries = Vec::new();
    for line in content.split('\n') {
        if line.is_empty() {
            continue;
        }
        let (key, value) = line
            .split_once('=')
            .ok_or_else(|| block.problem(BlockProblem::MetadataLine(line.to_string())))?;
        entries.push((key.to_string(), value.to_string()));
    }
    Ok(Metadata {
        compression: block.compression,
        entries,
    })
}

fn read_thumbnail(block: &RawBlock) -> Result<Thumbnail, FormatError> {
    let code = block.param(0);
    let format = ThumbnailFormat::from_code(code)
        .ok_or_else(|| block.problem(BlockProblem::UnknownThumbnailFormat(code)))?;
    Ok(Thumbnail {
        compression: block.compression,
        format,
        width: block.param(1),
        height: block.param(2),
        image: block.data.clone(),
    })
}

/// The text of all G-code blocks, each decoded on its own (MeatPack starts afresh in each).
fn read_gcode(gcode_blocks: &[&RawBlock]) -> Result<(String, GcodeLayout), FormatError> {
    let mut gcode = String::new();
    let mut layout: Option<GcodeLayout> = None;
    for block in gcode_blocks {
        let code = block.param(0);
        let encoding = GcodeEncoding::from_code(code)
            .ok_or_else(|| block.problem(BlockProblem::UnknownEncoding(code)))?;
        let bytes = match encoding {
            GcodeEncoding::None => block.data.clone(),
            _ => meatpack::decode(&block.data).map_err(|e| block.problem(e.into()))?,
        };
        let block_text = text(block, bytes)?;
        let l = layout.get_or_insert(GcodeLayout {
            compression: block.compression,
            encoding,
            block_text_bytes: 0,
        });
        l.block_text_bytes = l.block_text_bytes.max(block_text.len());
        gcode.push_str(&block_text);
    }
    let layout = layout.ok_or_else(|| FormatError::Order("no G-code block".into()))?;
    Ok((gcode, layout))
}
