//! The Zenoh bridge on loopback: `sinscal-bridge` republishes a pipeline's live views and
//! result sealed with a shared key, and `sinscal monitor --zenoh --plain` (another process, as
//! on another host) shows them; the result it prints is the calibration's. A Zenoh client
//! without the key (a session in this test) reads only ciphertext; samples it puts to the
//! bridge are dropped there, and samples forged where the monitor listens are refused by the
//! monitor. Only 127.0.0.1, no multicast scouting.

mod common;

use std::io::{BufRead, BufReader, Read};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use common::{command, fails_with, ok, s, scratch, sinscal_command as sinscal};
use sinscal::report::CalibrationResult;
use sinscal_services::service::bridge::key::ZenohKey;
use sinscal_services::service::bridge::seal::Sealer;
use sinscal_services::service::bridge::{self, BridgeResult, Role};
use zenoh::Wait;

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

/// A new key file `name` in `dir`, made as a user makes one.
fn new_key(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(name);
    ok(sinscal().args(["zenoh-key", "new"]).arg(&path).output().unwrap());
    path
}

/// Every line `reader` gives: each sent on as it comes, and all of them when it closes.
fn follow(reader: impl Read + Send + 'static) -> (mpsc::Receiver<String>, JoinHandle<Vec<String>>) {
    let (sender, receiver) = mpsc::channel();
    let all = std::thread::spawn(move || {
        BufReader::new(reader)
            .lines()
            .map_while(Result::ok)
            .inspect(|line| {
                let _ = sender.send(line.clone());
            })
            .collect()
    });
    (receiver, all)
}

/// A bridge of `pipeline` with `key` and `options`, once it has said where it publishes; what
/// it says after that is collected (a closed pipe would fail its next line).
fn start_bridge(pipeline: &str, key: &Path, options: &[&str]) -> (Reaper, JoinHandle<Vec<String>>) {
    let mut child = Reaper(bridge().args(["--pipeline", pipeline, "--once", "--zenoh-key", s(key)]).args(options).stderr(Stdio::piped()).spawn().unwrap());
    let mut said = BufReader::new(child.0.stderr.take().unwrap());
    let mut first = String::new();
    said.read_line(&mut first).unwrap();
    assert!(first.contains("sealed with the key"), "{first}");
    (child, std::thread::spawn(move || said.lines().map_while(Result::ok).collect()))
}

/// A `--plain` remote monitor, its output followed.
struct Monitor {
    child: Reaper,
    /// All of its stdout, when it closes.
    stdout: JoinHandle<Vec<String>>,
    /// Its stderr, line by line as it comes.
    said: mpsc::Receiver<String>,
    /// All of its stderr, when it closes.
    stderr: JoinHandle<Vec<String>>,
}

