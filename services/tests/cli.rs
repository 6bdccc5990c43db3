//! The command line as a new user meets it: paths from any directory, the shipped configs,
//! shell completions and the man page.

mod common;

use common::{fails_with, ok, s, scratch, sinscal_command};

/// `sinscal ARGS` run from `dir`.
fn sinscal_in(dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    sinscal_command().current_dir(dir).args(args).output().unwrap()
}

#[test]
fn plan_names_a_shipped_scheme_by_its_repository_path_from_another_directory() {
    let dir = scratch("cli", "plan-elsewhere");
    let out = ok(sinscal_in(&dir, &["plan", "--scheme", "config/schemes/z_only.toml"]));
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("NOT CALIBRATED") && stdout.contains("5480 s"), "{stdout}");
    assert!(stderr.contains("scheme config/schemes/z_only.toml not found from") && stderr.contains("using the shipped scheme"), "{stderr}");
    fails_with(sinscal_in(&dir, &["plan", "--scheme", "config/schemes/none.toml"]), &["config/schemes/none.toml", "no shipped scheme of that name"]);
}

#[test]
fn a_copied_and_edited_config_finds_its_scheme_next_to_it_then_among_the_shipped_ones() {
    let dir = scratch("cli", "copied-config");
    let shown = ok(sinscal_in(&dir, &["config", "show", "short"]));
    let text = String::from_utf8(shown.stdout).unwrap();
    assert!(text.contains("scheme = \"schemes/short.toml\""), "{text}");
    let edited = text.replace("latitude_deg = 34.0", "latitude_deg = 45.0");
    assert_ne!(edited, text, "the shipped short.toml's latitude line changed");
    std::fs::write(dir.join("short.toml"), edited).unwrap();
    let json = dir.join("result.json");
    let args = ["calibrate", "--config", "short.toml", "--passes", "1", "--transport", "in-process", "--json", s(&json)];
    let out = ok(sinscal_in(&dir, &args));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("scheme schemes/short.toml not found next to short.toml"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.lines().any(|line| line.starts_with("param") && line.contains("preset") && line.contains("rel.err %")), "{stdout}");
    let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(result["provenance"]["site"]["latitude_deg"].as_f64(), Some(45.0), "the edited config was not the one run");
    assert_eq!(result["samples"].as_u64(), Some(52_800), "the shipped short scheme is 528 s at 100 Hz");
    // A scheme file next to the config is the one used, even when a shipped one has its name.
    std::fs::create_dir_all(dir.join("schemes")).unwrap();
    std::fs::write(dir.join("schemes/short.toml"), "rate_deg_per_s = -1.0\n").unwrap();
    fails_with(sinscal_in(&dir, &args), &["short.toml: scheme: schemes/short.toml"]);
}

#[test]
fn config_show_prints_a_shipped_scheme_by_name_and_refuses_an_unknown_one() {
    let dir = scratch("cli", "config-show");
    let listing = String::from_utf8(ok(sinscal_in(&dir, &["config", "list"])).stdout).unwrap();
    for name in ["config/swing.toml", "config/grades/mems.toml", "config/schemes/z_only.toml"] {
        assert!(listing.lines().any(|line| line.starts_with(name)), "{name} not in {listing}");
    }
    let z_only = String::from_utf8(ok(sinscal_in(&dir, &["config", "show", "z_only"])).stdout).unwrap();
    let shipped = std::fs::read_to_string(common::workspace().join("config/schemes/z_only.toml")).unwrap();
    assert_eq!(z_only, shipped);
    fails_with(sinscal_in(&dir, &["config", "show", "no_such_case"]), &["no_such_case", "not a shipped config or scheme"]);
}

#[test]
fn completions_for_each_shell_name_the_subcommands_and_parse() {
    let dir = scratch("cli", "completions");
    for (shell, checker) in [("bash", Some(("bash", "-n"))), ("zsh", Some(("zsh", "-n"))), ("fish", Some(("fish", "--no-execute")))] {
        let script = ok(sinscal_in(&dir, &["completions", shell])).stdout;
        let text = String::from_utf8(script.clone()).unwrap();
        for subcommand in ["calibrate", "navigate", "montecarlo", "config", "completions", "man"] {
            assert!(text.contains(subcommand), "{shell}: no {subcommand}");
        }
        assert!(text.contains("replay") && text.contains("gyro-units"), "{shell}: calibrate's options missing");
        // Parsed by the shell itself where it is installed (syntax only, nothing run).
        if let Some((program, flag)) = checker {
            let path = dir.join(format!("sinscal.{shell}"));
            std::fs::write(&path, &script).unwrap();
            if let Ok(out) = std::process::Command::new(program).arg(flag).arg(&path).output() {
                assert!(out.status.success(), "{program} {flag}: {}", String::from_utf8_lossy(&out.stderr));
            }
        }
    }
    fails_with(sinscal_in(&dir, &["completions", "tcsh"]), &["tcsh"]);
}

