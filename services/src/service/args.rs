//! The options of each service process (`sinscal service NAME`, `sinscal-NAME`): the link
//! options every service takes, then each service's own, with the config overrides of its
//! stage flattened in.

use std::path::PathBuf;

use clap::Args;

use crate::options::overrides::{FeedbackArg, FilterOverrideArgs, NavigationOverrideArgs, PassesArg, RateArg, SiteOverrideArgs};
use crate::options::recording::ReadArgs;

/// Options of every service: which pipeline, how to wait.
#[derive(Args, Clone, Debug)]
pub struct LinkArgs {
    /// Pipeline name: every service of one pipeline must use the same one.
    #[arg(long)]
    pub pipeline: String,
    /// Busy-poll for messages instead of sleeping on iceoryx2 events (latency runs).
    #[arg(long)]
    pub spin: bool,
    #[command(flatten)]
    pub rt: crate::service::realtime::RtArgs,
}

/// The run configuration, for the services that read it (each with the overrides of its
/// own stage beside it).
#[derive(Args, Clone, Debug)]
pub struct ConfigArgs {
    /// Run configuration (TOML).
    #[arg(long, default_value = "config/swing.toml")]
    pub config: PathBuf,
}

/// Options of both sources (simulator and replay).
#[derive(Args, Clone, Debug)]
pub struct SourceArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Publish only the first N samples.
    #[arg(long)]
    pub max_samples: Option<u64>,
    /// Also publish every sample on the bare baseline link (for a `sinscal service baseline`).
    #[arg(long)]
    pub baseline: bool,
    /// Also publish every sample on the record tap link, for a `sinscal-record`.
    #[arg(long)]
    pub record_tap: bool,
}

/// The simulated IMU of the config: publishes its samples on link `raw`, once per pass.
#[derive(Args, Clone, Debug)]
pub struct ImuSimArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub rate: RateArg,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    /// Pace the samples in real time at this rate, Hz (default: as fast as possible).
    #[arg(long)]
    pub pace_hz: Option<f64>,
}

/// A recording in place of the simulator: publishes it on link `raw`, once per pass.
#[derive(Args, Clone, Debug)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    /// The recording to publish (CSV or binary).
    #[arg(long)]
    pub recording: PathBuf,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Pace the samples in real time at the recorded rate.
    #[arg(long)]
    pub realtime: bool,
    /// With --realtime: play this many times faster than recorded (see [`SPEED_RANGE`]).
    #[arg(long, requires = "realtime")]
    pub speed: Option<f64>,
    /// Online calibration: keep the first (real-time) pass in this buffer file and publish the
    /// later passes from it as fast as the pipeline takes them.
    #[arg(long, requires = "realtime")]
    pub online_buffer: Option<PathBuf>,
    /// With --online-buffer: the samples of one pass (the length of the scheme).
    #[arg(long, requires = "online_buffer")]
    pub online_samples: Option<u64>,
    /// With --online-buffer: the most the buffer may take, MiB.
    #[arg(long, requires = "online_buffer", default_value_t = crate::service::online_buffer::DEFAULT_BUFFER_MAX_MIB)]
    pub online_buffer_max_mib: u64,
}

/// The compensator: applies the estimator's parameters (link `params`) to the raw samples
/// (`raw`) and publishes them on `compensated`. Its configuration says only where the
/// first pass closes the loop (`[calibration] feedback`, the scheme's dwell ends).
#[derive(Args, Clone, Debug)]
pub struct CompensatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Its `[calibration] feedback` and scheme say where the first pass closes the loop.
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub feedback: FeedbackArg,
}

/// The navigator: aligns and navigates on the compensated samples (`compensated`), publishes
/// on `nav`.
#[derive(Args, Clone, Debug)]
pub struct NavigatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    #[command(flatten)]
    pub navigation: NavigationOverrideArgs,
}

/// The estimator: filters the navigation output (`nav`), sends the parameters back at each
/// pass boundary (`params`) and writes the result.
#[derive(Args, Clone, Debug)]
pub struct EstimatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub passes: PassesArg,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    #[command(flatten)]
    pub navigation: NavigationOverrideArgs,
    #[command(flatten)]
    pub filter: FilterOverrideArgs,
    #[command(flatten)]
    pub feedback: FeedbackArg,
    /// Write the result (JSON) here (default: stdout).
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Write the latency histograms as an HdrHistogram interval log here.
    #[arg(long)]
    pub hlog: Option<PathBuf>,
    /// Count samples whose end-to-end latency exceeds this, us.
    #[arg(long)]
    pub late_threshold_us: Option<f64>,
    /// With --late-threshold-us: write every late sample's stamps here (tab-separated, `CLOCK_MONOTONIC` ns).
    #[arg(long, requires = "late_threshold_us")]
    pub late_trace: Option<PathBuf>,
    /// Keep `<pass> <samples done>` in this file for a supervisor's progress bar.
    #[arg(long, hide = true)]
    pub progress: Option<PathBuf>,
    /// Write every parameter estimate and its sigma at every velocity update here (CSV).
    #[arg(long)]
    pub history: Option<PathBuf>,
    /// Write only every N-th history row (a history only plots read).
    #[arg(long, hide = true, default_value_t = 1)]
    pub history_every: u64,
    /// Online calibration (the source's --online-buffer): late samples are counted in the
    /// real-time first pass only, and the result says how soon it followed the last sample.
    #[arg(long)]
    pub online: bool,
    /// The samples of one pass, for the live health's progress (`sinscal monitor`).
    #[arg(long)]
    pub samples_per_pass: Option<u64>,
}

/// The bare receiver of a latency run's baseline hop (link `baseline`).
#[derive(Args, Clone, Debug)]
pub struct BaselineArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Write the hop's latency (JSON) here (default: stdout).
    #[arg(long)]
    pub result: Option<PathBuf>,
}

/// The recorder: writes what a source started with `--record-tap` publishes (link `raw-tap`).
#[derive(Args, Clone, Debug)]
pub struct RecordArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub rate: RateArg,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    /// Write the recording here (.bin: binary; otherwise CSV increments).
    #[arg(long)]
    pub out: PathBuf,
}
