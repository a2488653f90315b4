//! Helpers shared by the fuzz targets and the seed maker (`examples/make_seeds.rs`).

//! A small valid model for the `fcn_model` target and its seed: the default layout with every hidden layer
//! 2 channels wide (a few kB of weights instead of 4 MB).

/// The config of the tiny model.
pub fn tiny_config() -> velofcn_fcn::FcnConfig {
    let mut c = velofcn_fcn::FcnConfig::default();
    for s in [
        &mut c.conv1,
        &mut c.conv2,
        &mut c.conv3,
        &mut c.deconv4,
        &mut c.deconv5a,
        &mut c.deconv5b,
    ] {
        s.out_channels = 2;
    }
    c
}

/// The tiny model's safetensors bytes, made once.
pub fn tiny_model_bytes() -> &'static [u8] {
    static B: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    B.get_or_init(|| {
        velofcn_fcn::Fcn::init(tiny_config(), 1)
            .expect("tiny model")
            .to_bytes()
            .expect("tiny model bytes")
    })
}
