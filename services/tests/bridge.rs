//! The Zenoh bridge on loopback: `sinscal-bridge` republishes a pipeline's live views and
//! result, and `sinscal monitor --zenoh --plain` (another process, as on another host) shows
//! them; the result it prints is the calibration's. Only 127.0.0.1, no multicast scouting.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use common::{command, fails_with, ok, scratch, sinscal_command as sinscal};
use sinscal::report::CalibrationResult;

fn bridge() -> Command {
    command(env!("CARGO_BIN_EXE_sinscal-bridge"))
}

/// A TCP port on 127.0.0.1 nobody listened on a moment ago.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Kills `child` if a failed assertion leaves it running.
struct Reaper(Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The 24 values of a `NAME VALUE +- SIGMA, ...` list.
fn values(text: &str) -> Vec<f64> {
    text.split(", ").map(|item| item.split(' ').nth(1).unwrap().parse().unwrap()).collect()
}

#[test]
fn a_remote_monitor_receives_the_live_views_and_the_result_over_zenoh() {
    let dir = scratch("bridge", "loopback");
    let (pipeline, json) = (format!("bridge-{}", std::process::id()), dir.join("result.json"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut bridge = Reaper(bridge().args(["--pipeline", &pipeline, "--once", "--zenoh-listen", &endpoint]).stderr(Stdio::piped()).spawn().unwrap());
    // The bridge says so once it listens.
    let mut said = BufReader::new(bridge.0.stderr.take().unwrap());
    let mut first = String::new();
    said.read_line(&mut first).unwrap();
    assert!(first.contains(&endpoint), "{first}");
    // Keep reading what it says (a closed pipe would fail its next line).
    let said = std::thread::spawn(move || said.lines().map_while(Result::ok).collect::<Vec<_>>());
    let mut monitor = Reaper(sinscal().args(["monitor", "--plain", "--pipeline", &pipeline, "--zenoh", &endpoint]).stdout(Stdio::piped()).spawn().unwrap());
    let lines = BufReader::new(monitor.0.stdout.take().unwrap()).lines();
    // Give the monitor's subscription time to reach the bridge before the run starts.
    std::thread::sleep(std::time::Duration::from_secs(1));
    ok(sinscal().args(["calibrate", "--config", "config/short.toml", "--pipeline", &pipeline, "--json"]).arg(&json).output().unwrap());
    let lines: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(monitor.0.wait().unwrap().success(), "{lines:?}");
    let status = bridge.0.wait().unwrap();
    let said = said.join().unwrap();
    assert!(status.success(), "bridge: {said:?}");
    assert!(said.iter().any(|l| l.contains("ended")), "{said:?}");
    assert!(lines.iter().any(|l| l.starts_with("pass ") && l.contains("Bg_x")), "no live estimate: {lines:?}");
    let result_line = lines.iter().find_map(|l| l.strip_prefix("result ")).unwrap_or_else(|| panic!("no result: {lines:?}"));
    let result: CalibrationResult = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let (remote, local) = (values(result_line), result.estimate.to_array());
    assert_eq!(remote.len(), local.len());
    for (r, l) in remote.iter().zip(local) {
        assert!((r - l).abs() <= 1e-8 * l.abs().max(1e-12), "remote {r} vs result {l}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_endpoints_are_refused_clearly() {
    let out = bridge().args(["--pipeline", "bridge-bad", "--zenoh-listen", "nonsense"]).output().unwrap();
    fails_with(out, &["--zenoh-listen", "nonsense", "not a Zenoh endpoint"]);
    let out = bridge().args(["--pipeline", "bridge-bad"]).output().unwrap();
    fails_with(out, &["--zenoh-listen", "--zenoh-connect"]);
    let out = sinscal().args(["monitor", "--plain", "--pipeline", "bridge-bad", "--zenoh", "tcp/nohost"]).output().unwrap();
    fails_with(out, &["--zenoh", "tcp/nohost"]);
}
