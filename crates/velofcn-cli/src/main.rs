//! `velofcn`: the command line of the velofcn lidar vehicle detector.
//!
//! Each subcommand lives in its own module with a clap `Args` struct and a `run` function.

mod inspect;
mod simulate;

use clap::{Parser, Subcommand};

mod calibrate;
mod decode;
mod demo;
mod detect;
mod eval;
mod export;
mod foxglove_tap;
mod launch;
mod launch_restart;
mod profile;
mod pseudo;
mod quantize;
mod realism;
mod record;
mod train;
mod view;

#[derive(Parser)]
#[command(
    name = "velofcn",
    version,
    about = "Vehicle detection from 3D lidar with a fully convolutional network (Li, Zhang, Xia 2016)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    // About and long help come from `calibrate::Args`.
    Calibrate(calibrate::Args),
    /// Decode Velodyne packets (pcap:FILE or udp://ADDR:PORT) into one KITTI .bin per scan.
    Decode(decode::Args),
    /// Run the three-process pipeline on simulated scans, print detections, end with the latency table.
    Demo(demo::Args),
    // About and long help come from `detect::Args`.
    Detect(detect::Args),
    // About and long help come from `export::Args`.
    Export(export::Args),
    /// Start ingest, infer and detect as processes; forward Ctrl-C; restart what dies.
    Launch(launch::Args),
    /// Subscribe to the last topic and report per-stage latency, drops and CPU.
    Profile(profile::Args),
    // About and long help come from `quantize::Args`.
    Quantize(quantize::Args),
    /// Evaluate a model (or a results folder) on a KITTI tree: Car AP/AOS as the KITTI devkit computes them.
    Eval(eval::Args),
    // About and long help come from `InspectArgs` (a doc comment here would replace them).
    Inspect(inspect::InspectArgs),
    // About and long help come from `realism::Args`.
    Realism(realism::Args),
    // About and long help come from `record::Args`.
    Record(record::Args),
    // About and long help come from `simulate::Args`.
    Simulate(simulate::Args),
    /// Train the network on simulated scans or a KITTI training/ tree (config/train.toml).
    Train(train::Args),
    // About and long help come from `view::Args`.
    View(view::Args),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}", report(&e));
            // `velofcn launch` giving up on a stage has its own status (its --help lists them).
            match e.downcast_ref::<launch::GaveUp>() {
                Some(g) => std::process::ExitCode::from(g.code),
                None => std::process::ExitCode::FAILURE,
            }
        }
    }
}

/// `Error: ` and the error's chain, each cause once: a cause whose text its parent's message
/// already holds (an error that formats its source into its own message) is left out.
fn report(e: &anyhow::Error) -> String {
    let mut causes: Vec<String> = Vec::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if causes.last().is_some_and(|last| last.contains(&text)) {
            continue;
        }
        causes.push(text);
    }
    let mut out = format!("Error: {}", causes[0]);
    if causes.len() > 1 {
        out.push_str("\n\nCaused by:");
        for c in &causes[1..] {
            out.push_str("\n    ");
            out.push_str(c);
        }
    }
    out
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Calibrate(a) => calibrate::run(a),
        Command::Quantize(a) => quantize::run(a),
        Command::Decode(a) => decode::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Detect(a) => detect::run(a),
        Command::Export(a) => export::run(a),
        Command::Launch(a) => launch::run(a),
        Command::Profile(a) => profile::run(a),
        Command::Eval(args) => eval::run(args),
        Command::Inspect(a) => inspect::run(a),
        Command::Realism(a) => realism::run(a),
        Command::Record(a) => record::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Train(a) => train::run(a),
        Command::View(a) => view::run(a),
    }
}

#[cfg(test)]
mod tests {
    use super::report;

    /// An error that writes its source into its message, as many do.
    #[derive(Debug)]
    struct Repeats {
        source: std::io::Error,
    }

    impl std::fmt::Display for Repeats {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "weights file m.safetensors: {}", self.source)
        }
    }

    impl std::error::Error for Repeats {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn each_cause_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Repeats { source: io }).context("loading the model");
        assert_eq!(
            report(&e),
            "Error: loading the model\n\nCaused by:\n    weights file m.safetensors: no such file"
        );
        assert_eq!(report(&anyhow::anyhow!("one")), "Error: one");
    }
}
