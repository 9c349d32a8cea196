//! The shape of a model (grid resolutions, channels, bit depths, hidden layers) and where
//! its feature levels sit in the mip chain (the paper's Table 1).

use anyhow::{Result, ensure};

/// The shape of a compressed material: grid resolutions, channels and bit depths.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shape {
    /// G0 of level 0 is the texture size divided by `2^g0_shift` (2: W/4, 1: W/2).
    pub g0_shift: u32,
    /// Channels per G0 cell.
    pub c0: u32,
    /// Bits per G0 value.
    pub b0: u8,
    /// Channels per G1 cell.
    pub c1: u32,
    /// Bits per G1 value.
    pub b1: u8,
    /// Hidden layer widths of the MLP.
    pub hidden: Vec<usize>,
}

impl Shape {
    /// Checks that a material of this shape runs everywhere: the format stores it and the
    /// GPU decoder (`ntc-wgpu`) runs it (at most [`ntc_format::MAX_GPU_LAYERS`] layers of
    /// at most [`ntc_format::MAX_GPU_LAYER_WIDTH`] inputs and outputs).
    ///
    /// # Errors
    /// Naming the option that breaks a limit.
    pub fn check(&self) -> Result<()> {
        let width = ntc_format::MAX_GPU_LAYER_WIDTH as usize;
        let layers = ntc_format::MAX_GPU_LAYERS.min(ntc_format::MAX_LAYERS);
        let h = &self.hidden;
        ensure!(
            !h.is_empty() && h.len() < layers && h.iter().all(|&w| (1..=width).contains(&w)),
            "--hidden takes 1 to {} widths of 1..={width} (the GPU decoder's limits)",
            layers - 1
        );
        let inputs = ntc_format::input_len(self.c0, self.c1);
        ensure!(
            inputs as usize <= width,
            "c0 = {} and c1 = {} give {inputs} network inputs (4 c0 + c1 + 13); the GPU decoder runs at most {width}",
            self.c0,
            self.c1
        );
        Ok(())
    }
}

/// One feature level's placement: mips predicted and grid sizes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LevelLayout {
    /// First mip.
    pub first_mip: u32,
    /// Last mip (inclusive).
    pub last_mip: u32,
    /// G0 size.
    pub g0: (u32, u32),
    /// G1 size (half of G0).
    pub g1: (u32, u32),
}

/// The feature levels for a `width x height` set with `mip_count` mips: level `j` has G0 at
/// the texture size over `2^(g0_shift + 2j)`, G1 at half that, and predicts the mips whose
/// size is G0's or half of it; level 0 also takes all finer mips, and the last level all
/// coarser ones once a further level's G0 would be under 2 cells. For a 1024^2 set at
/// `g0_shift = 2` this is the paper's Table 1 (256/128 -> mips 0-3, 64/32 -> 4-5,
/// 16/8 -> 6-7, 4/2 -> 8-10).
pub fn level_layout(width: u32, height: u32, mip_count: u32, g0_shift: u32) -> Vec<LevelLayout> {
    let size = |shift: u32| {
        let s = shift.min(31);
        ((width >> s).max(1), (height >> s).max(1))
    };
    let longest = width.max(height);
    let mut levels = Vec::new();
    let mut first = 0;
    let mut shift = g0_shift;
    loop {
        let mut last = (shift + 1).min(mip_count - 1).max(first);
        let next = shift + 2;
        let end = last + 1 >= mip_count || (longest >> next.min(31)) < 2;
        if end {
            last = mip_count - 1;
        }
        levels.push(LevelLayout {
            first_mip: first,
            last_mip: last,
            g0: size(shift),
            g1: size(shift + 1),
        });
        if end {
            return levels;
        }
        first = last + 1;
        shift = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_of_the_paper() {
        let l = level_layout(1024, 1024, 11, 2);
        let got: Vec<_> = l
            .iter()
            .map(|l| (l.g0.0, l.g1.0, l.first_mip, l.last_mip))
            .collect();
        assert_eq!(
            got,
            vec![
                (256, 128, 0, 3),
                (64, 32, 4, 5),
                (16, 8, 6, 7),
                (4, 2, 8, 10)
            ]
        );
    }

    #[test]
    fn layouts_cover_every_mip_once() {
        for (w, h) in [
            (1024, 512),
            (13, 7),
            (1, 1),
            (2048, 2048),
            (3000, 17),
            (4, 4096),
        ] {
            for shift in [1, 2] {
                let m = ntc_format::full_mip_count(w, h);
                let l = level_layout(w, h, m, shift);
                assert_eq!(l[0].first_mip, 0);
                assert_eq!(l.last().unwrap().last_mip, m - 1);
                for pair in l.windows(2) {
                    assert_eq!(pair[1].first_mip, pair[0].last_mip + 1, "{w}x{h}");
                }
            }
        }
    }
}
