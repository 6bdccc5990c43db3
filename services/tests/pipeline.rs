//! The multi-process pipeline end to end: same bits as the in-process loop, every sample
//! counted, a killed service named and cleaned up after, two pipelines side by side.

use std::os::unix::fs::MetadataExt;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use sinscal::report::CalibrationResult;

mod common;
use common::{sinscal_command as sinscal, workspace};

fn scratch(name: &str) -> PathBuf {
    common::scratch("pipeline", name)
}

fn calibrate(config: &str, transport: &str, pipeline: Option<&str>, json: &Path) -> Output {
    let mut command = sinscal();
    command.args(["calibrate", "--config", config, "--transport", transport, "--json"]).arg(json);
    if let Some(name) = pipeline {
        command.args(["--pipeline", name]);
    }
    command.output().unwrap()
}

fn read_result(path: &Path) -> CalibrationResult {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Files a pipeline named `name` left under iceoryx2's directories.
fn leftovers(name: &str) -> Vec<PathBuf> {
    let prefix = sinscal_pipeline::names::PipelineName::new(name).unwrap().iceoryx_prefix();
    [PathBuf::from("/dev/shm"), sinscal_pipeline::run_state::iceoryx_root().unwrap()]
        .iter()
        .flat_map(|dir| walk(dir))
        .filter(|p| p.file_name().and_then(|f| f.to_str()).is_some_and(|f| f.starts_with(&prefix)))
        .collect()
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    entries
        .flatten()
        .flat_map(|e| {
            let path = e.path();
            if path.is_dir() {
                walk(&path)
            } else {
                vec![path]
            }
        })
        .collect()
}

/// Processes whose command line mentions `needle`.
fn processes_mentioning(needle: &str) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| std::fs::read(format!("/proc/{pid}/cmdline")).map(|c| String::from_utf8_lossy(&c).replace('\0', " ").contains(needle)).unwrap_or(false))
        .collect()
}

