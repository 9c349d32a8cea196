//! Intel AMX from stable Rust: detection with the Linux permission request, the tile
//! configuration, and the `asm!` blocks the bf16 products and the peak loop run.
//!
//! Facts this relies on (found on the Sapphire Rapids guest that `docs/results/README.md`
//! names): `tdpbf16ps` and the tile loads assemble in stable `asm!` without target
//! features; the tile registers can only be clobbers, so each block loads, multiplies and stores within one `asm!`; without the
//! `ARCH_REQ_XCOMP_PERM` permission the first tile-data instruction raises SIGILL; a tile
//! load's memory operand must name its stride register (`[base + stride*1]`).

use std::sync::OnceLock;

/// Whether this CPU has AMX-BF16 and the OS lets this process use it: CPUID (amx-tile,
/// amx-bf16), XCR0 (the OS saves the tile state) and, on Linux, the per-process permission
/// to use tile data, asked for once. `false` everywhere else, so the caller falls back.
pub(crate) fn usable() -> bool {
    static USABLE: OnceLock<bool> = OnceLock::new();
    *USABLE.get_or_init(detect)
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> bool {
    use std::arch::x86_64::{__cpuid, __cpuid_count, _xgetbv};
    let leaf7 = __cpuid_count(7, 0);
    let (amx_bf16, amx_tile) = (leaf7.edx >> 22 & 1 == 1, leaf7.edx >> 24 & 1 == 1);
    let osxsave = __cpuid(1).ecx >> 27 & 1 == 1;
    if !(amx_bf16 && amx_tile && osxsave) {
        return false;
    }
    // SAFETY: OSXSAVE is set, so XGETBV is available.
    let xcr0 = unsafe { _xgetbv(0) };
    if xcr0 >> 17 & 0b11 != 0b11 {
        return false;
    }
    // arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA): per process, inherited by
    // threads; refused (e.g. ENOSPC with a small sigaltstack) means no AMX.
    let ret: i64;
    // SAFETY: a plain Linux system call with integer arguments; it touches no memory of ours.
    unsafe {
        std::arch::asm!(
            "syscall",
            inlateout("rax") 158i64 => ret,
            in("rdi") 0x1023u64,
            in("rsi") 18u64,
            lateout("rcx") _,
            lateout("r11") _,
            options(nostack),
        );
    }
    ret == 0
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> bool {
    false
}

/// The 64-byte tile configuration (palette 1).
#[repr(C, align(64))]
struct TileConfig {
    palette: u8,
    start_row: u8,
    reserved: [u8; 14],
    colsb: [u16; 16],
    rows: [u8; 16],
}

/// Every tile register 16 rows of 64 bytes: C (f32 16 x 16), A (bf16 16 x 32) and B (VNNI
/// 16 pair rows x 16 columns) all have that shape.
static CONFIG: TileConfig = TileConfig {
    palette: 1,
    start_row: 0,
    reserved: [0; 14],
    colsb: [64, 64, 64, 64, 64, 64, 64, 64, 0, 0, 0, 0, 0, 0, 0, 0],
    rows: [16, 16, 16, 16, 16, 16, 16, 16, 0, 0, 0, 0, 0, 0, 0, 0],
};

/// Loads the tile configuration on this thread (it also zeroes the tiles).
///
/// # Safety
/// [`usable`] returned true.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn configure() {
    // SAFETY: the configuration is valid and AMX is usable (the caller's promise).
    unsafe {
        std::arch::asm!("ldtilecfg [{}]", in(reg) &CONFIG, options(nostack, readonly));
    }
}

/// Releases the tile state (cheaper context switches).
///
/// # Safety
/// As [`configure`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn release() {
    // SAFETY: as above.
    unsafe { std::arch::asm!("tilerelease", options(nostack, nomem)) };
}

