//! The real `velofcn-ingest` binary explains itself and rejects a missing config naming the file.

#[test]
fn command_line() {
    velofcn_tests::check_service_cli(env!("CARGO_BIN_EXE_velofcn-ingest"));
}
