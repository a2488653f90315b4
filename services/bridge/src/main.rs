//! `velofcn-bridge`: detections and tracks from iceoryx2 to Zenoh.
//! `velofcn-bridge --config config/pipeline.toml [overrides] [--stats-file FILE]`; see `--help`.

fn main() -> anyhow::Result<()> {
    velofcn_bridge::main()
}
