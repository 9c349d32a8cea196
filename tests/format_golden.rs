//! The golden file: checked in, reproducible, and decoded by an independent implementation
//! written here from `docs/FORMAT.md` (its own parser, f64 arithmetic, the floating-point
//! form of the sample-position formula) that must agree with `ReferenceDecoder`.

use ntc_format::{Limits, Material, ReferenceDecoder};
use ntc_tests::{
    GOLDEN_CLAMP_PATH, GOLDEN_DERIVED_PATH, GOLDEN_INT8_PATH, GOLDEN_PATH, RawSection,
    build_container, golden_clamp_material, golden_derived_material, golden_int8_material,
    golden_material, split_sections,
};

/// Largest difference allowed between the f32 reference decoder and the f64 decoder below,
/// on stored values in [0, 1]. f32 rounding over a 32-16-16-6 network gives about 1.5e-7 here.
const TOLERANCE: f64 = 2e-6;

#[test]
fn golden_file_is_reproducible() {
    check_reproducible(GOLDEN_PATH, &golden_material());
}

#[test]
fn golden_clamp_file_is_reproducible() {
    check_reproducible(GOLDEN_CLAMP_PATH, &golden_clamp_material());
}

/// `material` serialises to the file at `path` (rewritten first under `UPDATE_GOLDEN`), and
/// the file reads back as `material`.
#[test]
fn golden_int8_file_is_reproducible() {
    check_reproducible(GOLDEN_INT8_PATH, &golden_int8_material());
}

#[test]
fn golden_int8_file_decodes_as_the_spec_says() {
    let bytes = std::fs::read(GOLDEN_INT8_PATH).expect("golden int8 file");
    assert_eq!(u16::from_le_bytes([bytes[10], bytes[11]]), 1, "format 1.1");
    compare_all_texels(&bytes);
}

#[test]
fn golden_derived_file_is_reproducible() {
    check_reproducible(GOLDEN_DERIVED_PATH, &golden_derived_material());
}

#[test]
fn golden_derived_file_decodes_as_the_spec_says() {
    let bytes = std::fs::read(GOLDEN_DERIVED_PATH).expect("golden derived file");
    assert_eq!(u16::from_le_bytes([bytes[10], bytes[11]]), 2, "format 1.2");
    let (_, _, sections) = split_sections(&bytes);
    let derv = sections
        .iter()
        .find(|s| &s.tag == b"DERV")
        .expect("a DERV section");
    assert_eq!(
        derv.flags, 1,
        "DERV is required: an older reader must refuse the file"
    );
    assert_eq!(derv.payload, [1, 0, 0, 0, 1, 3, 4, 0]);
    compare_all_texels(&bytes);
    // Both branches of the derivation occur: x^2 + y^2 past 1 (z = 0, stored 0.5) and not.
    let material = Material::from_bytes(&bytes, &Limits::default()).unwrap();
    let decoder = ReferenceDecoder::new(&material).unwrap();
    let z: Vec<f32> = (0..material.texture_set.mip_count)
        .flat_map(|m| decoder.decode_mip(m, &Limits::default()).unwrap().data)
        .skip(6)
        .step_by(7)
        .collect();
    assert!(z.contains(&0.5) && z.iter().any(|&v| v > 0.6), "{z:?}");
}

fn check_reproducible(path: &str, material: &Material) {
    let bytes = material.to_bytes().expect("golden material is valid");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(path, &bytes).expect("write golden file");
    }
    let on_disk = std::fs::read(path).unwrap_or_else(|_| {
        panic!("{path} is missing: run `UPDATE_GOLDEN=1 cargo test -p ntc-tests golden`")
    });
    assert!(
        on_disk == bytes,
        "the golden material no longer serialises to {path} ({} vs {} bytes): the \
         writer changed. If the change is intended (and FORMAT.md says so), regenerate with \
         UPDATE_GOLDEN=1",
        bytes.len(),
        on_disk.len()
    );
    let read = Material::from_bytes(&on_disk, &Limits::default()).expect("golden file reads");
    assert_eq!(&read, material);
}

#[test]
fn golden_file_decodes_as_the_spec_says() {
    let bytes = std::fs::read(GOLDEN_PATH).expect("golden file");
    compare_all_texels(&bytes);
}

