//! Any bytes as a safetensors model file through `Fcn::from_bytes`: loaded or rejected, never a panic and no
//! allocation beyond what the input's size justifies.
//!
//! The first byte picks the mode: odd, the rest of the input is the file; even, the rest is a list of
//! `(offset: u16 LE, byte)` edits applied to a small valid model (made once with `Fcn::init`), which reaches the
//! tensor checks far more often than random bytes do. A final byte of the edit list, when left over, truncates the
//! edited file to that fraction of its length.
#![no_main]

use libfuzzer_sys::fuzz_target;
use velofcn_fuzz::tiny_model_bytes;

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    if mode & 1 == 1 {
        let _ = velofcn_fcn::Fcn::from_bytes(rest);
        return;
    }
    let mut bytes = tiny_model_bytes().to_vec();
    let mut edits = rest.chunks_exact(3);
    for e in &mut edits {
        let at = usize::from(u16::from_le_bytes([e[0], e[1]]));
        if let Some(b) = bytes.get_mut(at) {
            *b = e[2];
        }
    }
    if let Some(&cut) = edits.remainder().first() {
        let len = bytes.len() * usize::from(cut) / 255;
        bytes.truncate(len);
    }
    if let Ok(fcn) = velofcn_fcn::Fcn::from_bytes(&bytes) {
        // A model that loads writes bytes that load again.
        let again = fcn.to_bytes().expect("a loaded model serializes");
        velofcn_fcn::Fcn::from_bytes(&again).expect("a written model loads");
    }
});
