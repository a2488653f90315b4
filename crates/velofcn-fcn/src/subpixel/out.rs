//! The output of [`DeconvPlan::forward`](super::DeconvPlan::forward) as seen by its parallel workers.

use std::marker::PhantomData;

/// Output pointer shared by the workers: channels `0..split` go to the first buffer, the others to the second
/// (two layers computed by one GEMM), each `[channels, plane]`.
///
/// It borrows both buffers mutably for `'a`, so nothing else reads or writes them while it exists; what the
/// type does not check is which worker writes which element, and that is the contract of
/// [`OutPtr::write`] and [`OutPtr::row`]. The forward keeps it by giving each worker a disjoint set of phase
/// rows `qy`: an output element `(co, qy*sh + ry, qx*sw + rx)` belongs to exactly one `(phase, qy)`, so no two
/// workers touch the same element. The sparse head ([`crate::sparse`]) gives each worker disjoint chunks of
/// distinct output cells.
pub(crate) struct OutPtr<'a> {
    ptr: [*mut f32; 2],
    len: [usize; 2],
    split: usize,
    plane: usize,
    _buffers: PhantomData<&'a mut [f32]>,
}

// SAFETY: `OutPtr` is a pair of `&mut [f32]` (`Send`) whose only accessors, `write` and `row`, are `unsafe fn`s
// whose callers promise that accesses from different threads go to disjoint elements.
unsafe impl Sync for OutPtr<'_> {}

impl<'a> OutPtr<'a> {
    /// Channels `0..a.len() / plane` in `a`, the next ones in `b`.
    pub(crate) fn new(a: &'a mut [f32], b: &'a mut [f32], plane: usize) -> Self {
        Self {
            ptr: [a.as_mut_ptr(), b.as_mut_ptr()],
            len: [a.len(), b.len()],
            split: a.len() / plane.max(1),
            plane,
            _buffers: PhantomData,
        }
    }

    /// Pointer to element `off..off + len` of channel `co`'s plane, bounds checked.
    ///
    /// # Panics
    /// When `off + len` is past the plane or the channel past the buffers.
    #[inline]
    fn at(&self, co: usize, off: usize, len: usize) -> *mut f32 {
        let (k, c) = if co < self.split {
            (0, co)
        } else {
            (1, co - self.split)
        };
        let start = c * self.plane + off;
        assert!(off + len <= self.plane && start + len <= self.len[k]);
        // SAFETY: `start + len <= len[k]`, so the offset stays inside buffer `k`.
        unsafe { self.ptr[k].add(start) }
    }

    /// Writes element `off` of channel `co`.
    ///
    /// # Safety
    /// No other thread may write or read element `(co, off)` during this call, and no slice returned by
    /// [`OutPtr::row`] that covers it may be alive (on any thread). Bounds are checked (a panic, not UB).
    #[inline]
    pub(crate) unsafe fn write(&self, co: usize, off: usize, v: f32) {
        let p = self.at(co, off, 1);
        // SAFETY: in bounds (checked by `at`) and not accessed by anyone else (the caller's promise).
        unsafe { p.write(v) }
    }

    /// Elements `off..off + len` of channel `co` (one output row), to be written in place. The slice may live
    /// as long as the buffers' borrow `'a`.
    ///
    /// # Safety
    /// While the returned slice is alive, nothing else may read or write any of its elements: no other thread,
    /// no other slice from [`OutPtr::row`] (on this thread either) and no [`OutPtr::write`]. Bounds are checked
    /// (a panic, not UB).
    #[inline]
    pub(crate) unsafe fn row(&self, co: usize, off: usize, len: usize) -> &'a mut [f32] {
        let p = self.at(co, off, len);
        // SAFETY: in bounds (checked by `at`), inside the buffers borrowed for `'a`, and accessed through this
        // slice only while it lives (the caller's promise).
        unsafe { std::slice::from_raw_parts_mut(p, len) }
    }
}
