//! Pipeline throughput as fast as the pipeline takes the samples, per transport: the
//! paper's swing case, 3 passes, through the `sinscal` binary (simulation included, the
//! same for every transport). Figures in BENCHMARKS.md.
//!
//! `cargo bench -p sinscal-services --bench throughput`

use std::path::Path;
use std::process::Command;

const RUNS: usize = 3;
const TRANSPORTS: [&str; 3] = ["in-process", "threads", "iceoryx2"];

fn main() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root");
    let json = std::env::temp_dir().join(format!("sinscal-throughput-{}.json", std::process::id()));
    let mut in_process_rate = None;
    println!("{:<12} {:>12} {:>16} {:>14}", "transport", "median wall", "samples/s", "vs in-process");
    for transport in TRANSPORTS {
        let mut walls = Vec::new();
        let mut samples = 0.0;
        for _ in 0..RUNS {
            let status = Command::new(env!("CARGO_BIN_EXE_sinscal"))
                .current_dir(workspace)
                .env("IOX2_LOG_LEVEL", "Error")
                .args(["calibrate", "--config", "config/swing.toml", "--transport", transport, "--json"])
                .arg(&json)
                .stdout(std::process::Stdio::null())
                .status()
                .expect("run sinscal");
            assert!(status.success(), "sinscal calibrate --transport {transport} failed");
            let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("result")).expect("json");
            walls.push(result["wall_seconds"].as_f64().expect("wall_seconds"));
            samples = result["samples"].as_f64().expect("samples") * result["passes"].as_array().expect("passes").len() as f64;
        }
        walls.sort_by(f64::total_cmp);
        let wall = walls[RUNS / 2];
        let rate = samples / wall;
        let reference = *in_process_rate.get_or_insert(rate);
        println!("{transport:<12} {wall:>10.2} s {rate:>16.0} {:>13.0}%", 100.0 * rate / reference);
    }
    let _ = std::fs::remove_file(json);
}
