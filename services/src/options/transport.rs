//! Where the stages of a pipeline run (`--transport`).

use clap::ValueEnum;

/// The transports between the stages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Transport {
    /// One process per stage, iceoryx2 shared memory between them.
    Iceoryx2,
    /// One thread per stage, crossbeam channels between them.
    Threads,
    /// All stages chained in one loop in this thread.
    InProcess,
}

impl Transport {
    /// The value naming it on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Threads => "threads",
            Transport::InProcess => "in-process",
        }
    }
}
