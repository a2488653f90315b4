//! `velofcn`: the command line of the velofcn lidar vehicle detector.
//!
//! Each subcommand lives in its own module with a clap `Args` struct and a `run` function.

mod inspect;
mod simulate;

use clap::{Parser, Subcommand};

mod decode;
mod demo;
mod eval;
mod launch;
mod profile;
mod realism;
mod train;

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
    /// Decode Velodyne packets (pcap:FILE or udp://ADDR:PORT) into one KITTI .bin per scan.
    Decode(decode::Args),
    /// Run the three-process pipeline on simulated scans, print detections, end with the latency table.
    Demo(demo::Args),
    /// Start ingest, infer and detect as processes; forward Ctrl-C; restart what dies.
    Launch(launch::Args),
    /// Subscribe to the last topic and report per-stage latency, drops and CPU.
    Profile(profile::Args),
    /// Evaluate a model (or a results folder) on a KITTI tree: Car AP/AOS as the KITTI devkit computes them.
    Eval(eval::Args),
    // About and long help come from `InspectArgs` (a doc comment here would replace them).
    Inspect(inspect::InspectArgs),
    // About and long help come from `realism::Args`.
    Realism(realism::Args),
    // About and long help come from `simulate::Args`.
    Simulate(simulate::Args),
    /// Train the network on simulated scans or a KITTI training/ tree (config/train.toml).
    Train(train::Args),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Decode(a) => decode::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Launch(a) => launch::run(a),
        Command::Profile(a) => profile::run(a),
        Command::Eval(args) => eval::run(args),
        Command::Inspect(a) => inspect::run(a),
        Command::Realism(a) => realism::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Train(a) => train::run(a),
    }
}
