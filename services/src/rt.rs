//! Real-time scheduling of the service processes (`--rt`): a SCHED_FIFO priority per stage
//! (the source highest, then down the pipeline, so a new sample always preempts the work on
//! an older one), optionally a CPU per stage, and locked memory (no page fault in the loop).
//! Whatever the system refuses (EPERM without CAP_SYS_NICE / RLIMIT_RTPRIO, or
//! CAP_IPC_LOCK / RLIMIT_MEMLOCK) is said once on stderr and the service goes on without it.

use anyhow::{bail, Result};
use clap::Args;

use crate::process::Service;

/// The real-time options of one service (`sinscal service <name> ...`).
#[derive(Args, Clone, Debug, Default)]
pub struct RtArgs {
    /// Run under SCHED_FIFO at this priority (1..=99), with all memory locked.
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// SCHED_FIFO priority of each service under `--rt`: the source highest (it must publish each
/// sample on time), then each stage below its upstream one. The source's wake-up is an
/// hrtimer expiring in hard-IRQ context, which no priority delays, so all are above the
/// threaded IRQ handlers (50) that would otherwise preempt a stage mid-sample.
pub fn priority_of(service: Service) -> i32 {
    match service {
        Service::ImuSim | Service::Replay => 80,
        Service::Baseline => 75,
        Service::Compensator => 70,
        Service::Navigator => 65,
        Service::Estimator => 60,
        Service::Record => 55,
    }
}

/// The CPU of `service` from a `--cpu-affinity` list: one CPU for every stage, or four in
/// pipeline order (source, compensator, navigator, estimator); taps go with the source.
pub fn cpu_of(service: Service, cpus: &[usize]) -> Option<usize> {
    let stage = match service {
        Service::ImuSim | Service::Replay | Service::Baseline | Service::Record => 0,
        Service::Compensator => 1,
        Service::Navigator => 2,
        Service::Estimator => 3,
    };
    match cpus {
        [] => None,
        [one] => Some(*one),
        many => many.get(stage).copied(),
    }
}

/// Checks a `--cpu-affinity` list against the CPUs this process may use.
pub fn check_cpu_affinity(cpus: &[usize]) -> Result<()> {
    if !matches!(cpus.len(), 0 | 1 | 4) {
        bail!("--cpu-affinity: give one CPU for every stage, or four (source, compensator, navigator, estimator), not {}", cpus.len());
    }
    let online = std::thread::available_parallelism().map_or(1, |n| n.get());
    if let Some(cpu) = cpus.iter().find(|&&cpu| cpu >= online) {
        bail!("--cpu-affinity: CPU {cpu} does not exist here (CPUs 0 to {})", online - 1);
    }
    Ok(())
}

/// Applies `args` to this process; returns what the system refused, in words (empty: all
/// granted). Never fails: a service without real-time rights still runs.
pub fn apply(args: &RtArgs) -> Vec<String> {
    let mut refused = Vec::new();
    if let Some(cpu) = args.cpu {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes within it.
        let result = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if result != 0 {
            refused.push(format!("CPU affinity {cpu} refused ({}); running on any CPU", std::io::Error::last_os_error()));
        }
    }
    let Some(priority) = args.rt_priority else { return refused };
    let param = libc::sched_param { sched_priority: priority.clamp(1, 99) };
    // SAFETY: plain system calls on this process with a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        let error = std::io::Error::last_os_error();
        let why = if error.raw_os_error() == Some(libc::EPERM) { " (EPERM: needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority)" } else { "" };
        refused.push(format!("SCHED_FIFO priority {priority} refused: {error}{why}; running with normal scheduling"));
    }
    // SAFETY: mlockall has no memory preconditions.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        let error = std::io::Error::last_os_error();
        refused.push(format!("mlockall refused: {error} (needs CAP_IPC_LOCK or a large RLIMIT_MEMLOCK); memory stays pageable"));
    }
    refused
}

/// The `--rt` options of `sinscal calibrate` and `sinscal latency`.
#[derive(Args, Clone, Debug, Default)]
pub struct RtCli {
    /// iceoryx2: real-time scheduling: SCHED_FIFO priorities for the stages (the source
    /// highest), memory locked; what the system refuses is said, and the run goes on without.
    #[arg(long)]
    pub rt: bool,
    /// With --rt: pin the stages, one CPU for all or four (source, compensator, navigator,
    /// estimator), e.g. `--cpu-affinity 1,1,0,0`.
    #[arg(long, requires = "rt", value_delimiter = ',')]
    pub cpu_affinity: Vec<usize>,
}

impl RtCli {
    /// The supervisor's request (`None` without `--rt`), the CPU list checked.
    pub fn request(&self) -> Result<Option<Vec<usize>>> {
        check_cpu_affinity(&self.cpu_affinity)?;
        Ok(self.rt.then(|| self.cpu_affinity.clone()))
    }
}
