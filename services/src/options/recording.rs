//! How a recording is read (`--axes`, the units, `--rate-hz`): the options of every command
//! and service that reads one.

use anyhow::{Context, Result};
use clap::Args;
use sinscal::recording::ReadOptions;

/// How to read a recording (CSV header tells rates or increments).
#[derive(Args, Clone, Debug, Default)]
pub struct ReadArgs {
    /// Map the recording's axes onto the IMU frame: `identity`, `frd`, `flu`, or e.g.
    /// `x=+y,y=+x,z=-z` (each IMU axis as a signed recording axis).
    #[arg(long)]
    pub axes: Option<String>,
    /// Gyro units of a CSV: rad/s, deg/s, deg/h (rates), rad, deg (increments), pulses:<arcsec per pulse>,
    /// or raw counts counts:OFFSET:COUNTS_PER_UNIT:UNIT (e.g. counts:-447,156,-86:131:deg/s; one
    /// number or three per axis; see docs/src/recordings.md).
    #[arg(long, allow_hyphen_values = true)]
    pub gyro_units: Option<String>,
    /// Accelerometer units of a CSV: m/s2, g (rates), m/s (increments), pulses:<m/s per pulse>,
    /// or raw counts counts:OFFSET:COUNTS_PER_UNIT:UNIT (e.g. counts:0:16384:g).
    #[arg(long, allow_hyphen_values = true)]
    pub accel_units: Option<String>,
    /// Units of a CSV's time column: s, ms, us or ns (default: the header's time_s, time_ms,
    /// time_us or time_ns; this overrides it).
    #[arg(long)]
    pub time_units: Option<String>,
    /// The sample rate, Hz, for a user who knows it (default: a least-squares clock fit over
    /// all the time stamps); the time stamps must follow it within the jitter tolerance. A CSV
    /// without a time column needs it.
    #[arg(long)]
    pub rate_hz: Option<f64>,
}

impl ReadArgs {
    /// The reader options these arguments give.
    pub fn options(&self) -> Result<ReadOptions> {
        let mut options = ReadOptions::default();
        if let Some(axes) = &self.axes {
            options.axes = axes.parse().with_context(|| "--axes")?;
        }
        if let Some(units) = &self.gyro_units {
            options.gyro_units = Some(units.parse().with_context(|| "--gyro-units")?);
        }
        if let Some(units) = &self.accel_units {
            options.accel_units = Some(units.parse().with_context(|| "--accel-units")?);
        }
        if let Some(units) = &self.time_units {
            options.time_units = Some(units.parse().with_context(|| "--time-units")?);
        }
        options.sample_rate_hz = self.rate_hz;
        options.validate().map_err(|e| anyhow::anyhow!("--rate-hz: {e}"))?;
        Ok(options)
    }

    /// The same as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let rate = self.rate_hz.map(|r| r.to_string());
        [("--axes", &self.axes), ("--gyro-units", &self.gyro_units), ("--accel-units", &self.accel_units), ("--time-units", &self.time_units), ("--rate-hz", &rate)]
            .into_iter()
            .filter_map(|(flag, value)| value.as_ref().map(|v| [flag.to_string(), v.clone()]))
            .flatten()
            .collect()
    }
}