/// A `--plain` remote monitor of `pipeline` on `endpoint` with `key`.
fn start_monitor(pipeline: &str, endpoint: &str, key: &Path) -> Monitor {
    let mut child = Reaper(
        sinscal()
            .args(["monitor", "--plain", "--pipeline", pipeline, "--zenoh", endpoint, "--zenoh-key", s(key)])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let (_, stdout) = follow(child.0.stdout.take().unwrap());
    let (said, stderr) = follow(child.0.stderr.take().unwrap());
    Monitor { child, stdout, said, stderr }
}

/// Runs the calibration of `pipeline` and checks that the monitor's `result` line (in
/// `lines`, its whole output) is the result the calibration wrote.
fn calibrate_and_compare(dir: &Path, pipeline: &str, monitor: &mut Reaper, lines: JoinHandle<Vec<String>>) -> Vec<String> {
    let json = dir.join("result.json");
    ok(sinscal().args(["calibrate", "--config", "config/short.toml", "--pipeline", pipeline, "--json"]).arg(&json).output().unwrap());
    let lines = lines.join().unwrap();
    assert!(monitor.0.wait().unwrap().success(), "{lines:?}");
    assert!(lines.iter().any(|l| l.starts_with("pass ") && l.contains("Bg_x")), "no live estimate: {lines:?}");
    let result_line = lines.iter().find_map(|l| l.strip_prefix("result ")).unwrap_or_else(|| panic!("no result: {lines:?}"));
    let result: CalibrationResult = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let (remote, local) = (values(result_line), result.estimate.to_array());
    assert_eq!(remote.len(), local.len());
    for (r, l) in remote.iter().zip(local) {
        assert!((r - l).abs() <= 1e-8 * l.abs().max(1e-12), "remote {r} vs result {l}");
    }
    lines
}

/// A Zenoh client session of this test on `endpoint` (as another user's program would be).
fn client(endpoint: &str) -> zenoh::Session {
    bridge::open_session(Role::Monitor, &[], &[endpoint.to_owned()]).unwrap()
}

#[test]
fn a_remote_monitor_receives_the_live_views_and_the_result_over_zenoh_and_nobody_else_reads_or_writes_them() {
    let dir = scratch("bridge", "loopback");
    let key = new_key(&dir, "bridge.key");
    let pipeline = format!("bridge-{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let (mut bridge, said) = start_bridge(&pipeline, &key, &["--zenoh-listen", &endpoint]);
    // Another client of the bridge, without the key, subscribed to everything.
    let eavesdropper = client(&endpoint);
    let everything = eavesdropper.declare_subscriber("**").wait().unwrap();
    let mut monitor = start_monitor(&pipeline, &endpoint, &key);
    // A third client of the bridge forges results for a second before the run starts (the
    // subscriptions reach the bridge meanwhile): the bridge drops remote puts, so they never
    // reach the monitor, which would otherwise say it refused them.
    let forger = client(&endpoint);
    let result_key = format!("sinscal/{pipeline}/result");
    let forged = serde_json::to_vec(&BridgeResult { pipeline: pipeline.clone(), completed: false, estimate: None }).unwrap();
    let mut wrong_key = Sealer::new(&ZenohKey::generate().unwrap()).unwrap();
    for _ in 0..10 {
        forger.put(&result_key, forged.clone()).wait().unwrap();
        forger.put(&result_key, wrong_key.seal(&result_key, &forged).unwrap()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    calibrate_and_compare(&dir, &pipeline, &mut monitor.child, monitor.stdout);
    let monitor_stderr = monitor.stderr.join().unwrap();
    assert!(!monitor_stderr.iter().any(|l| l.contains("refused")), "a remote put reached the monitor through the bridge: {monitor_stderr:?}");
    let status = bridge.0.wait().unwrap();
    let said = said.join().unwrap();
    assert!(status.success(), "bridge: {said:?}");
    assert!(said.iter().any(|l| l.contains("ended")), "{said:?}");

    // The eavesdropper received the bridge's samples (and none of the forger's), and none of
    // them is JSON or names a parameter.
    let samples: Vec<(String, Vec<u8>)> =
        std::iter::from_fn(|| everything.try_recv().ok().flatten()).map(|sample| (sample.key_expr().to_string(), sample.payload().to_bytes().into_owned())).collect();
    assert!(samples.iter().any(|(key, _)| *key == format!("sinscal/{pipeline}/estimate")), "the eavesdropper got no estimate: {:?}", samples.len());
    assert!(samples.iter().any(|(key, _)| *key == format!("sinscal/{pipeline}/result")), "the eavesdropper got no result");
    for (key, payload) in &samples {
        assert!(serde_json::from_slice::<serde_json::Value>(payload).is_err(), "{key}: the payload is JSON");
        let text = String::from_utf8_lossy(payload);
        assert!(!text.contains("Bg_x") && !text.contains("completed") && !text.contains(&pipeline), "{key}: the payload shows its text: {text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn forged_samples_where_the_monitor_listens_are_refused_and_never_end_its_view() {
    let dir = scratch("bridge", "forged");
    let key = new_key(&dir, "bridge.key");
    let pipeline = format!("bridge-forged-{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    // This test is the Zenoh router the bridge and the monitor meet at, and the forger: a
    // router's own puts reach the monitor with no bridge in the way.
    let mut config = zenoh::Config::default();
    for (setting, value) in [("mode", "\"router\"".to_string()), ("scouting/multicast/enabled", "false".into()), ("listen/endpoints", format!("[\"{endpoint}\"]"))] {
        config.insert_json5(setting, &value).unwrap();
    }
    let router = zenoh::open(config).wait().unwrap();
    let (mut bridge, said) = start_bridge(&pipeline, &key, &["--zenoh-connect", &endpoint]);
    let mut monitor = start_monitor(&pipeline, &endpoint, &key);
    let result_key = format!("sinscal/{pipeline}/result");
    let forged = serde_json::to_vec(&BridgeResult { pipeline: pipeline.clone(), completed: false, estimate: None }).unwrap();
    let mut wrong_key = Sealer::new(&ZenohKey::generate().unwrap()).unwrap();
    // A plain result and one sealed with another key, again until the monitor says it
    // refused one (its subscription takes a moment to reach the router).
    let mut refused = false;
    for _ in 0..150 {
        router.put(&result_key, forged.clone()).wait().unwrap();
        router.put(&result_key, wrong_key.seal(&result_key, &forged).unwrap()).wait().unwrap();
        if monitor.said.recv_timeout(Duration::from_millis(200)).is_ok_and(|line| line.contains("refused")) {
            refused = true;
            break;
        }
    }
    assert!(refused, "the monitor never said it refused a forged sample");
    let lines = calibrate_and_compare(&dir, &pipeline, &mut monitor.child, monitor.stdout);
    assert!(!lines.iter().any(|l| l.starts_with("result none")), "the monitor took the forged result: {lines:?}");
    let stderr = monitor.stderr.join().unwrap().join("\n");
    let count: u64 = stderr
        .lines()
        .filter_map(|line| line.split_once("refused ")?.1.split_once(" Zenoh samples that were not sealed with the key"))
        .find_map(|(number, _)| number.parse().ok())
        .unwrap_or_else(|| panic!("no count of refused samples: {stderr}"));
    assert!(count >= 2, "{count} refused: {stderr}");
    assert!(bridge.0.wait().unwrap().success(), "bridge: {:?}", said.join().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `output` failed naming every needle, and shows no source path of the build machine.
fn fails_without_build_paths(output: Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(!stderr.contains(".cargo/registry"), "a build path in: {stderr}");
    fails_with(output, needles);
}

#[test]
fn without_a_private_key_file_neither_the_bridge_nor_the_monitor_starts() {
    let dir = scratch("bridge", "keys");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = bridge().args(["--pipeline", "bridge-nokey", "--zenoh-listen", &endpoint]).output().unwrap();
    fails_with(out, &["--zenoh-key"]);
    let out = sinscal().args(["monitor", "--plain", "--pipeline", "bridge-nokey", "--zenoh", &endpoint]).output().unwrap();
    fails_with(out, &["--zenoh-key"]);
    let open = new_key(&dir, "open.key");
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = bridge().args(["--pipeline", "bridge-nokey", "--zenoh-listen", &endpoint, "--zenoh-key", s(&open)]).output().unwrap();
    fails_with(out, &[s(&open), "0644", "--zenoh-key"]);
    let out = sinscal().args(["monitor", "--plain", "--pipeline", "bridge-nokey", "--zenoh", &endpoint, "--zenoh-key", s(&open)]).output().unwrap();
    fails_with(out, &[s(&open), "0644", "--zenoh-key"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_endpoints_are_refused_clearly() {
    let dir = scratch("bridge", "endpoints");
    let key = new_key(&dir, "bridge.key");
    let key = s(&key);
    let out = bridge().args(["--pipeline", "bridge-bad", "--zenoh-key", key, "--zenoh-listen", "nonsense"]).output().unwrap();
    fails_without_build_paths(out, &["--zenoh-listen", "nonsense", "not a Zenoh endpoint"]);
    let out = bridge().args(["--pipeline", "bridge-bad", "--zenoh-key", key]).output().unwrap();
    fails_with(out, &["--zenoh-listen", "--zenoh-connect"]);
    let out = sinscal().args(["monitor", "--plain", "--pipeline", "bridge-bad", "--zenoh", "tcp/nohost", "--zenoh-key", key]).output().unwrap();
    fails_without_build_paths(out, &["--zenoh", "tcp/nohost"]);
    // A port someone else holds, and a port nobody listens on.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", taken.local_addr().unwrap());
    let out = bridge().args(["--pipeline", "bridge-bad", "--zenoh-key", key, "--zenoh-listen", &endpoint]).output().unwrap();
    fails_without_build_paths(out, &[&endpoint, "Address already in use"]);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = sinscal().args(["monitor", "--plain", "--pipeline", "bridge-bad", "--zenoh", &endpoint, "--zenoh-key", key]).output().unwrap();
    fails_without_build_paths(out, &[&endpoint, "is a sinscal-bridge listening there?"]);
    let _ = std::fs::remove_dir_all(&dir);
}