#[test]
fn golden_file_with_clamp_addressing_decodes_as_the_spec_says() {
    let bytes = std::fs::read(GOLDEN_PATH).expect("golden file");
    let (major, minor, mut sections) = split_sections(&bytes);
    let tset = sections.iter_mut().find(|s| &s.tag == b"TSET").unwrap();
    assert_eq!(tset.payload[9], 0, "golden file is wrap-addressed");
    tset.payload[9] = 1; // addressing: clamp
    let patched = build_container(major, minor, &sections);
    // The checked-in twin is exactly the golden file with that one byte (and its CRC).
    let twin = std::fs::read(GOLDEN_CLAMP_PATH).expect("golden clamp file");
    assert!(
        patched == twin,
        "golden_clamp.ntc is not golden.ntc with clamp addressing"
    );
    compare_all_texels(&twin);
}

fn compare_all_texels(bytes: &[u8]) {
    let spec = SpecDecoder::parse(bytes);
    let material = Material::from_bytes(bytes, &Limits::default()).expect("file reads");
    let decoder = ReferenceDecoder::new(&material).unwrap();
    let mut texel = vec![0.0f32; spec.scale.len() + spec.derived.len()];
    let mut worst = 0.0f64;
    let mut count = 0;
    for mip in 0..spec.mips {
        let (w, h) = ((spec.width >> mip).max(1), (spec.height >> mip).max(1));
        let image = decoder.decode_mip(mip, &Limits::default()).unwrap();
        assert_eq!((image.width, image.height), (w, h));
        for y in 0..h {
            for x in 0..w {
                let expected = spec.decode(mip, x, y);
                decoder.decode_texel(mip, x, y, &mut texel);
                assert_eq!(image.texel(x, y), &texel[..], "decode_mip == decode_texel");
                assert_eq!(expected.len(), texel.len());
                for (c, (&got, &want)) in texel.iter().zip(&expected).enumerate() {
                    let err = (f64::from(got) - want).abs();
                    // A derived z is sqrt(s): an error d in s (at most 8 TOLERANCE from
                    // x and y) moves it by at most min(sqrt(d), d / z), halved by its mapping.
                    let tolerance = if c < spec.scale.len() {
                        worst = worst.max(err);
                        TOLERANCE
                    } else {
                        let (d, z) = (8.0 * TOLERANCE, 2.0 * want - 1.0);
                        TOLERANCE + 0.5 * d.sqrt().min(d / z.max(1e-12))
                    };
                    assert!(
                        err <= tolerance,
                        "mip {mip} texel ({x}, {y}) channel {c}: reference decoder {got}, \
                         spec {want}, |diff| {err:e} > {tolerance:e}"
                    );
                }
                count += 1;
            }
        }
    }
    // 13x7 + 6x3 + 3x1 + 1x1 texels; and the decoded values are not degenerate.
    assert_eq!(count, 91 + 18 + 3 + 1);
    let all: Vec<f32> = (0..spec.mips)
        .flat_map(|m| decoder.decode_mip(m, &Limits::default()).unwrap().data)
        .collect();
    let distinct = {
        let mut v: Vec<u32> = all.iter().map(|f| f.to_bits()).collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    };
    assert!(
        distinct > all.len() / 2,
        "golden decode is degenerate: {distinct} distinct values"
    );
    let clamped = all.iter().filter(|&&v| v == 0.0 || v == 1.0).count();
    assert!(
        clamped < all.len() / 10,
        "{clamped} of {} values clamped",
        all.len()
    );
    eprintln!("golden: {count} texels, worst |reference - spec| = {worst:e}");
}

/// A second, plain decoder, written from `docs/FORMAT.md` without using `ntc-format`.
struct SpecDecoder {
    width: u32,
    height: u32,
    mips: u32,
    clamp: bool,
    /// The network channels' mappings.
    scale: Vec<f64>,
    offset: Vec<f64>,
    /// Derived channels (1.2), after the network's: (x, y, scale, offset) of each.
    derived: Vec<(usize, usize, f64, f64)>,
    /// (first mip, last mip, [g0, g1]) per level.
    levels: Vec<(u32, u32, [SpecGrid; 2])>,
    layers: Vec<SpecLayer>,
}

