//! The services of a pipeline, one process each: their process and node names, and the
//! config overrides each one's stage reads.

use clap::ValueEnum;
use sinscal_pipeline::host::processes::RECORD_NODE;
use sinscal_pipeline::protocol::BASELINE_STAGES;
use sinscal_pipeline::topology::Stage;

use crate::options::overrides::OverrideGroup;

/// The services, each one process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Service {
    ImuSim,
    Compensator,
    Navigator,
    Estimator,
    /// A bare receiver of the source's samples: the baseline hop of latency runs.
    Baseline,
    /// The source for recorded data: publishes a recording on the raw link.
    Replay,
    /// A tap of the raw samples (the source's `--record-tap` link): writes what the source
    /// publishes (its first pass) to a file.
    Record,
}

impl Service {
    /// The process name, as `ps` shows it.
    pub fn process_name(self) -> &'static str {
        match self {
            Service::ImuSim => "sinscal-imu-sim",
            Service::Compensator => "sinscal-compensator",
            Service::Navigator => "sinscal-navigator",
            Service::Estimator => "sinscal-estimator",
            Service::Baseline => "sinscal-baseline",
            Service::Replay => "sinscal-replay",
            Service::Record => "sinscal-record",
        }
    }

    /// The iceoryx2 node name.
    pub fn node_name(self) -> &'static str {
        match self {
            Service::ImuSim => Stage::Imu.name(),
            Service::Compensator => Stage::Compensator.name(),
            Service::Navigator => Stage::Navigator.name(),
            Service::Estimator => Stage::Estimator.name(),
            Service::Baseline => BASELINE_STAGES[1],
            Service::Replay => Stage::Imu.name(),
            Service::Record => RECORD_NODE,
        }
    }

    /// The config overrides its stage reads: the options it takes besides its own (the
    /// supervisor passes it these and no others).
    pub fn override_groups(self) -> &'static [OverrideGroup] {
        use OverrideGroup::*;
        match self {
            Service::ImuSim => &[Rate, Site],
            Service::Replay => &[],
            Service::Navigator => &[Site, Navigation],
            Service::Estimator => &[Passes, Site, Navigation, Filter, Feedback],
            Service::Record => &[Rate, Site],
            Service::Compensator => &[Feedback],
            Service::Baseline => &[],
        }
    }

    /// The subcommand value naming it.
    pub fn arg(self) -> &'static str {
        match self {
            Service::ImuSim => "imu-sim",
            Service::Compensator => "compensator",
            Service::Navigator => "navigator",
            Service::Estimator => "estimator",
            Service::Baseline => "baseline",
            Service::Replay => "replay",
            Service::Record => "record",
        }
    }
}

// The arguments moved to `crate::options::overrides`; their old paths stay valid.
