//! Writes a simulated HDL-64E capture: `N` turns of velofcn-sim's street scenes, encoded into real-format
//! HDL-64E S2/S3 packets, as a pcap (Ethernet/IPv4/UDP to port 2368) with the ideal sensor's ros-drivers YAML
//! calibration beside it.
//!
//! ```text
//! cargo run -p velofcn-velodyne --example sim_pcap -- OUT_DIR [TURNS=10] [SEED=1]
//! velofcn decode --source pcap:OUT_DIR/sim_hdl64.pcap --calib OUT_DIR/sim_hdl64.yaml --out SCANS_DIR
//! ```

use std::error::Error;
use std::path::PathBuf;

use velofcn_sim::{HDL64E_ELEVATIONS_DEG, SimConfig, Simulator};
use velofcn_velodyne::encode::{Firing, encode_firings, write_pcap};
use velofcn_velodyne::ideal::{TurnStats, hdl64_calibration, turn_firings};

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let Some(out) = args.next().map(PathBuf::from) else {
        return Err("usage: sim_pcap OUT_DIR [TURNS=10] [SEED=1]".into());
    };
    let turns: u64 = args.next().map_or(Ok(10), |s| s.parse())?;
    let seed: u64 = args.next().map_or(Ok(1), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;

    // The ideal sensor: its points map back onto the ideal calibration's columns and lasers.
    let cfg = SimConfig {
        sensor: velofcn_sim::SensorConfig::ideal(),
        ..SimConfig::default()
    };
    let columns = cfg.sensor.firings_per_turn;
    // the simulator casts column c at -180 + (c + 0.5) * step deg counter-clockwise; Velodyne azimuths run
    // clockwise, so its columns sit at multiples of the step from this one
    let step = 360.0 / columns as f64;
    let mut first = (180.0 - 0.5 * step).rem_euclid(step);
    if first >= step / 2.0 {
        first -= step;
    }
    let calib = hdl64_calibration(&HDL64E_ELEVATIONS_DEG)?;
    let mut sim = Simulator::new(cfg, seed)?;
    let (mut all, mut turn): (Vec<Firing>, Vec<Firing>) = (Vec::new(), Vec::new());
    let mut total = TurnStats::default();
    for i in 0..turns {
        let s = turn_firings(&sim.frame(i).points, &calib, columns, first, &mut turn);
        total.points += s.points;
        total.encoded += s.encoded;
        total.out_of_range += s.out_of_range;
        total.off_grid += s.off_grid;
        total.duplicates += s.duplicates;
        all.extend_from_slice(&turn);
    }
    let packets = encode_firings(&all, 0);
    // the capture starts at the top of an hour (2023-11-14 22:00 UTC)
    let hour_ns = 1_700_000_000 / 3600 * 3600 * 1_000_000_000;
    let pcap = out.join("sim_hdl64.pcap");
    let yaml = out.join("sim_hdl64.yaml");
    write_pcap(&pcap, &packets, hour_ns)?;
    std::fs::write(&yaml, calib.to_yaml())?;
    println!(
        "{turns} turns, {} packets -> {}; calibration -> {}",
        packets.len(),
        pcap.display(),
        yaml.display()
    );
    println!("{total:?}");
    Ok(())
}
