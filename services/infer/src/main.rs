//! `velofcn-infer`: one stage of the velofcn pipeline as its own process.
//! `velofcn-infer --config config/pipeline.toml [overrides]`; see `--help`.

fn main() -> anyhow::Result<()> {
    velofcn_service::infer::main()
}
