//! The Nymeria `xdata.npz` reader (zip + npy, repair of timestamps) must never panic.
#![no_main]

mod common;

use hmd2_core::io::nymeria::read_nymeria_xdata;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = common::scratch_file("xdata.npz", data);
    if let Ok(body) = read_nymeria_xdata(&p) {
        let _ = body.to_motion();
    }
});
