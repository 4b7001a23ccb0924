//! Memory helpers for the transforms' large buffers.
//!
//! A 1024² f32 field is 8 MiB: 2048 pages of 4 KiB. The column pass of a
//! 2-D FFT reads one short run from every row in turn, so each read starts a
//! new page, and a core's second-level TLB (about 1.5 thousand entries on
//! current x86 server cores) cannot hold the work buffer's pages and the
//! output's together. Backed by 2 MiB pages the same buffers need a handful
//! of entries. Linux gives a region huge pages when it is advised to
//! (`madvise(MADV_HUGEPAGE)`, honoured when
//! `/sys/kernel/mm/transparent_hugepage/enabled` is `always` or `madvise`)
//! before its pages are first written; elsewhere, and where the advice is
//! refused, the buffer is an ordinary one. The measured effect is in
//! docs/SPEED.md.

/// Buffers smaller than this gain nothing: they hold no whole aligned 2 MiB
/// page, or few enough 4 KiB pages for the TLB.
const HUGE_PAGE_MIN_BYTES: usize = 4 << 20;

/// Makes `v` hold `len` elements for use as scratch: its old contents are not
/// kept when it has to grow (every element is then `fill`); when it already
/// has the capacity it is resized in place. A newly allocated buffer of at
/// least 4 MiB is advised to use huge pages before it is first written.
pub fn resize_scratch<T: Clone>(v: &mut Vec<T>, len: usize, fill: T) {
    if v.capacity() >= len {
        v.resize(len, fill);
        return;
    }
    // Drop the old buffer first so that peak memory is the new one alone.
    *v = Vec::new();
    let mut fresh = Vec::with_capacity(len);
    advise_huge_pages(fresh.as_mut_ptr() as *mut u8, fresh.capacity() * std::mem::size_of::<T>());
    fresh.resize(len, fill);
    *v = fresh;
}

/// Advises the kernel to back the 2 MiB-aligned part of `[ptr, ptr + bytes)`
/// with huge pages. Advice only: a refusal changes nothing but speed.
#[cfg(target_os = "linux")]
fn advise_huge_pages(ptr: *mut u8, bytes: usize) {
    const HUGE: usize = 2 << 20;
    if bytes < HUGE_PAGE_MIN_BYTES {
        return;
    }
    let start = (ptr as usize).div_ceil(HUGE) * HUGE;
    let end = (ptr as usize + bytes) / HUGE * HUGE;
    if end > start {
        // SAFETY: [start, end) lies inside the allocation `ptr` heads;
        // MADV_HUGEPAGE changes how its pages are backed, never their
        // contents or validity, and its result is only advice taken or not.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages(_ptr: *mut u8, _bytes: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scratch_has_the_length_asked_and_keeps_its_buffer_when_it_fits() {
        let mut v = vec![1u32; 3];
        resize_scratch(&mut v, 2_000_000, 7);
        assert_eq!(v.len(), 2_000_000);
        assert!(v.iter().all(|&x| x == 7), "a grown scratch buffer is all fill");
        let ptr = v.as_ptr();
        resize_scratch(&mut v, 1000, 9);
        assert_eq!(v.len(), 1000);
        resize_scratch(&mut v, 1_500_000, 9);
        assert_eq!(v.as_ptr(), ptr, "a buffer with the capacity is reused, not reallocated");
        assert_eq!(v[999], 7);
        assert_eq!(v[1000], 9);
    }
}