/// `C[16 x 16] += sum over ksteps of A[16 x 32] . B[32 x 16]`: C f32 at `c` (row stride `sc`
/// bytes), A bf16 row-major at `a` (stride `sa`, advancing 64 bytes a step), B VNNI at `b`
/// (stride `sb`, advancing 16 rows a step).
///
/// # Safety
/// [`configure`] ran on this thread; every tile row read or written lies in its buffer;
/// `ksteps >= 1`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn tile_product(
    c: *mut f32,
    sc: usize,
    a: *const u16,
    sa: usize,
    b: *const u16,
    sb: usize,
    ksteps: usize,
) {
    // SAFETY: as the caller guarantees; the tiles are clobbers of this one block.
    unsafe {
        std::arch::asm!(
            "tileloadd tmm0, [{c} + {sc}*1]",
            "2:",
            "tileloadd tmm1, [{a} + {sa}*1]",
            "tileloadd tmm2, [{b} + {sb}*1]",
            "tdpbf16ps tmm0, tmm1, tmm2",
            "add {a}, 64",
            "add {b}, {bstep}",
            "dec {k}",
            "jnz 2b",
            "tilestored [{c} + {sc}*1], tmm0",
            c = in(reg) c,
            sc = in(reg) sc,
            a = inout(reg) a => _,
            sa = in(reg) sa,
            b = inout(reg) b => _,
            sb = in(reg) sb,
            bstep = in(reg) 16 * sb,
            k = inout(reg) ksteps => _,
            out("tmm0") _,
            out("tmm1") _,
            out("tmm2") _,
            options(nostack),
        );
    }
}

/// [`tile_product`] on a 2 x 2 block of tiles (32 x 32 outputs): four independent
/// accumulators, so the matrix unit overlaps them; each A and B tile loaded serves two.
///
/// # Safety
/// As [`tile_product`], for the 32 rows of A from `a` and the 32 columns of B from `b`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn tile_product_2x2(
    c: *mut f32,
    sc: usize,
    a: *const u16,
    sa: usize,
    b: *const u16,
    sb: usize,
    ksteps: usize,
) {
    // SAFETY: as the caller guarantees; the tiles are clobbers of this one block.
    unsafe {
        std::arch::asm!(
            "tileloadd tmm0, [{c} + {sc}*1]",
            "tileloadd tmm1, [{c} + {sc}*1 + 64]",
            "tileloadd tmm2, [{c3} + {sc}*1]",
            "tileloadd tmm3, [{c3} + {sc}*1 + 64]",
            "2:",
            "tileloadd tmm4, [{a} + {sa}*1]",
            "tileloadd tmm5, [{a2} + {sa}*1]",
            "tileloadd tmm6, [{b} + {sb}*1]",
            "tileloadd tmm7, [{b} + {sb}*1 + 64]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm1, tmm4, tmm7",
            "tdpbf16ps tmm2, tmm5, tmm6",
            "tdpbf16ps tmm3, tmm5, tmm7",
            "add {a}, 64",
            "add {a2}, 64",
            "add {b}, {bstep}",
            "dec {k}",
            "jnz 2b",
            "tilestored [{c} + {sc}*1], tmm0",
            "tilestored [{c} + {sc}*1 + 64], tmm1",
            "tilestored [{c3} + {sc}*1], tmm2",
            "tilestored [{c3} + {sc}*1 + 64], tmm3",
            c = in(reg) c,
            c3 = in(reg) c.cast::<u8>().add(16 * sc),
            sc = in(reg) sc,
            a = inout(reg) a => _,
            a2 = inout(reg) a.cast::<u8>().add(16 * sa) => _,
            sa = in(reg) sa,
            b = inout(reg) b => _,
            sb = in(reg) sb,
            bstep = in(reg) 16 * sb,
            k = inout(reg) ksteps => _,
            out("tmm0") _,
            out("tmm1") _,
            out("tmm2") _,
            out("tmm3") _,
            out("tmm4") _,
            out("tmm5") _,
            out("tmm6") _,
            out("tmm7") _,
            options(nostack),
        );
    }
}

/// Where a tile product's accumulators start (see [`gemm`]).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Start {
    /// From zero.
    Zero,
    /// From what the output holds.
    Accumulate,
}

