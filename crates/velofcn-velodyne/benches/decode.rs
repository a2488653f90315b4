//! Decode throughput on one core, packets/s, on real VLP-16 and HDL-32E packets and on encoded HDL-64E ones
//! (a synthetic range pattern with the sztaki calibration's two-point corrections, and one simulated street turn
//! of velofcn-sim with the ideal calibration). Target: 10x the HDL-64E S2 rate of 3472 packets/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::PathBuf;
use velofcn_velodyne::encode::{Firing, encode_firings};
use velofcn_velodyne::{Calibration, Decoder, DecoderConfig, ideal, net};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

fn packets(pcap: &str) -> Vec<Vec<u8>> {
    let f = std::fs::File::open(data(&format!("pcap/{pcap}"))).unwrap();
    let mut r = pcap_file::pcap::PcapReader::new(f).unwrap();
    let mut out = Vec::new();
    while let Some(p) = r.next_packet() {
        let p = p.unwrap();
        if let Ok(d) = net::udp_datagram(&p.data, net::Link::Ethernet)
            && d.payload.len() == 1206
        {
            out.push(d.payload.to_vec());
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let calib64 = Calibration::load(data("calibration/rosdrivers_64e_s2.1-sztaki.yaml")).unwrap();
    let firings: Vec<Firing> = (0..2083u32 * 6)
        .map(|i| {
            let mut f = Firing::empty(((i * 17) % 36000) as u16);
            for laser in 0..64 {
                f.set_range(
                    &calib64,
                    laser,
                    3.0 + f64::from((i + laser as u32 * 31) % 5000) / 100.0,
                    50,
                );
            }
            f
        })
        .collect();
    let hdl64: Vec<Vec<u8>> = encode_firings(&firings, 0)
        .into_iter()
        .map(|p| p.to_vec())
        .collect();
    // one turn of the simulator's default street with the ideal sensor (its column 0 sits at Velodyne azimuth 0
    // for 2083 columns)
    let cfg = velofcn_sim::SimConfig {
        sensor: velofcn_sim::SensorConfig::ideal(),
        ..Default::default()
    };
    let columns = cfg.sensor.firings_per_turn;
    let ideal_calib = ideal::hdl64_calibration(&velofcn_sim::HDL64E_ELEVATIONS_DEG).unwrap();
    let points = velofcn_sim::Simulator::new(cfg, 1).unwrap().frame(0).points;
    let mut turn = Vec::new();
    ideal::turn_firings(&points, &ideal_calib, columns, 0.0, &mut turn);
    let street: Vec<Vec<u8>> = encode_firings(&turn, 0)
        .into_iter()
        .map(|p| p.to_vec())
        .collect();
    let cases = [
        ("hdl64e_s2_encoded", hdl64, calib64),
        ("hdl64e_sim_street", street, ideal_calib),
        (
            "vlp16_mrpt",
            packets("mrpt_sample_velodyne_vlp16_gps.pcap"),
            Calibration::load(data("calibration/rosdrivers_VLP16db.yaml")).unwrap(),
        ),
        (
            "hdl32e_mrpt",
            packets("mrpt_sample_velodyne_hdl32.pcap"),
            Calibration::load(data("calibration/rosdrivers_32db.yaml")).unwrap(),
        ),
    ];
    let mut g = c.benchmark_group("decode_packets");
    for (name, pk, cal) in &cases {
        let d = Decoder::new(cal, DecoderConfig::default());
        g.throughput(Throughput::Elements(pk.len() as u64));
        g.bench_function(*name, |b| {
            b.iter(|| {
                let mut sum = 0.0f32;
                for p in pk {
                    let _ = d.decode(black_box(p), |q| sum += q.x);
                }
                black_box(sum)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
