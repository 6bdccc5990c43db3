//! Run state on a shared machine: a run directory another user could reach into is refused by
//! name, a symbolic link planted in one is never written through, and two users run a
//! pipeline of the same name side by side.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Output;

use common::{fails_with, ok, s, scratch, sinscal_command};

/// A private runtime directory (as a login manager makes `$XDG_RUNTIME_DIR`) for one test;
/// a short path, as the event sockets under it must stay within Unix's 107 bytes.
fn runtime_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sr{}{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
    dir
}

/// `sinscal calibrate` of the short config over iceoryx2 as pipeline `pipeline`, its run state
/// under `runtime`.
fn calibrate(runtime: &Path, pipeline: &str, json: &Path) -> Output {
    sinscal_command()
        .args(["calibrate", "--config", "config/short.toml", "--transport", "iceoryx2", "--pipeline", pipeline, "-q", "--json", s(json)])
        .env("XDG_RUNTIME_DIR", runtime)
        .output()
        .unwrap()
}

/// `<runtime>/sinscal/runs`, made by hand with `mode`.
fn runs_dir(runtime: &Path, mode: u32) -> PathBuf {
    let runs = runtime.join("sinscal").join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    for dir in [runtime.join("sinscal"), runs.clone()] {
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
    }
    std::fs::set_permissions(&runs, std::fs::Permissions::from_mode(mode)).unwrap();
    runs
}

#[test]
fn a_run_directory_others_can_write_is_refused_by_name() {
    let runtime = runtime_dir("m");
    let runs = runs_dir(&runtime, 0o1777);
    fails_with(calibrate(&runtime, "mode", &runtime.join("r.json")), &[s(&runs), "mode is 1777", "refusing the run-state directory"]);
    assert!(!runtime.join("r.json").exists());
    std::fs::remove_dir_all(runtime).unwrap();
}

#[test]
fn a_run_directory_of_another_user_is_refused() {
    let runtime = runtime_dir("o");
    let runs = runs_dir(&runtime, 0o700);
    let nobody = 65534;
    // Only root can give a directory away; other users get the mode and link tests.
    if std::os::unix::fs::chown(&runs, Some(nobody), Some(nobody)).is_err() {
        eprintln!("not root: the ownership check is tested in sinscal_pipeline::run_state only");
        return;
    }
    fails_with(calibrate(&runtime, "owner", &runtime.join("r.json")), &[s(&runs), &format!("belongs to user {nobody}")]);
    std::fs::remove_dir_all(runtime).unwrap();
}

#[test]
fn a_run_directory_that_is_a_symlink_is_refused_and_its_target_untouched() {
    let runtime = runtime_dir("d");
    let runs = runs_dir(&runtime, 0o700);
    let elsewhere = runtime.join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    std::fs::set_permissions(&elsewhere, std::fs::Permissions::from_mode(0o700)).unwrap();
    std::os::unix::fs::symlink(&elsewhere, runs.join("lab1")).unwrap();
    fails_with(calibrate(&runtime, "lab1", &runtime.join("r.json")), &[s(&runs.join("lab1")), "symbolic link"]);
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0, "files written through the link");
    std::fs::remove_dir_all(runtime).unwrap();
}

/// A run directory `run` made by hand, 0700, with `links` in it pointing at `victim`.
fn plant(run: &Path, victim: &Path, links: &[&str]) {
    let _ = std::fs::remove_dir_all(run);
    std::fs::create_dir(run).unwrap();
    std::fs::set_permissions(run, std::fs::Permissions::from_mode(0o700)).unwrap();
    for link in links {
        std::os::unix::fs::symlink(victim, run.join(link)).unwrap();
    }
}

#[test]
fn symlinks_planted_in_a_run_directory_are_not_followed() {
    let runtime = runtime_dir("f");
    let run = runs_dir(&runtime, 0o700).join("lab1");
    let victim = runtime.join("victim");
    std::fs::write(&victim, "precious").unwrap();
    // The result the estimator writes is replaced by a rename, never written through: the
    // run succeeds and the victim is untouched.
    plant(&run, &victim, &["result.json"]);
    ok(calibrate(&runtime, "lab1", &runtime.join("r.json")));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious", "written through a planted result.json");
    // A progress file and the lock file are opened O_NOFOLLOW: refused, by name.
    for link in ["progress.estimator", "supervisor.lock"] {
        plant(&run, &victim, &[link]);
        fails_with(calibrate(&runtime, "lab1", &runtime.join("r.json")), &[link, "symbolic link"]);
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious", "written through a planted {link}");
    }
    // The directories the run made are 0700.
    assert_eq!(std::fs::metadata(runtime.join("sinscal").join("iox")).unwrap().mode() & 0o777, 0o700);
    std::fs::remove_dir_all(runtime).unwrap();
}

#[test]
fn two_users_run_pipelines_of_one_name_side_by_side() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: cannot start a second user's run");
        return;
    }
    let nobody = 65534;
    let dir = scratch("run-state", "two-users");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
    let theirs = dir.join("nobody.json");
    let mut second = sinscal_command();
    second
        .args(["calibrate", "--config", "config/short.toml", "--transport", "iceoryx2", "--pipeline", "shared-name", "-q", "--json", s(&theirs)])
        .env_remove("XDG_RUNTIME_DIR")
        .uid(nobody)
        .gid(nobody);
    let second = second.stdout(std::process::Stdio::piped()).spawn().unwrap();
    let ours = dir.join("root.json");
    let first = sinscal_command()
        .args(["calibrate", "--config", "config/short.toml", "--transport", "iceoryx2", "--pipeline", "shared-name", "-q", "--json", s(&ours)])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let second = second.wait_with_output().unwrap();
    ok(first);
    ok(second);
    let result = |path: &Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap() };
    assert_eq!(result(&ours)["estimate"], result(&theirs)["estimate"], "the two users' runs disagree");
    // Each user's run state is its own, mode 0700.
    for uid in [0, nobody] {
        let state = std::env::temp_dir().join(format!("sinscal-{uid}"));
        let metadata = std::fs::symlink_metadata(&state).unwrap();
        assert_eq!((metadata.uid(), metadata.mode() & 0o777), (uid, 0o700), "{}", state.display());
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_pipeline_name_too_long_for_the_event_socket_paths_is_refused_before_the_run() {
    let runtime = runtime_dir("n");
    let name = "n".repeat(60);
    fails_with(calibrate(&runtime, &name, &runtime.join("r.json")), &["--pipeline", "is too long", "Unix allows 107", "use a name of at most"]);
    assert!(!runtime.join("sinscal").join("runs").join(&name).exists(), "a run directory was made");
    std::fs::remove_dir_all(runtime).unwrap();
}