#[test]
fn the_man_page_is_roff_naming_every_subcommand() {
    let dir = scratch("cli", "man");
    let page = String::from_utf8(ok(sinscal_in(&dir, &["man"])).stdout).unwrap();
    assert!(page.contains(".TH sinscal 1") && page.contains(".SH NAME") && page.contains(".SH SUBCOMMANDS"), "{page}");
    for subcommand in ["calibrate", "plan", "navigate", "noise", "monitor", "montecarlo", "config", "completions"] {
        assert!(page.contains(&format!("sinscal\\-{subcommand}")) || page.contains(subcommand), "no {subcommand}");
    }
}

#[test]
fn calibrate_help_groups_its_options_and_points_into_the_repository() {
    let dir = scratch("cli", "help");
    let help = String::from_utf8(ok(sinscal_in(&dir, &["calibrate", "--help"])).stdout).unwrap();
    let headings: Vec<&str> = help.lines().filter(|line| !line.starts_with(' ') && line.ends_with(':')).collect();
    assert_eq!(headings, ["Options:", "Input:", "Output:", "Filter and alignment:", "Pipeline:", "Messages:"], "{help}");
    assert!(!help.contains("SPEC"), "calibrate --help names a SPEC outside the repository");
    assert!(help.contains("docs/result.schema.json"));
}

#[test]
fn a_recording_in_frd_axes_given_as_rfu_is_said_to_look_like_frd() {
    let dir = scratch("cli", "frd");
    let (csv, rfu, frd) = (dir.join("rfu.csv"), dir.join("rfu.bin"), dir.join("frd.bin"));
    ok(sinscal_in(&dir, &["simulate", "--config", "config/short.toml", "--out", s(&csv)]));
    // The CSV read as if it were FRD and written in this program's axes: z reads -g at rest.
    let site = ["--latitude", "34", "--height", "400"];
    ok(sinscal_in(&dir, &[&["convert", s(&csv), s(&frd), "--axes", "frd"][..], &site].concat()));
    ok(sinscal_in(&dir, &[&["convert", s(&csv), s(&rfu)][..], &site].concat()));
    let run = |file: &std::path::Path| sinscal_in(&dir, &["calibrate", "--replay", s(file), "--transport", "in-process", "--passes", "1"]);
    let stderr = String::from_utf8(run(&frd).stderr).unwrap();
    assert!(stderr.contains("the axes look like FRD/NED") && stderr.contains("--axes frd"), "{stderr}");
    let out = ok(run(&rfu));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(!stderr.contains("warning: the axes look like"), "{stderr}");
    // A recording has no preset: its table drops the preset and error columns.
    let stdout = String::from_utf8(out.stdout).unwrap();
    let header = stdout.lines().find(|line| line.starts_with("param")).unwrap();
    assert_eq!(header.split_whitespace().collect::<Vec<_>>(), ["param", "unit", "estimate", "1-sigma", "obs"], "{stdout}");
}

#[test]
fn a_monitor_of_a_pipeline_that_is_not_there_says_what_it_waits_for() {
    use std::io::BufRead;
    let dir = scratch("cli", "monitor");
    let name = format!("h5-nosuch-{}", std::process::id());
    let mut child = sinscal_command().current_dir(&dir).args(["monitor", "--plain", "--pipeline", &name]).stderr(std::process::Stdio::piped()).spawn().unwrap();
    let stderr = child.stderr.take().unwrap();
    let (send, receive) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let line = std::io::BufReader::new(stderr).lines().next();
        let _ = send.send(line);
    });
    // A bound on a hang, not on speed: the notice comes after a couple of seconds.
    let line = receive.recv_timeout(std::time::Duration::from_secs(120));
    let _ = child.kill();
    let _ = child.wait();
    let line = line.expect("no notice from the monitor").expect("stderr closed").unwrap();
    assert!(line.contains(&format!("waiting for pipeline {name}'s estimator")), "{line}");
    assert!(!line.contains(&format!(": {name}")) && !line.contains(&format!(", {name}")), "the monitor lists its own pipeline as running: {line}");
}

#[test]
fn a_negative_number_is_a_value_and_reaches_the_option_s_own_check() {
    let dir = scratch("cli", "negative");
    let json = dir.join("south.json");
    let args = ["calibrate", "--config", "config/short.toml", "--latitude", "-33.9", "--passes", "1", "--transport", "in-process", "--json", s(&json)];
    ok(sinscal_in(&common::workspace(), &args));
    let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(result["provenance"]["site"]["latitude_deg"].as_f64(), Some(-33.9), "the southern site was not the one simulated");
    fails_with(sinscal_in(&dir, &["latency", "--seconds", "-1"]), &["--seconds -1: must be in"]);
    fails_with(sinscal_in(&dir, &["plan", "--scheme", "z_only", "--gravity", "-9.8"]), &["-9.8"]);
    fails_with(sinscal_command().args(["service", "estimator", "--pipeline", "x", "--gravity", "-1"]).output().unwrap(), &["--gravity -1"]);
    for output in [sinscal_in(&dir, &["latency", "--seconds", "-1"]), sinscal_in(&dir, &["plan", "--scheme", "z_only", "--gravity", "-9.8"])] {
        assert!(!String::from_utf8_lossy(&output.stderr).contains("unexpected argument"), "{}", String::from_utf8_lossy(&output.stderr));
    }
    // The replay's filter options said nothing on a simulated run: now refused.
    fails_with(sinscal_in(&dir, &["calibrate", "--config", "config/short.toml", "--arw", "0.01"]), &["--replay"]);
}