/// (inputs, outputs, hardGELU?, weights, biases, int8 quantization).
type SpecLayer = (usize, usize, bool, Vec<f64>, Vec<f64>, Option<SpecInt8>);

/// An int8 layer's input scale and offset, its row scales and how many of its last inputs
/// stay f32 (§4.1, §6.4).
struct SpecInt8 {
    scale: f64,
    offset: f64,
    row_scales: Vec<f64>,
    floats: usize,
}

struct SpecGrid {
    w: u32,
    h: u32,
    ch: u32,
    values: Vec<f64>,
}

struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        a
    }
    fn u8(&mut self) -> u8 {
        self.take(1)[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take(2).try_into().unwrap())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn f32(&mut self) -> f64 {
        f64::from(f32::from_le_bytes(self.take(4).try_into().unwrap()))
    }
    fn string(&mut self) {
        let n = self.u16() as usize;
        self.take(n);
    }
}

/// IEEE binary16 to f64, by the definition.
fn f16_to_f64(bits: u16) -> f64 {
    let sign = if bits >> 15 == 1 { -1.0 } else { 1.0 };
    let exp = i32::from((bits >> 10) & 0x1f);
    let mant = f64::from(bits & 0x3ff);
    assert!(exp != 31, "non-finite weight in golden file");
    if exp == 0 {
        sign * mant * 2f64.powi(-24)
    } else {
        sign * (1.0 + mant / 1024.0) * 2f64.powi(exp - 15)
    }
}

