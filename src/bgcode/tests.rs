//! The four files Prusa's libbgcode made (`tests/fixtures/*.bgcode`), against the text its
//! own decoder gives for them (`*.pybgcode.gcode`, from pybgcode 0.2.1's
//! `from_binary_to_ascii`).

use super::*;

struct Fixture {
    binary: &'static [u8],
    ascii: &'static str,
    layout: GcodeLayout,
    checksum: Checksum,
    thumbnails: usize,
}

fn fixtures() -> [Fixture; 4] {
    [
        Fixture {
            binary: include_bytes!("../../tests/fixtures/prusaslicer_plate_marlin.bgcode"),
            ascii: include_str!("../../tests/fixtures/prusaslicer_plate_marlin.pybgcode.gcode"),
            layout: GcodeLayout {
                compression: Compression::Heatshrink12,
                encoding: GcodeEncoding::MeatPackComments,
                block_text_bytes: 65535,
            },
            checksum: Checksum::Crc32,
            thumbnails: 0,
        },
        Fixture {
            binary: include_bytes!("../../tests/fixtures/prusaslicer_plate_klipper_deflate.bgcode"),
            ascii: include_str!(
                "../../tests/fixtures/prusaslicer_plate_klipper_deflate.pybgcode.gcode"
            ),
            layout: GcodeLayout {
                compression: Compression::Deflate,
                encoding: GcodeEncoding::None,
                block_text_bytes: 65535,
            },
            checksum: Checksum::Crc32,
            thumbnails: 0,
        },
        Fixture {
            binary: include_bytes!(
                "../../tests/fixtures/prusaslicer_plate_marlin_thumbnails.bgcode"
            ),
            ascii: include_str!(
                "../../tests/fixtures/prusaslicer_plate_marlin_thumbnails.pybgcode.gcode"
            ),
            layout: GcodeLayout {
                compression: Compression::Heatshrink11,
                encoding: GcodeEncoding::MeatPackComments,
                block_text_bytes: 65535,
            },
            checksum: Checksum::None,
            thumbnails: 3,
        },
        Fixture {
            binary: include_bytes!(
                "../../tests/fixtures/prusaslicer_plate_klipper_meatpack.bgcode"
            ),
            ascii: include_str!(
                "../../tests/fixtures/prusaslicer_plate_klipper_meatpack.pybgcode.gcode"
            ),
            layout: GcodeLayout {
                compression: Compression::None,
                encoding: GcodeEncoding::MeatPack,
                block_text_bytes: 65535,
            },
            checksum: Checksum::Crc32,
            thumbnails: 0,
        },
    ]
}

#[test]
fn every_fixture_reads_as_prusa_s_decoder_shows_it() {
    for f in fixtures() {
        let b = BinaryGcode::read(f.binary).unwrap();
        assert_eq!(b.checksum, f.checksum);
        assert_eq!(b.thumbnails.len(), f.thumbnails);
        assert_eq!(
            (b.gcode_layout.compression, b.gcode_layout.encoding),
            (f.layout.compression, f.layout.encoding)
        );
        assert_same_text(&b.to_ascii(), f.ascii);
    }
}

/// Panics with the first line where `actual` and `expected` differ.
fn assert_same_text(actual: &str, expected: &str) {
    if actual != expected {
        let k = actual
            .lines()
            .zip(expected.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(actual.lines().count().min(expected.lines().count()));
        panic!(
            "differs at line {}: {:?} vs {:?}",
            k + 1,
            actual.lines().nth(k),
            expected.lines().nth(k)
        );
    }
}

#[test]
fn what_we_write_reads_back_the_same() {
    for f in fixtures() {
        let b = BinaryGcode::read(f.binary).unwrap();
        let bytes = b.to_bytes().unwrap();
        let again = BinaryGcode::read(&bytes).unwrap();
        assert_same_text(&again.to_ascii(), f.ascii);
        assert_eq!(again.thumbnails, b.thumbnails);
        assert_eq!(again.slicer_metadata, b.slicer_metadata);
        assert_eq!(again.checksum, b.checksum);
        assert_eq!(again.gcode_layout.compression, b.gcode_layout.compression);
        assert_eq!(again.gcode_layout.encoding, b.gcode_layout.encoding);
        assert!(again.gcode_layout.block_text_bytes <= b.gcode_layout.block_text_bytes);
    }
}

#[test]
fn the_fixture_s_blocks_are_what_libbgcode_wrote() {
    let b = BinaryGcode::read(fixtures()[0].binary).unwrap();
    assert_eq!(
        b.file_metadata.as_ref().and_then(|m| m.get("Producer")),
        Some("PrusaSlicer 2.5.0")
    );
    assert_eq!(b.slicer_metadata.compression, Compression::Deflate);
    assert_eq!(b.print_metadata.get("filament used [mm]"), Some("1707.54"));
    assert_eq!(
        b.print_metadata
            .get("estimated printing time (normal mode)"),
        Some("52m 12s")
    );
    assert_eq!(b.slicer_metadata.get("layer_height"), Some("0.08"));
}

#[test]
fn damaged_files_are_refused_with_the_place() {
    let good = fixtures()[0].binary;
    let mut crc = good.to_vec();
    crc[5000] ^= 0x40;
    let e = BinaryGcode::read(&crc).unwrap_err().to_string();
    assert!(e.contains("bad CRC32") && e.contains("G-code"), "{e}");
    let e = BinaryGcode::read(&good[..good.len() - 100]).unwrap_err();
    assert!(matches!(e, FormatError::Truncated { .. }), "{e}");
    // The first block (file metadata) with block type 9.
    let mut kind = good.to_vec();
    kind[10] = 9;
    let e = BinaryGcode::read(&kind).unwrap_err().to_string();
    assert!(e.contains("unknown block type 9"), "{e}");
    // A one-line file without checksums: its last block is the G-code, whose parameter
    // (the encoding) sits just before the 6 bytes of text.
    let mut small = BinaryGcode::read(good).unwrap();
    small.checksum = Checksum::None;
    small.gcode = "G1 X1\n".into();
    small.gcode_layout.compression = Compression::None;
    small.gcode_layout.encoding = GcodeEncoding::None;
    let mut bytes = small.to_bytes().unwrap();
    assert!(BinaryGcode::read(&bytes).is_ok());
    let at = bytes.len() - 8;
    bytes[at] = 7;
    let e = BinaryGcode::read(&bytes).unwrap_err().to_string();
    assert!(
        e.contains("(G-code)") && e.contains("unknown encoding 7"),
        "{e}"
    );
}

/// `Code::ALL` lists each enum's variants at the index of their code, so `from_code` reads
/// what the writer's `as u16` writes.
#[test]
fn every_code_reads_back_as_its_variant() {
    fn check<T: Code + PartialEq + std::fmt::Debug>(code_of: impl Fn(T) -> u16) {
        for (i, &v) in T::ALL.iter().enumerate() {
            assert_eq!(usize::from(code_of(v)), i, "{v:?}");
            assert_eq!(T::from_code(code_of(v)), Some(v));
        }
        assert_eq!(T::from_code(T::ALL.len() as u16), None);
    }
    check(|v: Checksum| v as u16);
    check(|v: Compression| v as u16);
    check(|v: GcodeEncoding| v as u16);
    check(|v: ThumbnailFormat| v as u16);
    check(|v: BlockKind| v as u16);
}
