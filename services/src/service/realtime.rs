//! Real-time scheduling of the service processes (`--rt`): a SCHED_FIFO priority per stage
//! (the source highest, then down the pipeline, so a new sample always preempts the work on
//! an older one), optionally a CPU per stage, and locked memory (no page fault in the loop).
//! Whatever the system refuses (EPERM without CAP_SYS_NICE / RLIMIT_RTPRIO, or
//! CAP_IPC_LOCK / RLIMIT_MEMLOCK) is said once on stderr and the service goes on without it.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use sinscal::calibration::history::HistoryRow;
use sinscal_pipeline::protocol::{BoxError, LiveView, Progress};
use sinscal_pipeline::stamps::{StampSlot, Stamps};
use sinscal_pipeline::topology::STAGES;

use crate::service::roles::Service;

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

/// Puts the calling thread under normal scheduling (a helper thread of a SCHED_FIFO service
/// inherits its priority; work off the sample path must not preempt the stages).
pub fn normal_scheduling() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a plain system call on the calling thread (pid 0) with a valid sched_param;
    // lowering a thread's own policy needs no privilege.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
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

/// Most late samples a trace keeps (the rest are counted, not kept): a bound on the memory a
/// badly late run can take, far above what a trace of seconds to minutes needs.
pub const LATE_TRACE_MAX: usize = 1_000_000;

/// Keeps the stamps of every late sample in memory (no I/O on the estimator's path) and
/// writes them at the end as one tab-separated line each: `seq pass` and the
/// `CLOCK_MONOTONIC` ns of every stamp slot, named `<stage>_in` / `<stage>_out`
/// (`benches/rt_trace.py` lines them up against a scheduler trace). Forwards everything
/// else to `inner`.
pub struct LateTrace<'a> {
    inner: &'a mut dyn Progress,
    path: Option<PathBuf>,
    late: Vec<Stamps>,
    dropped: u64,
}

impl<'a> LateTrace<'a> {
    /// `inner`, with the late samples written to `path` at [`Self::finish`] (none: `inner` alone).
    pub fn new(inner: &'a mut dyn Progress, path: Option<PathBuf>) -> Self {
        LateTrace { inner, path, late: Vec::new(), dropped: 0 }
    }

    /// Writes the trace, if one was asked for.
    pub fn finish(self) -> Result<()> {
        let Some(path) = self.path else { return Ok(()) };
        let mut text = String::from("seq\tpass");
        for (k, stage) in STAGES.iter().enumerate() {
            for (slot, side) in [(StampSlot::enter(k), "in"), (StampSlot::leave(k), "out")] {
                if slot.is_some() {
                    text.push_str(&format!("\t{stage}_{side}"));
                }
            }
        }
        text.push('\n');
        for stamps in &self.late {
            text.push_str(&format!("{}\t{}", stamps.seq, stamps.pass));
            for k in 0..STAGES.len() {
                for slot in [StampSlot::enter(k), StampSlot::leave(k)].into_iter().flatten() {
                    text.push_str(&format!("\t{}", stamps.get(slot).unwrap_or(0)));
                }
            }
            text.push('\n');
        }
        if self.dropped > 0 {
            text.push_str(&format!("# {} more late samples not kept (at most {LATE_TRACE_MAX})\n", self.dropped));
        }
        sinscal::output_file::write_output(&path, text).with_context(|| format!("cannot write the late-sample trace {}", path.display()))
    }
}

impl Progress for LateTrace<'_> {
    fn pass_progress(&mut self, pass: u32, done: u64) {
        self.inner.pass_progress(pass, done);
    }
    fn pass_done(&mut self, pass: u32) {
        self.inner.pass_done(pass);
    }
    fn wants_history(&self) -> bool {
        self.inner.wants_history()
    }
    fn history(&mut self, row: &HistoryRow) -> Result<(), BoxError> {
        self.inner.history(row)
    }
    fn live(&mut self, view: &LiveView<'_>) {
        self.inner.live(view);
    }
    fn stamped(&mut self, stamps: &Stamps, late: bool) {
        if late && self.path.is_some() {
            if self.late.len() < LATE_TRACE_MAX {
                self.late.push(*stamps);
            } else {
                self.dropped += 1;
            }
        }
        self.inner.stamped(stamps, late);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinscal_pipeline::protocol::Silent;

    /// Each late sample comes out as one line: seq, pass and its stamps in slot order under
    /// the header's names; a run without a path writes nothing.
    #[test]
    fn the_late_trace_writes_each_late_sample_with_its_stamps() {
        let path = std::env::temp_dir().join(format!("sinscal-late-trace-{}.tsv", std::process::id()));
        let mut inner = Silent;
        let mut trace = LateTrace::new(&mut inner, Some(path.clone()));
        let mut stamps = Stamps::new(41, 2);
        // slots 0..=6: the source's out, then each stage's in and out
        for (k, t_ns) in stamps.t_ns.iter_mut().take(7).enumerate() {
            *t_ns = 1_000 + 10 * k as u64;
        }
        trace.stamped(&stamps, true);
        trace.stamped(&Stamps::new(42, 2), false);
        trace.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "seq\tpass\timu_out\tcompensator_in\tcompensator_out\tnavigator_in\tnavigator_out\testimator_in\testimator_out");
        assert_eq!(lines[1], "41\t2\t1000\t1010\t1020\t1030\t1040\t1050\t1060");
        assert_eq!(lines.len(), 2);

        let mut inner = Silent;
        let mut off = LateTrace::new(&mut inner, None);
        off.stamped(&stamps, true);
        assert!(off.late.is_empty());
        off.finish().unwrap();
    }
}
