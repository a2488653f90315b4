//! `velofcn`: the command line of the velofcn lidar vehicle detector.
//!
//! Each subcommand lives in its own module with a clap `Args` struct and a `run` function.

mod inspect;
mod picture;

use clap::{Parser, Subcommand};

mod eval;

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
    /// Evaluate a model (or a results folder) on a KITTI tree: Car AP/AOS as the KITTI devkit computes them.
    Eval(eval::Args),
    // About and long help come from `InspectArgs` (a doc comment here would replace them).
    Inspect(inspect::InspectArgs),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Eval(args) => eval::run(args),
        Command::Inspect(a) => inspect::run(a),
    }
}