/// 32 zero floats: the rows `Start::Zero` loads (with stride 0).
#[repr(C, align(64))]
struct Zeros([f32; 32]);
static ZEROS: Zeros = Zeros([0.0; 32]);

/// `C = A B` or `C += A B` over `row_tiles x col_tiles` tiles of 16 x 16 f32: 2 x 2 blocks where
/// they fit, single tiles at the edges. Strides in bytes: `sc` of C (f32, rows 64-byte
/// aligned for speed), `sa` of A (bf16 row-major, advancing 64 bytes a step of 32), `sb` of
/// B (VNNI pair rows, 16 of them a step); `ksteps` steps of 32 along the reduction.
///
/// # Safety
/// [`configure`] ran on this thread; every row read or written lies in its buffer
/// (`row_tiles * 16` rows of C and A, `ksteps * 16` pair rows of B, `col_tiles * 16`
/// columns of C and B); `ksteps >= 1`.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) unsafe fn gemm(
    start: Start,
    c: *mut f32,
    sc: usize,
    a: *const u16,
    sa: usize,
    b: *const u16,
    sb: usize,
    row_tiles: usize,
    col_tiles: usize,
    ksteps: usize,
) {
    // SAFETY: every pointer formed lies inside the buffers the caller vouches for.
    unsafe {
        for rt in (0..row_tiles).step_by(2) {
            for ct in (0..col_tiles).step_by(2) {
                let co = c.byte_add(rt * 16 * sc + ct * 64);
                let (ci, sci) = match start {
                    Start::Zero => (ZEROS.0.as_ptr(), 0),
                    Start::Accumulate => (co.cast_const(), sc),
                };
                let ap = a.byte_add(rt * 16 * sa);
                let bp = b.add(ct * 32);
                if rt + 1 < row_tiles && ct + 1 < col_tiles {
                    tile_mm_2x2(ci, sci, co, sc, ap, sa, bp, sb, ksteps);
                    continue;
                }
                for (dr, dc) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    if rt + dr < row_tiles && ct + dc < col_tiles {
                        tile_mm(
                            ci.byte_add(dr * 16 * sci + dc * 64),
                            sci,
                            co.byte_add(dr * 16 * sc + dc * 64),
                            sc,
                            ap.byte_add(dr * 16 * sa),
                            sa,
                            bp.add(dc * 32),
                            sb,
                            ksteps,
                        );
                    }
                }
            }
        }
    }
}

/// One tile: `C = Cin + sum over ksteps of A[16 x 32] B[32 x 16]`, Cin read with stride
/// `sci` (0: one row for all) and C written with stride `sco`.
///
/// # Safety
/// As [`gemm`].
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn tile_mm(
    cin: *const f32,
    sci: usize,
    cout: *mut f32,
    sco: usize,
    a: *const u16,
    sa: usize,
    b: *const u16,
    sb: usize,
    ksteps: usize,
) {
    // SAFETY: as the caller guarantees; the tiles are clobbers of this one block.
    unsafe {
        std::arch::asm!(
            "tileloadd tmm0, [{ci} + {sci}*1]",
            "2:",
            "tileloadd tmm1, [{a} + {sa}*1]",
            "tileloadd tmm2, [{b} + {sb}*1]",
            "tdpbf16ps tmm0, tmm1, tmm2",
            "add {a}, 64",
            "lea {b}, [{b} + {sb}*8]",
            "lea {b}, [{b} + {sb}*8]",
            "dec {k}",
            "jnz 2b",
            "tilestored [{co} + {sco}*1], tmm0",
            ci = in(reg) cin,
            sci = in(reg) sci,
            co = in(reg) cout,
            sco = in(reg) sco,
            a = inout(reg) a => _,
            sa = in(reg) sa,
            b = inout(reg) b => _,
            sb = in(reg) sb,
            k = inout(reg) ksteps => _,
            out("tmm0") _,
            out("tmm1") _,
            out("tmm2") _,
            options(nostack),
        );
    }
}

