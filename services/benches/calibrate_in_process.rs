//! Issue 10's speed bar: a 3-pass calibration of the paper's swing case (config/swing.toml,
//! 3 x 1,163,400 samples = 34,902 s of data) on the in-process host, with the paper and the
//! extended model, simulation included (the first pass simulates the scheme and the later ones
//! publish its samples again from memory, as
//! `sinscal calibrate --config config/swing.toml --transport in-process --model M` does).
//! Median of 3 runs each; the bar is 10,000x the data's duration. Figures in BENCHMARKS.md.
//!
//! `cargo bench -p sinscal-services --bench calibrate_in_process`

use std::path::Path;
use std::time::Instant;

use sinscal::calibration::passes::Passes;
use sinscal::calibration::Calibration;
use sinscal::config::{Config, ModelName};
use sinscal_pipeline::host::in_process;
use sinscal_pipeline::protocol::{Silent, Simulated};

const RUNS: usize = 3;
const PASSES: u32 = 3;
/// The bar: data seconds per wall second.
const TARGET_SPEED_UP: f64 = 10_000.0;

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/swing.toml");
    let mut config = Config::from_file(&path).expect("config/swing.toml");
    config.calibration.passes = Passes::Fixed(PASSES);
    let data_s = f64::from(PASSES) * config.simulator().expect("simulator").sample_count() as f64 / config.sample_rate_hz;
    println!("{:<10} {:>14} {:>14} {:>10}", "model", "median wall", "data / wall", "bar");
    for (name, model) in [("paper", ModelName::Paper), ("extended", ModelName::Extended)] {
        config.filter.model = model;
        let mut walls: Vec<f64> = (0..RUNS)
            .map(|_| {
                let started = Instant::now();
                let mut source = Simulated::new(config.simulator().expect("simulator"), None);
                let calibration = Calibration::from_config(&config).expect("calibration");
                let outcome = in_process::run(&mut source, config.navigator_settings().expect("navigator"), calibration, &mut Silent).expect("run");
                std::hint::black_box(outcome);
                started.elapsed().as_secs_f64()
            })
            .collect();
        walls.sort_by(f64::total_cmp);
        let wall = walls[RUNS / 2];
        let speed_up = data_s / wall;
        let verdict = if speed_up >= TARGET_SPEED_UP { "met" } else { "NOT met" };
        println!("{name:<10} {wall:>12.2} s {speed_up:>13.0}x {verdict:>10}");
    }
}
