//! Prusa's binary G-code (`.bgcode`, first bytes `GCDE`), which PrusaSlicer 2.7+ writes for
//! printers that read it and hands to post-processing scripts: read every block, show the
//! file as the text G-code Prusa's own `from_binary_to_ascii` gives ([`BinaryGcode::to_ascii`]),
//! take that text back after the slicer post-processing rewrote it
//! ([`BinaryGcode::with_ascii`]), and write the file again with the settings it came with.
//!
//! A file is, in this order: an optional file-metadata block, the printer metadata, any
//! thumbnails, the print metadata, the slicer metadata, then one or more G-code blocks.
//! Metadata are INI text (`key=value` lines). `blocks` is the block layer; G-code blocks
//! may be packed with [`meatpack`] and any block compressed with deflate (zlib) or
//! [`heatshrink`].

mod ascii;
mod blocks;
pub(crate) mod heatshrink;
pub(crate) mod meatpack;

/// The first four bytes of every binary G-code file.
pub use blocks::MAGIC;

/// Whether `bytes` start like binary G-code.
pub fn is_binary(bytes: &[u8]) -> bool {
    bytes.starts_with(MAGIC)
}

/// An enum stored in the file as a `u16`; every one counts its codes from 0.
trait Code: Copy + 'static {
    /// The variants in the order of their codes.
    const ALL: &'static [Self];

    /// The variant of `code`, or `None` for a code the format does not define.
    fn from_code(code: u16) -> Option<Self> {
        Self::ALL.get(usize::from(code)).copied()
    }
}

impl Code for Checksum {
    const ALL: &'static [Self] = &[Checksum::None, Checksum::Crc32];
}

impl Code for Compression {
    const ALL: &'static [Self] = &[
        Compression::None,
        Compression::Deflate,
        Compression::Heatshrink11,
        Compression::Heatshrink12,
    ];
}

impl Code for GcodeEncoding {
    const ALL: &'static [Self] = &[
        GcodeEncoding::None,
        GcodeEncoding::MeatPack,
        GcodeEncoding::MeatPackComments,
    ];
}

impl Code for ThumbnailFormat {
    const ALL: &'static [Self] = &[
        ThumbnailFormat::Png,
        ThumbnailFormat::Jpg,
        ThumbnailFormat::Qoi,
    ];
}

impl Code for BlockKind {
    const ALL: &'static [Self] = &[
        BlockKind::FileMetadata,
        BlockKind::Gcode,
        BlockKind::SlicerMetadata,
        BlockKind::PrinterMetadata,
        BlockKind::PrintMetadata,
        BlockKind::Thumbnail,
    ];
}

/// The checksum of every block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Checksum {
    /// No checksum.
    None = 0,
    /// CRC32 (IEEE) of each block's header, parameters and data.
    Crc32 = 1,
}

/// How a block's data is compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Stored as is.
    None = 0,
    /// Deflate in a zlib stream.
    Deflate = 1,
    /// Heatshrink, window 2^11, lookahead 2^4.
    Heatshrink11 = 2,
    /// Heatshrink, window 2^12, lookahead 2^4.
    Heatshrink12 = 3,
}

/// How the text of G-code blocks is encoded before compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcodeEncoding {
    /// Plain text.
    None = 0,
    /// MeatPack, comments left out.
    MeatPack = 1,
    /// MeatPack keeping whole-line comments.
    MeatPackComments = 2,
}

/// The image format of a thumbnail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThumbnailFormat {
    /// PNG.
    Png = 0,
    /// JPEG.
    Jpg = 1,
    /// QOI.
    Qoi = 2,
}

/// The kinds of block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockKind {
    /// Who made the file and when.
    FileMetadata = 0,
    /// G-code text.
    Gcode = 1,
    /// The slicer's whole configuration.
    SlicerMetadata = 2,
    /// What the printer shows before printing (filament type, nozzle, time, filament used).
    PrinterMetadata = 3,
    /// Statistics of the print (time, filament used).
    PrintMetadata = 4,
    /// A preview image.
    Thumbnail = 5,
}

impl BlockKind {
    fn params_len(self) -> usize {
        match self {
            BlockKind::Thumbnail => 6,
            _ => 2,
        }
    }

    fn name(self) -> &'static str {
        match self {
            BlockKind::FileMetadata => "file metadata",
            BlockKind::Gcode => "G-code",
            BlockKind::SlicerMetadata => "slicer metadata",
            BlockKind::PrinterMetadata => "printer metadata",
            BlockKind::PrintMetadata => "print metadata",
            BlockKind::Thumbnail => "thumbnail",
        }
    }

    /// Position in the file's block order.
    fn rank(self) -> u8 {
        match self {
            BlockKind::FileMetadata => 0,
            BlockKind::PrinterMetadata => 1,
            BlockKind::Thumbnail => 2,
            BlockKind::PrintMetadata => 3,
            BlockKind::SlicerMetadata => 4,
            BlockKind::Gcode => 5,
        }
    }
}

