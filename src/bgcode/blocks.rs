//! The block layer of binary G-code: the file header, each block's header, parameters,
//! data and CRC, and the block compressions. All numbers are little-endian.
//!
//! File header: `GCDE`, version (u32, 1), checksum type (u16: 0 none, 1 CRC32). Block header:
//! type (u16), compression (u16), uncompressed size (u32), and the compressed size (u32) only
//! when the compression is not 0. Then the parameters (2 bytes; 6 for thumbnails), the data,
//! and with CRC32 the checksum of header, parameters and data together.

use super::heatshrink::{self, Params};
use super::{BlockKind, BlockProblem, Checksum, Code, Compression, FormatError};
use std::io::{Read, Write};

/// The first four bytes of every binary G-code file.
pub const MAGIC: &[u8; 4] = b"GCDE";
const VERSION: u32 = 1;

/// One block as read: its kind, compression and parameters, and its data uncompressed.
#[derive(Debug, Clone)]
pub struct RawBlock {
    pub kind: BlockKind,
    pub compression: Compression,
    pub params: Vec<u8>,
    pub data: Vec<u8>,
    /// Position in the file and number (0-based), for messages.
    pub offset: usize,
    pub index: usize,
}

impl RawBlock {
    /// The `k`-th u16 of the parameters (they were read with their full size).
    pub fn param(&self, k: usize) -> u16 {
        u16::from_le_bytes([self.params[2 * k], self.params[2 * k + 1]])
    }

    /// An error about this block.
    pub fn problem(&self, problem: BlockProblem) -> FormatError {
        FormatError::Block {
            index: self.index,
            offset: self.offset,
            kind: self.kind,
            problem,
        }
    }
}

struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], FormatError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or(FormatError::Truncated {
            what,
            offset: self.pos,
        })?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u16(&mut self, what: &'static str) -> Result<u16, FormatError> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32(&mut self, what: &'static str) -> Result<u32, FormatError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
}

/// Reads the file header and every block, checking CRCs and decompressing.
pub fn read(bytes: &[u8]) -> Result<(Checksum, Vec<RawBlock>), FormatError> {
    let mut c = Cursor { bytes, pos: 0 };
    if c.take(4, "the file header")? != MAGIC {
        return Err(FormatError::NotBinary);
    }
    let version = c.u32("the file header")?;
    if version != VERSION {
        return Err(FormatError::Version(version));
    }
    let code = c.u16("the file header")?;
    let checksum = Checksum::from_code(code).ok_or(FormatError::ChecksumType(code))?;
    let mut blocks = Vec::new();
    while c.pos < bytes.len() {
        blocks.push(read_block(&mut c, checksum, blocks.len())?);
    }
    Ok((checksum, blocks))
}

fn read_block(c: &mut Cursor, checksum: Checksum, index: usize) -> Result<RawBlock, FormatError> {
    let offset = c.pos;
    let what = "a block header";
    let kind_code = c.u16(what)?;
    let compression_code = c.u16(what)?;
    let size = c.u32(what)? as usize;
    let problem = |kind, problem| FormatError::Block {
        index,
        offset,
        kind,
        problem,
    };
    let kind = BlockKind::from_code(kind_code).ok_or(FormatError::UnknownBlockType {
        index,
        offset,
        code: kind_code,
    })?;
    let compression = Compression::from_code(compression_code)
        .ok_or_else(|| problem(kind, BlockProblem::UnknownCompression(compression_code)))?;
    let stored_size = match compression {
        Compression::None => size,
        _ => c.u32(what)? as usize,
    };
    let params = c.take(kind.params_len(), "block parameters")?.to_vec();
    let stored = c.take(stored_size, "block data")?;
    if checksum == Checksum::Crc32 {
        let covered = &c.bytes[offset..c.pos];
        let expected = c.u32("a block checksum")?;
        let actual = crc32fast::hash(covered);
        if expected != actual {
            return Err(problem(kind, BlockProblem::Crc { expected, actual }));
        }
    }
    let data = decompress(compression, stored, size).map_err(|p| problem(kind, p))?;
    if data.len() != size {
        return Err(problem(
            kind,
            BlockProblem::Size {
                header: size,
                actual: data.len(),
            },
        ));
    }
    Ok(RawBlock {
        kind,
        compression,
        params,
        data,
        offset,
        index,
    })
}

fn heatshrink_params(compression: Compression) -> Option<Params> {
    let window_bits = match compression {
        Compression::Heatshrink11 => 11,
        Compression::Heatshrink12 => 12,
        _ => return None,
    };
    Some(Params {
        window_bits,
        lookahead_bits: 4,
    })
}