impl SpecDecoder {
    fn parse(bytes: &[u8]) -> SpecDecoder {
        let (major, _, sections) = split_sections(bytes);
        assert_eq!(major, 1);
        let find = |tag: &[u8; 4]| -> &RawSection {
            sections
                .iter()
                .find(|s| &s.tag == tag)
                .expect("section present")
        };

        let mut t = Bytes(&find(b"TSET").payload);
        let (width, height) = (t.u32(), t.u32());
        let mips = u32::from(t.u8());
        let clamp = t.u8() == 1;
        let (channels, sources) = (t.u8(), t.u8());
        for _ in 0..sources {
            t.string();
            t.take(4);
        }
        let (mut scale, mut offset) = (Vec::new(), Vec::new());
        for _ in 0..channels {
            t.string();
            t.take(4);
            scale.push(t.f32());
            offset.push(t.f32());
        }
        // DERV (1.2): the last D channels are derived; the network outputs the others.
        let mut derived = Vec::new();
        if let Some(d) = sections.iter().find(|s| &s.tag == b"DERV") {
            let mut d = Bytes(&d.payload);
            let count = usize::from(d.u8());
            d.take(3);
            let first = scale.len() - count;
            for k in 0..count {
                assert_eq!(d.u8(), 1, "unit-normal z");
                let (x, y) = (usize::from(d.u8()), usize::from(d.u8()));
                d.take(1);
                derived.push((x, y, scale[first + k], offset[first + k]));
            }
            scale.truncate(first);
            offset.truncate(first);
        }

        let mut l = Bytes(&find(b"LATN").payload);
        assert_eq!(l.u8(), 1, "two-grid layout");
        let level_count = l.u8();
        l.take(2);
        let mut headers = Vec::new();
        for _ in 0..level_count {
            let (first, last) = (u32::from(l.u8()), u32::from(l.u8()));
            l.take(2);
            let mut g = || {
                let (w, h) = (l.u32(), l.u32());
                let (ch, bits) = (u32::from(l.u8()), u32::from(l.u8()));
                l.take(2);
                (w, h, ch, bits)
            };
            let grids = [g(), g()];
            headers.push((first, last, grids));
        }
        let mut levels = Vec::new();
        for (first, last, grids) in headers {
            let grids = grids.map(|(w, h, ch, bits)| {
                let count = (w * h * ch) as usize;
                let bytes = (count * bits as usize).div_ceil(8).div_ceil(4) * 4;
                let data = l.take(bytes);
                let n = 1u32 << bits;
                let values = (0..count)
                    .map(|i| {
                        let bit = i * bits as usize;
                        let code = (u32::from(data[bit / 8]) >> (bit % 8)) & (n - 1);
                        (f64::from(code) - f64::from(n / 2 - 1)) / f64::from(n)
                    })
                    .collect();
                SpecGrid { w, h, ch, values }
            });
            levels.push((first, last, grids));
        }
        assert!(l.0.is_empty());

        let mut n = Bytes(&find(b"MLPW").payload);
        assert_eq!(n.u8(), 1, "MLP");
        let precision = n.u8();
        let count = n.u8();
        n.take(1);
        let shapes: Vec<_> = (0..count)
            .map(|_| {
                let (i, o, act) = (n.u16() as usize, n.u16() as usize, n.u8());
                // int8 (1.1): the number of last inputs that stay f32; reserved (0) otherwise.
                let floats = n.u8() as usize;
                n.take(2);
                (i, o, act == 1, floats)
            })
            .collect();
        let value = |n: &mut Bytes<'_>| match precision {
            1 => f16_to_f64(n.u16()),
            2 => n.f32(),
            p => panic!("precision {p}"),
        };
        assert!((1..=3).contains(&precision), "precision {precision}");
        let layers = shapes
            .into_iter()
            .map(|(i, o, gelu, floats)| {
                if precision == 3 {
                    // int8: input scale (f32), input offset (i8) and 3 reserved bytes, the
                    // i8 weights of the integer inputs (row-major), the f32 weights of the
                    // float inputs (row-major), then f32 row scales and f32 biases.
                    let scale = n.f32();
                    let offset = f64::from(n.u8() as i8);
                    assert_eq!(n.take(3), [0, 0, 0]);
                    let ints: Vec<f64> = (0..(i - floats) * o)
                        .map(|_| f64::from(n.u8() as i8))
                        .collect();
                    let fl: Vec<f64> = (0..floats * o).map(|_| n.f32()).collect();
                    let w = (0..o)
                        .flat_map(|r| {
                            let a = &ints[r * (i - floats)..(r + 1) * (i - floats)];
                            a.iter()
                                .chain(&fl[r * floats..(r + 1) * floats])
                                .copied()
                                .collect::<Vec<_>>()
                        })
                        .collect();
                    let row_scales = (0..o).map(|_| n.f32()).collect();
                    let b = (0..o).map(|_| n.f32()).collect();
                    let q = SpecInt8 {
                        scale,
                        offset,
                        row_scales,
                        floats,
                    };
                    return (i, o, gelu, w, b, Some(q));
                }
                let w = (0..i * o).map(|_| value(&mut n)).collect();
                let b = (0..o).map(|_| value(&mut n)).collect();
                (i, o, gelu, w, b, None)
            })
            .collect();
        assert!(n.0.is_empty());
        SpecDecoder {
            width,
            height,
            mips,
            clamp,
            scale,
            offset,
            derived,
            levels,
            layers,
        }
    }

    /// Cells around texel `x` of an `extent`-texel mip on a `g`-cell grid, and the weight of
    /// the second, from the real-number formula of FORMAT.md §6.2.
    fn axis(&self, x: u32, extent: u32, g: u32) -> (usize, usize, f64) {
        let s = (f64::from(x) + 0.5) * f64::from(g) / f64::from(extent) - 0.5;
        let i0 = s.floor();
        let f = s - i0;
        let g = i64::from(g);
        let fix = |i: i64| {
            if self.clamp {
                i.clamp(0, g - 1) as usize
            } else {
                i.rem_euclid(g) as usize
            }
        };
        (fix(i0 as i64), fix(i0 as i64 + 1), f)
    }

    fn decode(&self, mip: u32, x: u32, y: u32) -> Vec<f64> {
        let (w, h) = ((self.width >> mip).max(1), (self.height >> mip).max(1));
        let (_, _, [g0, g1]) = self
            .levels
            .iter()
            .find(|(first, last, _)| (*first..=*last).contains(&mip))
            .expect("a level for every mip");
        let value = |g: &SpecGrid, cx: usize, cy: usize, c: usize| {
            g.values[(cy * g.w as usize + cx) * g.ch as usize + c]
        };
        let mut input = Vec::new();
        let (x0, x1, _) = self.axis(x, w, g0.w);
        let (y0, y1, _) = self.axis(y, h, g0.h);
        for (cx, cy) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
            for c in 0..g0.ch as usize {
                input.push(value(g0, cx, cy, c));
            }
        }
        let (x0, x1, fx) = self.axis(x, w, g1.w);
        let (y0, y1, fy) = self.axis(y, h, g1.h);
        for c in 0..g1.ch as usize {
            let top = value(g1, x0, y0, c) * (1.0 - fx) + value(g1, x1, y0, c) * fx;
            let bottom = value(g1, x0, y1, c) * (1.0 - fx) + value(g1, x1, y1, c) * fx;
            input.push(top * (1.0 - fy) + bottom * fy);
        }
        let tri = |s: f64| (4.0 * (s - s.floor()) - 2.0).abs() - 1.0;
        for p in [x, y] {
            for period in [8u32, 4, 2] {
                let s = (f64::from(p % period) + 0.5) / f64::from(period);
                input.push(tri(s));
                input.push(tri(s + 0.25));
            }
        }
        input.push(if self.mips > 1 {
            f64::from(mip) / f64::from(self.mips - 1)
        } else {
            0.0
        });

        let mut a = input;
        for (inputs, outputs, gelu, weights, biases, int8) in &self.layers {
            assert_eq!(a.len(), *inputs);
            // int8: each input becomes clamp(round(x * scale) + offset, -127, 127) (ties to
            // even), entering the integer sum as that less the offset.
            // The float inputs keep their values.
            let n_int = inputs - int8.as_ref().map_or(0, |q| q.floats);
            if let Some(q) = int8 {
                for x in &mut a[..n_int] {
                    *x = ((*x * q.scale).round_ties_even() + q.offset).clamp(-127.0, 127.0)
                        - q.offset;
                }
            }
            a = (0..*outputs)
                .map(|o| {
                    let dot = |range: std::ops::Range<usize>| {
                        range.map(|i| weights[o * inputs + i] * a[i]).sum::<f64>()
                    };
                    let z = match int8 {
                        Some(q) => {
                            dot(0..n_int) * q.row_scales[o] + (biases[o] + dot(n_int..*inputs))
                        }
                        None => biases[o] + dot(0..*inputs),
                    };
                    if !gelu {
                        z
                    } else if z < -1.5 {
                        0.0
                    } else if z > 1.5 {
                        z
                    } else {
                        z / 3.0 * (z + 1.5)
                    }
                })
                .collect();
        }
        let mut out: Vec<f64> = a
            .iter()
            .enumerate()
            .map(|(c, y)| (self.scale[c] * y + self.offset[c]).clamp(0.0, 1.0))
            .collect();
        // Derived: the unit-normal z of two stored values mapped back to [-1, 1].
        for &(x, y, scale, offset) in &self.derived {
            let (u, w) = (2.0 * out[x] - 1.0, 2.0 * out[y] - 1.0);
            let z = (1.0 - u * u - w * w).max(0.0).sqrt();
            out.push((scale * z + offset).clamp(0.0, 1.0));
        }
        out
    }
}