impl std::fmt::Display for BlockKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What is wrong with one block.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BlockProblem {
    /// A compression code outside 0–3.
    #[error("unknown compression {0}")]
    UnknownCompression(u16),
    /// An encoding code this kind of block does not have.
    #[error("unknown encoding {0}")]
    UnknownEncoding(u16),
    /// A thumbnail format outside 0–2.
    #[error("unknown thumbnail format {0}")]
    UnknownThumbnailFormat(u16),
    /// The stored CRC32 is not that of the block.
    #[error("bad CRC32 (stored {expected:08x}, computed {actual:08x})")]
    Crc {
        /// The stored checksum.
        expected: u32,
        /// The checksum of the bytes read.
        actual: u32,
    },
    /// The data is not valid for its compression.
    #[error("{0}")]
    Decompress(String),
    /// The data uncompresses to another size than the header gives.
    #[error("data of {actual} bytes where the header gives {header}")]
    Size {
        /// The header's uncompressed size.
        header: usize,
        /// What the data uncompressed to.
        actual: usize,
    },
    /// Text that is not UTF-8.
    #[error("text that is not UTF-8")]
    NotUtf8,
    /// A metadata line without `=`.
    #[error("metadata line without `=`: `{0}`")]
    MetadataLine(String),
    /// Undecodable MeatPack data.
    #[error("{0}")]
    MeatPack(#[from] meatpack::DecodeError),
}

/// Why a binary G-code file cannot be read or written. Messages name the block and its byte
/// offset; the caller adds the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FormatError {
    /// The file does not start with `GCDE`.
    #[error("not binary G-code (no `GCDE` at the start)")]
    NotBinary,
    /// A version other than 1.
    #[error("binary G-code version {0}; only version 1 is known")]
    Version(u32),
    /// A checksum type other than 0 and 1.
    #[error("binary G-code with unknown checksum type {0}")]
    ChecksumType(u16),
    /// The file ends too early.
    #[error("binary G-code truncated: the file ends inside {what} at byte {offset}")]
    Truncated {
        /// The part being read.
        what: &'static str,
        /// Where it started.
        offset: usize,
    },
    /// A block type outside 0–5.
    #[error("binary G-code block {index} at byte {offset}: unknown block type {code}")]
    UnknownBlockType {
        /// Block number, from 0.
        index: usize,
        /// Byte offset of its header.
        offset: usize,
        /// The type read.
        code: u16,
    },
    /// A problem in one block.
    #[error("binary G-code block {index} ({kind}) at byte {offset}: {problem}")]
    Block {
        /// Block number, from 0.
        index: usize,
        /// Byte offset of its header.
        offset: usize,
        /// Its kind.
        kind: BlockKind,
        /// What is wrong.
        problem: BlockProblem,
    },
    /// Blocks missing, repeated or out of the specification's order.
    #[error("binary G-code blocks out of order: {0}")]
    Order(String),
    /// A block too large for the format's 32-bit sizes.
    #[error("binary G-code: the {0} block would be larger than 4 GiB")]
    TooLarge(BlockKind),
    /// Text given to [`BinaryGcode::with_ascii`] that does not keep the file's parts.
    #[error("binary G-code: the rewritten text {0}")]
    Text(String),
}

/// A metadata block: `key=value` entries in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Metadata {
    /// How the block was (and will be) compressed.
    pub compression: Compression,
    /// The entries, in the file's order.
    pub entries: Vec<(String, String)>,
}

impl Metadata {
    /// The value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// A thumbnail block.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Thumbnail {
    /// How the block was compressed.
    pub compression: Compression,
    /// Image format.
    pub format: ThumbnailFormat,
    /// Size in pixels.
    pub width: u16,
    /// Size in pixels.
    pub height: u16,
    /// The image file's bytes.
    pub image: Vec<u8>,
}

/// How the G-code blocks were written: the settings of the first G-code block, and the
/// largest text a block held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GcodeLayout {
    /// Compression of the G-code blocks.
    pub compression: Compression,
    /// Encoding of their text.
    pub encoding: GcodeEncoding,
    /// Bytes of text of the largest G-code block.
    pub block_text_bytes: usize,
}

/// A whole binary G-code file, decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BinaryGcode {
    /// Block checksums.
    pub checksum: Checksum,
    /// Who made the file (optional in the specification).
    pub file_metadata: Option<Metadata>,
    /// What the printer shows.
    pub printer_metadata: Metadata,
    /// Preview images.
    pub thumbnails: Vec<Thumbnail>,
    /// Statistics of the print.
    pub print_metadata: Metadata,
    /// The slicer's configuration.
    pub slicer_metadata: Metadata,
    /// The G-code text of all G-code blocks, in order, as Prusa's decoder gives it.
    pub gcode: String,
    /// How the G-code blocks were written.
    pub gcode_layout: GcodeLayout,
}

mod read;
mod write;

#[cfg(test)]
mod tests;
