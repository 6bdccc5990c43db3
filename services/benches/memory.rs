//! Peak memory against the length of the data: a still/dwell scheme at 1 kHz, simulated to
//! a binary recording of 1 hour and of 10 hours, each replayed (in-process and over
//! iceoryx2) and calibrated straight from the simulator, one pass each. Every pass streams
//! its samples, so the peak resident set must not grow with the recording: the bench fails
//! if the longer one's peak exceeds 1.5x the shorter one's. Figures in BENCHMARKS.md.
//!
//! `cargo bench -p sinscal-services --bench memory` (hours from `SINSCAL_MEMORY_BENCH_HOURS`,
//! default `1,10`; the recordings, 64 bytes a sample: 230 MB an hour, go to the temp
//! directory and are deleted after each run).
//!
//! Peak RSS is the child's `ru_maxrss` from `wait4`, as `/usr/bin/time -v` reports it
//! ("Maximum resident set size"): for an iceoryx2 run, the largest of the supervisor and
//! its services.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const RATE_HZ: f64 = 1000.0;
/// Bytes per sample in a binary recording (eight f64) plus block framing, rounded up.
const BYTES_PER_SAMPLE: f64 = 64.1;
/// The largest peak allowed for the longest recording, as a multiple of the shortest's.
const MAX_GROWTH: f64 = 1.5;
/// Still at the start (the alignment window), then a turn about z and one about x, each
/// followed by a dwell; the last dwell fills the rest of the hours asked for.
const FIRST_DWELL_S: f64 = 300.0;
const TURN_S: f64 = 10.0;

fn scheme(total_s: f64) -> String {
    let last_dwell_s = total_s - 2.0 * FIRST_DWELL_S - 2.0 * TURN_S;
    format!(
        "rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = {FIRST_DWELL_S}\n\
         [[segment]]\ntype = \"dwell\"\n\
         [[segment]]\ntype = \"rotate\"\naxis = \"z\"\nangle_deg = 90.0\n\
         [[segment]]\ntype = \"dwell\"\n\
         [[segment]]\ntype = \"rotate\"\naxis = \"x\"\nangle_deg = 90.0\n\
         [[segment]]\ntype = \"dwell\"\nseconds = {last_dwell_s}\n"
    )
}

const CONFIG: &str = "name = \"memory-bench\"\nscheme = \"scheme.toml\"\nsample_rate_hz = 1000.0\nseed = 1\n\
                      [site]\nlatitude_deg = 34.0\nheight_m = 400.0\n[calibration]\npasses = 1\n";

/// Run `sinscal ARGS` to the end; its peak RSS in MiB. The child is reaped by `wait4`, which
/// also gives its peak RSS, not by `Child::wait`.
#[allow(clippy::zombie_processes)]
fn peak_rss_mib(args: &[&str]) -> f64 {
    let child =
        Command::new(env!("CARGO_BIN_EXE_sinscal")).env("IOX2_LOG_LEVEL", "Error").args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("start sinscal");
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value; wait4 fills it for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pid is our child's, not yet waited for; the pointers are to live locals.
    let waited = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert_eq!(waited, child.id() as libc::pid_t, "wait4 failed");
    assert!(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "sinscal {} failed (status {status})", args.join(" "));
    usage.ru_maxrss as f64 / 1024.0
}

fn available_bytes(dir: &Path) -> f64 {
    let Ok(path) = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()) else { return 0.0 };
    // SAFETY: an all-zero statvfs is a valid value; the path is NUL-terminated.
    let mut stat: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: both pointers are to live locals.
    if unsafe { libc::statvfs(path.as_ptr(), &mut stat) } != 0 {
        return 0.0;
    }
    stat.f_bavail as f64 * stat.f_frsize as f64
}

fn s(path: &Path) -> &str {
    path.to_str().expect("a UTF-8 temp path")
}

fn main() {
    let hours: Vec<f64> = std::env::var("SINSCAL_MEMORY_BENCH_HOURS")
        .unwrap_or_else(|_| "1,10".into())
        .split(',')
        .map(|h| h.trim().parse().expect("SINSCAL_MEMORY_BENCH_HOURS: comma-separated hours"))
        .collect();
    let dir: PathBuf = std::env::temp_dir().join(format!("sinscal-memory-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("create the bench directory");
    let (config, recording) = (dir.join("config.toml"), dir.join("recording.bin"));
    std::fs::write(&config, CONFIG).expect("write the config");
    println!(
        "{:>6} {:>11} {:>10} | peak RSS, MiB: {:>9} {:>18} {:>18} {:>20}",
        "hours", "samples", "file, MB", "simulate", "replay in-process", "replay iceoryx2", "simulated in-process"
    );
    let mut rows = Vec::new();
    for h in hours {
        let needed = h * 3600.0 * RATE_HZ * BYTES_PER_SAMPLE;
        let available = available_bytes(&dir);
        assert!(needed < 0.9 * available, "{h} h needs {:.1} GB in {}, {:.1} GB free: ask for fewer hours", needed / 1e9, dir.display(), available / 1e9);
        std::fs::write(dir.join("scheme.toml"), scheme(h * 3600.0)).expect("write the scheme");
        let simulate = peak_rss_mib(&["simulate", "--config", s(&config), "--out", s(&recording)]);
        let bytes = std::fs::metadata(&recording).expect("the recording").len() as f64;
        let replay = ["calibrate", "--config", s(&config), "--replay", s(&recording), "--passes", "1", "--transport"];
        let in_process = peak_rss_mib(&[&replay[..], &["in-process"]].concat());
        let iceoryx2 = peak_rss_mib(&[&replay[..], &["iceoryx2"]].concat());
        let _ = std::fs::remove_file(&recording);
        let simulated = peak_rss_mib(&["calibrate", "--config", s(&config), "--transport", "in-process"]);
        println!("{h:>6} {:>11.0} {:>10.0} |                {simulate:>9.1} {in_process:>18.1} {iceoryx2:>18.1} {simulated:>20.1}", h * 3600.0 * RATE_HZ, bytes / 1e6);
        rows.push([simulate, in_process, iceoryx2, simulated]);
    }
    let _ = std::fs::remove_dir_all(&dir);
    if let (Some(first), Some(last)) = (rows.first(), rows.last()) {
        let growth = (0..4).map(|i| last[i] / first[i]).fold(0.0, f64::max);
        println!("largest growth of the peak from the shortest to the longest recording: {growth:.3}x (limit {MAX_GROWTH}x)");
        assert!(growth <= MAX_GROWTH, "peak memory grew {growth:.3}x with the recording's length");
    }
}
