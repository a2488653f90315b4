//! A forward (and a `forward_into`) after the first forward makes no heap allocation (counting global
//! allocator), sequential and with 2 rayon workers.

mod common;

use std::sync::atomic::Ordering;
use velofcn_fcn::{Fcn, FcnConfig, InferenceContext, Par, SparseInferenceContext};

#[path = "../../../tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::ALLOCS;

fn allocations_of_second_forward(
    config: FcnConfig,
    batch: usize,
    h: usize,
    w: usize,
    par: Par,
) -> usize {
    let fcn = Fcn::init(config, 1).unwrap();
    let mut ctx = InferenceContext::new(fcn.config(), batch, h, w).unwrap();
    let input = common::noise(batch * 2 * h * w, 3, -1.0, 1.0);
    ctx.forward(&fcn, &input, par).unwrap();
    let (n_obj, n_box) = ctx.output_lens();
    let (mut obj, mut boxes) = (vec![0.0; n_obj], vec![0.0; n_box]);
    // The counter is process-wide, so a stray allocation on another thread (libtest's
    // "running for over 60 seconds" notice on a loaded machine, say) would count too. An
    // allocation of the forward itself happens on every call, so the least of three tries is
    // the forward's own count.
    (0..3)
        .map(|_| {
            let before = ALLOCS.load(Ordering::SeqCst);
            let out = ctx.forward(&fcn, &input, par).unwrap();
            let after = ALLOCS.load(Ordering::SeqCst);
            assert!(out.objectness.iter().all(|p| p.is_finite()));
            let before_into = ALLOCS.load(Ordering::SeqCst);
            ctx.forward_into(&fcn, &input, &mut obj, &mut boxes, par)
                .unwrap();
            let after_into = ALLOCS.load(Ordering::SeqCst);
            assert!(obj.iter().all(|p| p.is_finite()));
            after - before + after_into - before_into
        })
        .min()
        .unwrap_or(usize::MAX)
}

/// The sparse context's second forward, with threshold 0 (every valid cell whose vehicle probability beats the
/// background's is a candidate: the most cells it ever computes for this input).
/// With `int8`, the trunk runs in int8, calibrated on the input itself.
fn allocations_of_second_sparse_forward(h: usize, w: usize, par: Par, int8: bool) -> usize {
    let fcn = Fcn::init(FcnConfig::default(), 1).unwrap();
    let mut ctx = SparseInferenceContext::new(fcn.config(), h, w).unwrap();
    let input = common::noise(2 * h * w, 3, -1.0, 1.0);
    if int8 {
        let cal = ctx.calibrate_int8(&fcn, &[&input], par).unwrap();
        ctx.set_int8(Some(cal)).unwrap();
    }
    let valid = vec![1.0; h * w];
    let (n_obj, n_box) = ctx.output_lens();
    let (mut obj, mut boxes) = (vec![0.0; n_obj], vec![0.0; n_box]);
    let mut run = || {
        ctx.forward_into(&fcn, &input, &valid, 0.0, &mut obj, &mut boxes, par)
            .unwrap()
    };
    assert!(run().candidates > 0);
    (0..3)
        .map(|_| {
            let before = ALLOCS.load(Ordering::SeqCst);
            run();
            ALLOCS.load(Ordering::SeqCst) - before
        })
        .min()
        .unwrap_or(usize::MAX)
}

#[test]
fn second_forward_allocates_nothing() {
    // One test function so no other test thread allocates while we count.
    assert_eq!(
        allocations_of_second_forward(common::tiny(), 2, 8, 16, Par::Seq),
        0
    );
    assert_eq!(
        allocations_of_second_forward(FcnConfig::default(), 1, 64, 512, Par::Seq),
        0
    );
    assert_eq!(
        allocations_of_second_forward(FcnConfig::default(), 1, 64, 512, Par::rayon(2)),
        0
    );
    for int8 in [false, true] {
        assert_eq!(
            allocations_of_second_sparse_forward(64, 512, Par::Seq, int8),
            0
        );
        assert_eq!(
            allocations_of_second_sparse_forward(64, 512, Par::rayon(2), int8),
            0
        );
    }
}
