//! The in-process host: one pass of the paper's swing case (1,163,400 samples, the simulator
//! re-created for it) through the protocol's four stages polled round-robin over
//! `transport::local` (the one implementation of a pass), in batches of 32 samples a message
//! and one sample a message. Median of 3 runs each. Figures in BENCHMARKS.md.
//!
//! `cargo bench -p sinscal-services --bench in_process`

use std::path::Path;
use std::time::Instant;

use sinscal::calibration::passes::Passes;
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal_pipeline::host::in_process;
use sinscal_pipeline::protocol::{Silent, Simulated};

const RUNS: usize = 3;

fn median(mut walls: Vec<f64>) -> f64 {
    walls.sort_by(f64::total_cmp);
    walls[walls.len() / 2]
}

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/swing.toml");
    let mut config = Config::from_file(&path).expect("config/swing.toml");
    config.calibration.passes = Passes::Fixed(1);
    let samples = config.simulator().expect("simulator").sample_count() as f64;
    let host = |batch: usize| {
        let mut source = Simulated::new(config.simulator().expect("simulator"), None);
        let started = Instant::now();
        let outcome = in_process::run_batched(
            &mut source,
            config.navigator_settings().expect("navigator"),
            Calibration::from_config(&config).expect("calibration"),
            &mut Silent,
            batch,
        )
        .expect("run");
        let wall = started.elapsed().as_secs_f64();
        let end_to_end = outcome.latency.report().0["end_to_end"];
        (wall, end_to_end)
    };
    println!("{:<44} {:>10} {:>12} {:>26}", "one pass of config/swing.toml", "median", "samples/s", "end to end p50/p99/max us");
    for batch in [32, 1] {
        let runs: Vec<_> = (0..RUNS).map(|_| host(batch)).collect();
        let wall = median(runs.iter().map(|r| r.0).collect());
        let e = runs.iter().find(|r| r.0 == wall).map(|r| r.1).expect("the median run");
        let latency = format!("{:.1} / {:.1} / {:.0}", e.p50 as f64 * 1e-3, e.p99 as f64 * 1e-3, e.max as f64 * 1e-3);
        println!("{:<44} {wall:>8.2} s {:>12.0} {latency:>26}", format!("in-process host, {batch} sample(s) a message"), samples / wall);
    }
}