/// `stored` uncompressed; `size` is the header's uncompressed size, a bound on the output.
fn decompress(
    compression: Compression,
    stored: &[u8],
    size: usize,
) -> Result<Vec<u8>, BlockProblem> {
    if let Some(params) = heatshrink_params(compression) {
        return heatshrink::decode(stored, params, size)
            .map_err(|e| BlockProblem::Decompress(e.to_string()));
    }
    match compression {
        Compression::Deflate => {
            let mut out = Vec::with_capacity(size.min(stored.len().saturating_mul(64)));
            // One byte more than announced is enough to see that there is too much.
            flate2::read::ZlibDecoder::new(stored)
                .take(size as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| BlockProblem::Decompress(format!("deflate: {e}")))?;
            Ok(out)
        }
        _ => Ok(stored.to_vec()),
    }
}

fn compress(compression: Compression, data: &[u8]) -> Vec<u8> {
    if let Some(params) = heatshrink_params(compression) {
        return heatshrink::encode(data, params);
    }
    match compression {
        Compression::Deflate => {
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            // Writing into a Vec cannot fail.
            let _ = z.write_all(data);
            z.finish().unwrap_or_default()
        }
        _ => data.to_vec(),
    }
}

/// The file header.
pub fn write_header(out: &mut Vec<u8>, checksum: Checksum) {
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(checksum as u16).to_le_bytes());
}

/// Appends one block: `data` compressed with `compression`, and its CRC when `checksum`.
pub fn write_block(
    out: &mut Vec<u8>,
    checksum: Checksum,
    kind: BlockKind,
    compression: Compression,
    params: &[u8],
    data: &[u8],
) -> Result<(), FormatError> {
    let too_large = || FormatError::TooLarge(kind);
    let size = u32::try_from(data.len()).map_err(|_| too_large())?;
    let stored = compress(compression, data);
    let start = out.len();
    out.extend_from_slice(&(kind as u16).to_le_bytes());
    out.extend_from_slice(&(compression as u16).to_le_bytes());
    out.extend_from_slice(&size.to_le_bytes());
    if compression != Compression::None {
        let stored_size = u32::try_from(stored.len()).map_err(|_| too_large())?;
        out.extend_from_slice(&stored_size.to_le_bytes());
    }
    out.extend_from_slice(params);
    out.extend_from_slice(&stored);
    if checksum == Checksum::Crc32 {
        let crc = crc32fast::hash(&out[start..]);
        out.extend_from_slice(&crc.to_le_bytes());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_block(checksum: Checksum, compression: Compression, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        write_header(&mut out, checksum);
        write_block(
            &mut out,
            checksum,
            BlockKind::SlicerMetadata,
            compression,
            &[0, 0],
            data,
        )
        .unwrap();
        out
    }

    #[test]
    fn every_compression_round_trips_with_and_without_crc() {
        let data = b"layer_height=0.08\nnozzle_diameter=0.4\n".repeat(50);
        for compression in [
            Compression::None,
            Compression::Deflate,
            Compression::Heatshrink11,
            Compression::Heatshrink12,
        ] {
            for checksum in [Checksum::None, Checksum::Crc32] {
                let bytes = one_block(checksum, compression, &data);
                let (read_checksum, blocks) = read(&bytes).unwrap();
                assert_eq!(read_checksum, checksum);
                assert_eq!(blocks.len(), 1);
                assert_eq!(blocks[0].compression, compression);
                assert_eq!(blocks[0].data, data);
            }
        }
    }

    #[test]
    fn header_layout_is_the_specification_s() {
        let bytes = one_block(Checksum::Crc32, Compression::None, b"a=1\n");
        let expected_start = [
            b'G', b'C', b'D', b'E', 1, 0, 0, 0, 1, 0, // file header
            2, 0, 0, 0, 4, 0, 0, 0, 0, 0, // slicer metadata, no compression, 4 bytes, INI
            b'a', b'=', b'1', b'\n',
        ];
        assert_eq!(&bytes[..expected_start.len()], expected_start);
        let crc = crc32fast::hash(&bytes[10..24]);
        assert_eq!(&bytes[24..], crc.to_le_bytes());
    }

    #[test]
    fn damage_is_reported_not_read() {
        let good = one_block(Checksum::Crc32, Compression::Deflate, &[b'x'; 300]);
        let mut bad_crc = good.clone();
        let last = bad_crc.len() - 1;
        bad_crc[last] ^= 1;
        assert!(matches!(
            read(&bad_crc),
            Err(FormatError::Block {
                problem: BlockProblem::Crc { .. },
                ..
            })
        ));
        for cut in [3, 9, 15, good.len() - 1] {
            assert!(
                matches!(read(&good[..cut]), Err(FormatError::Truncated { .. })),
                "{cut}"
            );
        }
        let mut unknown = good.clone();
        unknown[12] = 9; // compression 9
        assert!(matches!(
            read(&unknown),
            Err(FormatError::Block {
                problem: BlockProblem::UnknownCompression(9),
                ..
            })
        ));
        let mut version = good;
        version[4] = 2;
        assert!(matches!(read(&version), Err(FormatError::Version(2))));
    }
}
