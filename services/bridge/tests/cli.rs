//! The real `velofcn-bridge` binary says what it does and rejects a missing config naming the file.

#[test]
fn command_line() {
    velofcn_tests::check_service_cli(
        env!("CARGO_BIN_EXE_velofcn-bridge"),
        "velofcn/<prefix>/detections",
    );
}
