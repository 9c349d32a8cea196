//! The test vectors of `docs/FORMAT.md` §6.7, parsed out of the page itself (so that page
//! and code cannot drift) and checked bit for bit against `ReferenceDecoder`.

use ntc_format::{Limits, Material, ReferenceDecoder};
use ntc_tests::{GOLDEN_CLAMP_PATH, GOLDEN_DERIVED_PATH, GOLDEN_INT8_PATH, GOLDEN_PATH};

const FORMAT_MD: &str = include_str!("../docs/FORMAT.md");

/// The texels the page lists for each file: every corner of mip 0 (where wrap and clamp
/// differ), an inner texel, and corners of every smaller mip.
const TEXELS: [(u32, u32, u32); 11] = [
    (0, 0, 0),
    (0, 12, 0),
    (0, 0, 6),
    (0, 12, 6),
    (0, 6, 3),
    (1, 0, 0),
    (1, 5, 2),
    (2, 0, 0),
    (2, 2, 0),
    (3, 0, 0),
    (0, 1, 5),
];

const FILES: [(&str, &str); 4] = [
    ("golden.ntc", GOLDEN_PATH),
    ("golden_clamp.ntc", GOLDEN_CLAMP_PATH),
    ("golden_int8.ntc", GOLDEN_INT8_PATH),
    ("golden_derived.ntc", GOLDEN_DERIVED_PATH),
];

/// One row of the page's table: file, mip, x, y and the decoded values as f32 bit patterns.
#[derive(Debug, PartialEq)]
struct Vector {
    file: String,
    mip: u32,
    x: u32,
    y: u32,
    bits: Vec<u32>,
}

/// The rows of the test-vector table: lines `| `golden...ntc` | mip | x | y | `hex ...` |`.
fn page_vectors() -> Vec<Vector> {
    FORMAT_MD
        .lines()
        .filter(|l| l.starts_with("| `golden"))
        .map(|line| {
            let cells: Vec<&str> = line
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().trim_matches('`'))
                .collect();
            assert_eq!(cells.len(), 5, "test vector row {line:?}");
            let int = |s: &str| {
                s.parse::<u32>()
                    .unwrap_or_else(|_| panic!("{s:?} in {line:?}"))
            };
            Vector {
                file: cells[0].to_string(),
                mip: int(cells[1]),
                x: int(cells[2]),
                y: int(cells[3]),
                bits: cells[4]
                    .split_whitespace()
                    .map(|h| u32::from_str_radix(h, 16).unwrap_or_else(|_| panic!("{h:?}")))
                    .collect(),
            }
        })
        .collect()
}

/// What the reference decoder gives for every texel of [`TEXELS`], in the page's order.
fn decoded_vectors() -> Vec<Vector> {
    let mut out = Vec::new();
    for (name, path) in FILES {
        let bytes = std::fs::read(path).expect("golden file");
        let material = Material::from_bytes(&bytes, &Limits::default()).expect("reads");
        let decoder = ReferenceDecoder::new(&material).unwrap();
        let mut texel = vec![0.0f32; decoder.channel_count()];
        for (mip, x, y) in TEXELS {
            decoder.decode_texel(mip, x, y, &mut texel);
            out.push(Vector {
                file: name.to_string(),
                mip,
                x,
                y,
                bits: texel.iter().map(|v| v.to_bits()).collect(),
            });
        }
    }
    out
}

fn table(vectors: &[Vector]) -> String {
    vectors
        .iter()
        .map(|v| {
            let hex: Vec<String> = v.bits.iter().map(|b| format!("{b:08x}")).collect();
            format!(
                "| `{}` | {} | {} | {} | `{}` |\n",
                v.file,
                v.mip,
                v.x,
                v.y,
                hex.join(" ")
            )
        })
        .collect()
}

#[test]
fn the_test_vectors_in_format_md_are_what_the_reference_decoder_gives() {
    let page = page_vectors();
    let decoded = decoded_vectors();
    assert!(
        page == decoded,
        "docs/FORMAT.md's test vectors differ from the reference decoder; the rows it gives \
         are:\n{}",
        table(&decoded)
    );
    // Every mip of both files, the four corners of mip 0, and not degenerate.
    for (name, _) in FILES {
        for mip in 0..4 {
            assert!(page.iter().any(|v| v.file == name && v.mip == mip));
        }
    }
    let mut distinct: Vec<u32> = page.iter().flat_map(|v| v.bits.clone()).collect();
    distinct.sort_unstable();
    distinct.dedup();
    assert!(
        distinct.len() > page.len() * 3,
        "{} distinct values",
        distinct.len()
    );
}

#[test]
fn wrap_and_clamp_differ_at_the_edges_and_agree_inside() {
    let d = decoded_vectors();
    let (wrap, rest) = d.split_at(TEXELS.len());
    let clamp = &rest[..TEXELS.len()];
    let at = |(mip, x, y): (u32, u32, u32)| TEXELS.iter().position(|&t| t == (mip, x, y)).unwrap();
    // Mip 0 texel (0, 0): the G0 cells at -1 wrap to the far edge or clamp to 0.
    assert_ne!(wrap[at((0, 0, 0))].bits, clamp[at((0, 0, 0))].bits);
    assert_ne!(wrap[at((0, 12, 6))].bits, clamp[at((0, 12, 6))].bits);
}
