//! Zeroed buffers for training: on huge pages where Linux gives them, every page written
//! when the buffer is made.

/// `len` zeros, every page of them written now, on the calling thread, and on Linux backed by
/// transparent huge pages where the buffer spans whole 2 MiB ones.
///
/// Training reads and writes its latent grids, their gradients and Adam's moments at random
/// cells: on a 2048^2 set they are hundreds of MiB, far more than 4 KiB pages' TLB entries
/// cover, so most gathers and scatters would miss the TLB (`madvise(MADV_HUGEPAGE)` is
/// advice: where the kernel's `transparent_hugepage` setting is `never`, or no huge page is
/// free, the pages stay 4 KiB and nothing else changes).
///
/// A large `vec![0.0; len]` comes from the kernel as untouched pages (calloc), mapped on
/// first touch. Where the first touch is a read (a gradient's `+=`, Adam's moments), Linux
/// maps its shared zero page, and the first write then copies the page and flushes the TLB
/// of every CPU the process has run on: in a virtual machine an inter-processor interrupt
/// per page, which `perf` put at 4-8% of a short training run's time
/// (`docs/results/experiments/2026-12-25-training-speed-zen5-avx512-bf16.md`). Written
/// first, a page's only fault is the plain one.
pub(crate) fn zeros<T: Copy + Default>(len: usize) -> Vec<T> {
    let mut v = vec![T::default(); len];
    advise_huge_pages(&mut v);
    let step = (4096 / size_of::<T>().max(1)).max(1);
    let p = v.as_mut_ptr();
    for i in (0..len).step_by(step) {
        // SAFETY: `i < len`, inside the buffer just made. Volatile, so that the store of a
        // value the page already holds is not optimised away.
        unsafe { std::ptr::write_volatile(p.add(i), T::default()) };
    }
    v
}

/// Asks Linux to back the whole 2 MiB pages inside `v` with transparent huge pages (before
/// they are touched: pages already mapped wait for the kernel's background collapse).
#[cfg(target_os = "linux")]
fn advise_huge_pages<T>(v: &mut [T]) {
    const HUGE: usize = 2 << 20;
    let start = (v.as_mut_ptr() as usize).next_multiple_of(HUGE);
    let end = (v.as_mut_ptr() as usize + size_of_val(v)) & !(HUGE - 1);
    if end > start {
        // SAFETY: `[start, end)` lies inside `v`'s allocation, which this call does not
        // change: `MADV_HUGEPAGE` only sets how the kernel backs it. Its failure (a kernel
        // without transparent huge pages) leaves the pages as they are, so it is ignored.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages<T>(_: &mut [T]) {}

#[cfg(test)]
mod tests {
    #[test]
    fn zeros_are_zeros_of_the_length_asked() {
        for len in [0, 1, 1023, 1024, 1025, 3 << 20] {
            let v: Vec<f32> = super::zeros(len);
            assert_eq!(v.len(), len);
            assert!(v.iter().all(|&x| x == 0.0));
        }
        let w: Vec<u64> = super::zeros(5000);
        assert!(w.len() == 5000 && w.iter().all(|&x| x == 0));
    }
}