#[test]
fn iceoryx2_result_equals_in_process_bit_for_bit() {
    let dir = scratch("equal");
    let (iox, local) = (dir.join("iox.json"), dir.join("local.json"));
    let out = calibrate("config/swing.toml", "iceoryx2", None, &iox);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = calibrate("config/swing.toml", "in-process", None, &local);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (iox, local) = (read_result(&iox), read_result(&local));
    assert_eq!(iox.estimate, local.estimate);
    assert_eq!(iox.sigma, local.sigma);
    assert_eq!(iox.passes, local.passes);
    assert_eq!(iox.transport, "iceoryx2");
    // Every latency series counts every sample of every pass.
    let expected = iox.samples * iox.passes.len() as u64;
    for key in ["hop:imu->compensator", "hop:compensator->navigator", "hop:navigator->estimator", "stage:compensator", "stage:navigator", "stage:estimator", "end_to_end"]
    {
        let series = iox.latency_ns.get(key).unwrap_or_else(|| panic!("no series {key}"));
        assert_eq!(series.count, expected, "{key}");
        assert!(series.p50 <= series.p99 && series.p99 <= series.p999 && series.p999 <= series.max, "{key}: {series:?}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn threads_result_equals_in_process_bit_for_bit() {
    let dir = scratch("threads");
    let (threads, local) = (dir.join("threads.json"), dir.join("local.json"));
    assert!(calibrate("config/short.toml", "threads", None, &threads).status.success());
    assert!(calibrate("config/short.toml", "in-process", None, &local).status.success());
    let (threads, local) = (read_result(&threads), read_result(&local));
    assert_eq!(threads.estimate, local.estimate);
    assert_eq!(threads.latency_ns["end_to_end"].count, threads.samples * 2);
    let _ = std::fs::remove_dir_all(dir);
}

/// The extended model with Gauss-Markov bias states gives the same bits over threads as
/// in-process: estimate, sigma and covariance (the geometry included).
#[test]
fn extended_model_with_bias_states_is_bit_identical_over_threads() {
    let dir = scratch("extended-threads");
    let run = |transport: &str, json: &Path| {
        let mut command = sinscal();
        command.args(["calibrate", "--config", "config/short.toml", "--transport", transport, "--model", "extended", "-q", "--json"]).arg(json);
        command.args(["--gyro-bias-instability", "0.003", "--accel-bias-instability", "5", "--bias-correlation-s", "1000"]);
        let out = command.output().unwrap();
        assert!(out.status.success(), "{transport}: {}", String::from_utf8_lossy(&out.stderr));
        read_result(json)
    };
    let threads = run("threads", &dir.join("threads.json"));
    let local = run("in-process", &dir.join("local.json"));
    assert_eq!((threads.estimate, threads.sigma, threads.covariance), (local.estimate, local.sigma, local.covariance));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_killed_estimator_is_named_and_cleaned_up() {
    let name = format!("kill-{}", std::process::id());
    let dir = scratch("kill");
    let supervisor = sinscal()
        // Twelve passes: long enough (about 10 s) that the kill lands mid-run.
        .args(["calibrate", "--config", "config/swing.toml", "--passes", "12", "--pipeline", &name, "--json"])
        .arg(dir.join("never.json"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the estimator runs and has had time to connect, then SIGKILL it.
    let started = Instant::now();
    let estimator = loop {
        let found: Vec<u32> = processes_mentioning(&name)
            .into_iter()
            .filter(|pid| std::fs::read_to_string(format!("/proc/{pid}/comm")).is_ok_and(|c| c.trim() == "sinscal-estimat"))
            .collect();
        if let Some(pid) = found.first() {
            break *pid;
        }
        assert!(started.elapsed() < Duration::from_secs(20), "the estimator never started");
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(1500));
    let killed_at = Instant::now();
    // SAFETY: kill(2) on a pid this test found; no memory is involved.
    assert_eq!(unsafe { libc::kill(estimator as i32, libc::SIGKILL) }, 0);
    let output = supervisor.wait_with_output().unwrap();
    let took = killed_at.elapsed();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "the supervisor exited 0 after a service was killed");
    assert!(stderr.contains("sinscal-estimator") && stderr.contains("SIGKILL"), "stderr: {stderr}");
    assert!(took < Duration::from_secs(10), "took {took:?} to notice");
    assert!(processes_mentioning(&name).is_empty(), "services still running: {:?}", processes_mentioning(&name));
    assert!(leftovers(&name).is_empty(), "stale resources: {:?}", leftovers(&name));
    // The next run with the same name works without manual clean-up.
    let out = calibrate("config/short.toml", "iceoryx2", Some(&name), &dir.join("again.json"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(leftovers(&name).is_empty());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn two_pipelines_run_side_by_side() {
    let dir = scratch("two");
    let local = dir.join("local.json");
    assert!(calibrate("config/short.toml", "in-process", None, &local).status.success());
    let expected = read_result(&local);
    let names = [format!("side-a-{}", std::process::id()), format!("side-b-{}", std::process::id())];
    let runs: Vec<_> = names
        .iter()
        .map(|name| {
            sinscal()
                .args(["calibrate", "--config", "config/short.toml", "--pipeline", name, "--json"])
                .arg(dir.join(format!("{name}.json")))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (name, run) in names.iter().zip(runs) {
        let output = run.wait_with_output().unwrap();
        assert!(output.status.success(), "{name}: {}", String::from_utf8_lossy(&output.stderr));
        assert_eq!(read_result(&dir.join(format!("{name}.json"))).estimate, expected.estimate, "{name}");
        assert!(leftovers(name).is_empty(), "{name}: {:?}", leftovers(name));
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// `sinscal latency` paces the pipeline and reports every series, the baseline hop and the
/// late-sample count for every sample (the figures themselves belong in BENCHMARKS.md).
#[test]
fn latency_command_reports_every_series() {
    let dir = scratch("latency");
    for transport in ["iceoryx2", "threads"] {
        let json = dir.join(format!("{transport}.json"));
        let out = sinscal()
            .args(["latency", "--rate-hz", "200", "--seconds", "3", "--config", "config/short.toml", "--transport", transport, "--json"])
            .arg(&json)
            .output()
            .unwrap();
        assert!(out.status.success(), "{transport}: {}", String::from_utf8_lossy(&out.stderr));
        let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(result["samples"], 600, "{transport}");
        assert!(result["late_samples"].as_u64().is_some(), "{transport}");
        for key in ["end_to_end", "baseline_hop", "hop:imu->compensator", "hop:compensator->navigator", "hop:navigator->estimator", "stage:estimator"] {
            assert_eq!(result["latency_ns"][key]["count"], 600, "{transport} {key}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The README's main command names `config/swing.toml` and relies on the iceoryx2 settings:
/// both must work from any working directory (here a scratch directory with no `config/`).
#[test]
fn shipped_config_runs_from_another_directory() {
    let dir = scratch("elsewhere");
    let json = dir.join("result.json");
    let out = Command::new(env!("CARGO_BIN_EXE_sinscal"))
        .current_dir(&dir)
        .env("IOX2_LOG_LEVEL", "Error")
        .args(["calibrate", "--config", "config/short.toml", "--passes", "1", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("built-in copy"), "the fallback must be announced: {stderr}");
    assert_eq!(stderr.matches("built-in copy").count(), 1, "announced once: {stderr}");
    assert_eq!(read_result(&json).passes.len(), 1);
    let missing = Command::new(env!("CARGO_BIN_EXE_sinscal")).current_dir(&dir).args(["calibrate", "--config", "config/nope.toml"]).output().unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("config/nope.toml"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A calibration long enough (twelve swing passes, about 10 s) that a fault lands mid-run,
/// started with the hang timeout cut to `hang_s` seconds once the services have started.
fn long_run(name: &str, hang_s: &str) -> std::process::Child {
    sinscal()
        .args(["calibrate", "--config", "config/swing.toml", "--passes", "12", "--pipeline", name])
        .env("SINSCAL_HANG_TIMEOUT_S", hang_s)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until the run `name` is under way (its estimator reports progress).
fn wait_until_running(name: &str) {
    let progress = sinscal_services::service::pipeline_run::run_directory::runs_root().unwrap().join(name).join("progress");
    let started = Instant::now();
    while std::fs::metadata(&progress).map(|m| m.len()).unwrap_or(0) == 0 {
        assert!(started.elapsed() < Duration::from_secs(60), "the run {name} never made progress");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The pid of the service `comm` (as /proc shows it, at most 15 bytes) of pipeline `name`.
fn service_pid(name: &str, comm: &str) -> u32 {
    let pids: Vec<u32> =
        processes_mentioning(name).into_iter().filter(|pid| std::fs::read_to_string(format!("/proc/{pid}/comm")).is_ok_and(|c| c.trim() == comm)).collect();
    *pids.first().unwrap_or_else(|| panic!("no {comm} in pipeline {name}"))
}

fn signal(pid: u32, signal: i32) {
    // SAFETY: kill(2) on a pid this test found; no memory is involved.
    assert_eq!(unsafe { libc::kill(pid as i32, signal) }, 0);
}

/// The supervisor's last line: the error it ended with.
fn final_error(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).lines().rfind(|l| l.starts_with("sinscal: error")).unwrap_or_default().to_string()
}

/// Signals one service mid-run; returns the supervisor's output, after checking that it
/// failed and left nothing behind.
fn fault_service(tag: &str, comm: &str, sig: i32) -> Output {
    let name = format!("{tag}-{}", std::process::id());
    let run = long_run(&name, "2");
    wait_until_running(&name);
    signal(service_pid(&name, comm), sig);
    let output = run.wait_with_output().unwrap();
    assert!(!output.status.success(), "exit 0 after a fault");
    assert!(processes_mentioning(&name).is_empty(), "services still running: {:?}", processes_mentioning(&name));
    assert!(leftovers(&name).is_empty(), "stale resources: {:?}", leftovers(&name));
    output
}

#[test]
fn a_stopped_navigator_is_blamed_on_the_navigator() {
    let output = fault_service("stop-nav", "sinscal-navigat", libc::SIGSTOP);
    let error = final_error(&output);
    assert!(error.contains("service sinscal-navigator (pid") && error.contains("hung") && error.contains("stopped"), "{error}");
}

#[test]
fn a_terminated_navigator_is_blamed_on_the_navigator() {
    let output = fault_service("term-nav", "sinscal-navigat", libc::SIGTERM);
    let error = final_error(&output);
    assert!(error.contains("service sinscal-navigator (pid") && error.contains("SIGTERM"), "{error}");
}

/// No file of a running pipeline can be written by another user (iceoryx2 makes its node
/// counter 0666; the pipeline restricts it to 0600).
#[test]
fn no_file_of_a_running_pipeline_is_writable_by_group_or_others() {
    let name = format!("modes-{}", std::process::id());
    let run = long_run(&name, "60");
    wait_until_running(&name);
    let modes: Vec<(PathBuf, u32)> = leftovers(&name).into_iter().filter_map(|p| std::fs::symlink_metadata(&p).ok().map(|m| (p, m.mode() & 0o7777))).collect();
    signal(run.id(), libc::SIGTERM);
    let output = run.wait_with_output().unwrap();
    assert!(leftovers(&name).is_empty(), "stale resources: {:?}; {}", leftovers(&name), String::from_utf8_lossy(&output.stderr));
    let counter: Vec<_> = modes.iter().filter(|(p, _)| p.to_string_lossy().ends_with(".global_mgmt")).collect();
    assert!(counter.len() == 1 && counter[0].1 == 0o600, "the node counter: {:?} mode {:o}", counter.first().map(|c| &c.0), counter.first().map_or(0, |c| c.1));
    let open: Vec<String> = modes.iter().filter(|(_, mode)| mode & 0o022 != 0).map(|(p, mode)| format!("{} {mode:o}", p.display())).collect();
    assert!(open.is_empty(), "writable by group or others: {open:?}");
}

#[test]
fn an_interrupted_navigator_is_reported_as_interrupted_not_terminated() {
    let output = fault_service("int-nav", "sinscal-navigat", libc::SIGINT);
    let error = final_error(&output);
    assert!(error.contains("service sinscal-navigator (pid") && error.contains("SIGINT") && !error.contains("SIGTERM"), "{error}");
}

#[test]
fn a_killed_supervisor_takes_its_services_along_and_the_next_run_cleans_up() {
    let name = format!("kill-sup-{}", std::process::id());
    let run = long_run(&name, "20");
    wait_until_running(&name);
    let pid = run.id();
    signal(pid, libc::SIGKILL);
    let output = run.wait_with_output().unwrap();
    assert_eq!(output.status.signal(), Some(libc::SIGKILL));
    let killed_at = Instant::now();
    while !processes_mentioning(&name).is_empty() {
        assert!(killed_at.elapsed() < Duration::from_secs(5), "services outlived their supervisor: {:?}", processes_mentioning(&name));
        std::thread::sleep(Duration::from_millis(20));
    }
    // SIGKILL leaves dead nodes and their files: the next run, of any name, removes them.
    assert!(!leftovers(&name).is_empty(), "a SIGKILLed run left nothing: the test shows nothing");
    let dir = scratch("kill-sup");
    let out = calibrate("config/short.toml", "iceoryx2", Some(&format!("next-{}", std::process::id())), &dir.join("next.json"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("removed what dead run {name} left (supervisor pid {pid} gone)")), "{stderr}");
    assert!(leftovers(&name).is_empty(), "not cleaned: {:?}", leftovers(&name));
    assert!(!sinscal_services::service::pipeline_run::run_directory::runs_root().unwrap().join(&name).exists());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn sighup_stops_the_services_and_cleans_up() {
    let name = format!("hup-{}", std::process::id());
    let run = long_run(&name, "20");
    wait_until_running(&name);
    signal(run.id(), libc::SIGHUP);
    let output = run.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(1), "{output:?}");
    assert!(final_error(&output).contains("interrupted by SIGHUP"), "{}", final_error(&output));
    assert!(processes_mentioning(&name).is_empty(), "{:?}", processes_mentioning(&name));
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}

#[test]
fn a_pipeline_name_in_use_is_refused_at_once() {
    let name = format!("in-use-{}", std::process::id());
    let mut first = long_run(&name, "20");
    let first_pid = first.id();
    wait_until_running(&name);
    let dir = scratch("in-use");
    let second = calibrate("config/short.toml", "iceoryx2", Some(&name), &dir.join("second.json"));
    let still_running = first.try_wait().unwrap().is_none();
    signal(first.id(), libc::SIGINT);
    let first = first.wait_with_output().unwrap();
    assert!(still_running, "the first run did not survive the second: {}", String::from_utf8_lossy(&first.stderr));
    assert!(!second.status.success());
    let error = final_error(&second);
    assert!(error.contains(&format!("pipeline {name} is in use by sinscal pid {}", first_pid)), "{error}");
    assert!(final_error(&first).contains("interrupted by SIGINT"), "the first run was disturbed: {}", final_error(&first));
    assert!(leftovers(&name).is_empty());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn speed_out_of_range_or_without_realtime_is_refused() {
    let dir = scratch("speed");
    let recording = dir.join("short.bin");
    let out = sinscal().args(["simulate", "--config", "config/short.toml", "--out"]).arg(&recording).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for speed in ["0", "1e-25", "-1", "inf", "NaN", "1e9"] {
        let out = sinscal().args(["calibrate", "--replay"]).arg(&recording).args(["--realtime", "--speed", speed]).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "--speed {speed}: {stderr}");
        assert!(stderr.contains("--speed") && stderr.contains("must be in [0.001, 10000]") && !stderr.contains("panicked"), "--speed {speed}: {stderr}");
    }
    let out = sinscal().args(["calibrate", "--replay"]).arg(&recording).args(["--speed", "2"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--realtime"), "{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(dir);
}

/// A slow real-time replay sends a sample every 2 s, longer than the (test) hang timeout of
/// 1 s: the allowance grows with the sample period, so no hang is reported while samples flow.
#[test]
fn a_slow_realtime_replay_is_not_a_hang() {
    let dir = scratch("slow");
    let recording = dir.join("short.bin");
    assert!(sinscal().args(["simulate", "--config", "config/short.toml", "--out"]).arg(&recording).output().unwrap().status.success());
    let name = format!("slow-{}", std::process::id());
    let run = sinscal()
        .args(["calibrate", "--replay"])
        .arg(&recording)
        .args(["--realtime", "--speed", "0.005", "--pipeline", &name])
        .env("SINSCAL_HANG_TIMEOUT_S", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Long enough for three samples at 0.5 Hz once the services are up.
    let started = Instant::now();
    while processes_mentioning(&name).len() < 4 {
        assert!(started.elapsed() < Duration::from_secs(30), "the services never started");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(5));
    signal(run.id(), libc::SIGINT);
    let output = run.wait_with_output().unwrap();
    let error = final_error(&output);
    assert!(error.contains("interrupted by SIGINT") && !error.contains("hung"), "{error}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn options_that_do_not_apply_are_refused() {
    let cases: [&[&str]; 5] = [
        &["calibrate", "--transport", "in-process", "--spin"],
        &["calibrate", "--transport", "in-process", "--pipeline", "p"],
        &["calibrate", "--transport", "threads", "--pipeline", "p"],
        &["calibrate", "--speed", "2"],
        &["service", "compensator", "--pipeline", "p", "--result", "r.json"],
    ];
    for args in cases {
        let out = sinscal().args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        let flag = args.iter().rev().find(|a| a.starts_with("--")).unwrap();
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
    }
    // Each service binary takes only its own options.
    for (binary, foreign) in [
        (env!("CARGO_BIN_EXE_sinscal-compensator"), "--result"),
        (env!("CARGO_BIN_EXE_sinscal-navigator"), "--result"),
        (env!("CARGO_BIN_EXE_sinscal-imu-sim"), "--recording"),
        (env!("CARGO_BIN_EXE_sinscal-estimator"), "--max-samples"),
        // The config overrides too: each service takes those its stage reads.
        (env!("CARGO_BIN_EXE_sinscal-compensator"), "--latitude"),
        (env!("CARGO_BIN_EXE_sinscal-navigator"), "--passes"),
        (env!("CARGO_BIN_EXE_sinscal-navigator"), "--arw"),
        (env!("CARGO_BIN_EXE_sinscal-imu-sim"), "--model"),
        (env!("CARGO_BIN_EXE_sinscal-replay"), "--latitude"),
        (env!("CARGO_BIN_EXE_sinscal-record"), "--passes"),
    ] {
        let out = Command::new(binary).args(["--pipeline", "p", foreign, "x"]).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(&format!("unexpected argument '{foreign}'")), "{binary} {foreign}: {stderr}");
    }
}

/// The four services started by hand, as the README shows: each says what it waits for,
/// and at the end what it wrote.
#[test]
fn services_started_by_hand_say_what_they_wait_for_and_wrote() {
    let name = format!("by-hand-{}", std::process::id());
    let dir = scratch("by-hand");
    let result = dir.join("result.json");
    let start = |binary: &str, extra: &[&str]| {
        Command::new(binary)
            .current_dir(workspace())
            .env("IOX2_LOG_LEVEL", "Error")
            .args(["--pipeline", &name])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let result_arg = result.to_str().unwrap();
    let services = [
        ("estimator", start(env!("CARGO_BIN_EXE_sinscal-estimator"), &["--config", "config/short.toml", "--result", result_arg])),
        ("navigator", start(env!("CARGO_BIN_EXE_sinscal-navigator"), &["--config", "config/short.toml"])),
        ("compensator", start(env!("CARGO_BIN_EXE_sinscal-compensator"), &["--config", "config/short.toml"])),
        ("imu-sim", start(env!("CARGO_BIN_EXE_sinscal-imu-sim"), &["--config", "config/short.toml"])),
    ];
    for (service, child) in services {
        let output = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "{service}: {stderr}");
        assert!(stderr.contains(&format!("sinscal-{service}: pipeline {name}: waiting for")), "{service}: {stderr}");
        assert!(stderr.contains(&format!("sinscal-{service}: done: ")), "{service}: {stderr}");
        if service == "estimator" {
            assert!(stderr.contains(&format!("wrote the result of 2 pass(es) of 52800 samples to {result_arg}")), "{stderr}");
        }
    }
    assert_eq!(read_result(&result).passes.len(), 2);
}

/// A diverging run (a MEMS-grade gyro bias of 100 deg/h on the RLG tuning of the short scheme) fails on every transport with the estimator's message, naming the pass
/// and the data time, and writes no JSON; iceoryx2 leaves nothing behind.
#[test]
fn a_diverging_run_fails_on_every_transport_and_writes_no_result() {
    let dir = scratch("diverge");
    let short = std::fs::read_to_string(workspace().join("config/short.toml")).unwrap();
    let scheme = workspace().join("config/schemes/short.toml");
    let mems = short
        .lines()
        .map(|line| match line {
            l if l.starts_with("scheme =") => format!("scheme = {:?}", scheme.display().to_string()),
            l if l.starts_with("gyro_bias_deg_per_h") => "gyro_bias_deg_per_h = [100.0, -100.0, 50.0]".to_string(),
            l => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let config = dir.join("mems.toml");
    std::fs::write(&config, mems).unwrap();
    let name = format!("diverge-{}", std::process::id());
    for (transport, pipeline) in [("in-process", None), ("threads", None), ("iceoryx2", Some(name.as_str()))] {
        let json = dir.join(format!("{transport}.json"));
        let out = calibrate(config.to_str().unwrap(), transport, pipeline, &json);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{transport}: exit 0 on a diverging run");
        let last = stderr.lines().last().unwrap_or_default();
        assert!(last.contains("diverged in pass 1 at data time") && last.contains("likely cause"), "{transport}: {stderr}");
        assert!(!json.exists(), "{transport}: a result was written");
    }
    assert!(processes_mentioning(&name).is_empty() && leftovers(&name).is_empty());
    let _ = std::fs::remove_dir_all(dir);
}

/// An output path that cannot be written is refused before the run, naming the option.
#[test]
fn an_unwritable_output_path_is_refused_before_the_run() {
    let dir = scratch("unwritable");
    let file = dir.join("no-such-directory").join("out");
    // A directory option whose parent is a file: no directory can be made there, even by root.
    std::fs::write(dir.join("a-file"), "").unwrap();
    let plots = dir.join("a-file").join("plots");
    let calibrate = ["calibrate", "--config", "config/swing.toml", "--transport", "in-process"];
    let navigate = ["navigate", "--calibration", "result.json", "--recording", "validation.bin"];
    let montecarlo = ["montecarlo", "--config", "config/short.toml", "--runs", "2"];
    let cases: [(&[&str], &str, &Path); 13] = [
        (&calibrate, "--json", &file),
        (&["calibrate", "--config", "config/swing.toml", "--transport", "threads"], "--hlog", &file),
        (&calibrate, "--history", &file),
        (&calibrate, "--report", &file),
        (&calibrate, "--plots", &plots),
        (&navigate, "--json", &file),
        (&navigate, "--report", &file),
        (&navigate, "--plots", &plots),
        (&montecarlo, "--json", &file),
        (&montecarlo, "--csv", &file),
        (&montecarlo, "--plots", &plots),
        (&["noise", "still.bin"], "--plot", &plots),
        (&["plan", "--scheme", "z_only"], "--json", &file),
    ];
    for (command, option, path) in cases {
        let out = sinscal().args(command).arg(option).arg(path).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(option) && stderr.contains(&*path.to_string_lossy()), "{command:?} {option}: {stderr}");
        // The check comes first: no run, so no result table.
        assert!(out.stdout.is_empty(), "{command:?} {option}: {}", String::from_utf8_lossy(&out.stdout));
    }
    let _ = std::fs::remove_dir_all(dir);
}
