//! `velofcn-detect`: one stage of the velofcn pipeline as its own process.
//! `velofcn-detect --config config/pipeline.toml [overrides]`; see `--help`.

fn main() -> anyhow::Result<()> {
    velofcn_service::detect::main()
}