/// The payload lengths of `docs/FORMAT.md` §3 and §4, on the golden file: LATN is
/// `4 + 28 L + sum of padded grids`, MLPW `4 + 8 count + (weights + biases) x value size`.
#[test]
fn payload_lengths_follow_the_formulas_of_the_page() {
    let m = golden_material();
    let (_, _, sections) = split_sections(&std::fs::read(GOLDEN_PATH).unwrap());
    let len = |tag: &[u8; 4]| {
        sections
            .iter()
            .find(|s| &s.tag == tag)
            .unwrap()
            .payload
            .len()
    };
    let padded = |g: &ntc_format::Grid| (g.len() * u64::from(g.bits)).div_ceil(8).div_ceil(4) * 4;
    let levels = &m.latents.levels;
    let grids: u64 = levels.iter().map(|l| padded(&l.g0) + padded(&l.g1)).sum();
    assert_eq!(grids, 28 + 12 + 8 + 4);
    assert_eq!(len(b"LATN") as u64, 4 + 28 * levels.len() as u64 + grids);
    let layers = &m.network.layers;
    let values: u64 = layers
        .iter()
        .map(|l| u64::from(l.inputs) * u64::from(l.outputs) + u64::from(l.outputs))
        .sum();
    assert_eq!(
        len(b"MLPW") as u64,
        4 + 8 * layers.len() as u64 + values * 2
    );
}