/// [`tile_mm`] on a 2 x 2 block of tiles (32 x 32 outputs): four accumulators, each A and
/// B tile loaded serving two.
///
/// # Safety
/// As [`gemm`].
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn tile_mm_2x2(
    cin: *const f32,
    sci: usize,
    cout: *mut f32,
    sco: usize,
    a: *const u16,
    sa: usize,
    b: *const u16,
    sb: usize,
    ksteps: usize,
) {
    // SAFETY: as the caller guarantees; the tiles are clobbers of this one block.
    unsafe {
        std::arch::asm!(
            "tileloadd tmm0, [{ci} + {sci}*1]",
            "tileloadd tmm1, [{ci} + {sci}*1 + 64]",
            "lea {ci}, [{ci} + {sci}*8]",
            "lea {ci}, [{ci} + {sci}*8]",
            "tileloadd tmm2, [{ci} + {sci}*1]",
            "tileloadd tmm3, [{ci} + {sci}*1 + 64]",
            "lea {a2}, [{a} + {sa}*8]",
            "lea {a2}, [{a2} + {sa}*8]",
            "2:",
            "tileloadd tmm4, [{a} + {sa}*1]",
            "tileloadd tmm5, [{a2} + {sa}*1]",
            "tileloadd tmm6, [{b} + {sb}*1]",
            "tileloadd tmm7, [{b} + {sb}*1 + 64]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm1, tmm4, tmm7",
            "tdpbf16ps tmm2, tmm5, tmm6",
            "tdpbf16ps tmm3, tmm5, tmm7",
            "add {a}, 64",
            "add {a2}, 64",
            "lea {b}, [{b} + {sb}*8]",
            "lea {b}, [{b} + {sb}*8]",
            "dec {k}",
            "jnz 2b",
            "tilestored [{co} + {sco}*1], tmm0",
            "tilestored [{co} + {sco}*1 + 64], tmm1",
            "lea {co}, [{co} + {sco}*8]",
            "lea {co}, [{co} + {sco}*8]",
            "tilestored [{co} + {sco}*1], tmm2",
            "tilestored [{co} + {sco}*1 + 64], tmm3",
            ci = inout(reg) cin => _,
            sci = in(reg) sci,
            co = inout(reg) cout => _,
            sco = in(reg) sco,
            a = inout(reg) a => _,
            a2 = out(reg) _,
            sa = in(reg) sa,
            b = inout(reg) b => _,
            sb = in(reg) sb,
            k = inout(reg) ksteps => _,
            out("tmm0") _,
            out("tmm1") _,
            out("tmm2") _,
            out("tmm3") _,
            out("tmm4") _,
            out("tmm5") _,
            out("tmm6") _,
            out("tmm7") _,
            options(nostack),
        );
    }
}

/// The AMX bf16 peak loop: `iterations` rounds of four independent `tdpbf16ps` on tiles
/// that stay in registers (16 x 16 x 32 multiply-adds each). Returns nothing to read: the
/// tiles are the work.
///
/// # Safety
/// [`usable`] returned true.
#[cfg(all(target_arch = "x86_64", feature = "bench"))]
pub(crate) unsafe fn peak_loop(iterations: u64) {
    // SAFETY: AMX is usable; the loop reads and writes only tile registers.
    unsafe {
        configure();
        std::arch::asm!(
            "tilezero tmm0",
            "tilezero tmm1",
            "tilezero tmm2",
            "tilezero tmm3",
            "tilezero tmm4",
            "tilezero tmm5",
            "2:",
            "tdpbf16ps tmm0, tmm4, tmm5",
            "tdpbf16ps tmm1, tmm4, tmm5",
            "tdpbf16ps tmm2, tmm4, tmm5",
            "tdpbf16ps tmm3, tmm4, tmm5",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iterations.max(1) => _,
            out("tmm0") _,
            out("tmm1") _,
            out("tmm2") _,
            out("tmm3") _,
            out("tmm4") _,
            out("tmm5") _,
            options(nostack, nomem),
        );
        release();
    }
}

/// FLOPs of one `tdpbf16ps` on full tiles (a multiply-add counted as 2).
#[cfg(feature = "bench")]
pub(crate) const TILE_FLOPS: f64 = (16 * 16 * 32 * 2) as f64;
