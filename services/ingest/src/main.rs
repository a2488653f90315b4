//! `velofcn-ingest`: one stage of the velofcn pipeline as its own process.
//! `velofcn-ingest --config config/pipeline.toml [overrides]`; see `--help`.

fn main() -> anyhow::Result<()> {
    velofcn_service::ingest::main()
}
