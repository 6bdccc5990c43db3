//! The project's iceoryx2 configuration file loads and is scoped per pipeline.

use std::path::Path;

use sinscal_pipeline::iox::{IoxEnv, IoxOptions, SignalHandling};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::transport::ipc::IpcContext;

const PROJECT_CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/iceoryx2.toml");

#[test]
fn project_config_loads_and_gets_the_pipeline_prefix() {
    let pipeline = PipelineName::new("cfg-test").unwrap();
    let env = IoxEnv::new(&pipeline, &IoxOptions::new().config_file(Some(Path::new(PROJECT_CONFIG))).signal_handling(SignalHandling::Untouched))
        .expect("config/iceoryx2.toml loads");
    let config = env.config();
    assert!(!config.defaults.publish_subscribe.enable_safe_overflow);
    assert_eq!(config.defaults.publish_subscribe.subscriber_max_buffer_size, 256);
    assert_eq!(config.global.prefix.to_string(), pipeline.iceoryx_prefix());
}

#[test]
fn missing_config_file_is_an_error() {
    let err = IoxEnv::new(
        &PipelineName::new("cfg-missing").unwrap(),
        &IoxOptions::new().config_file(Some(Path::new("/nonexistent/iceoryx2.toml"))).signal_handling(SignalHandling::Untouched),
    )
    .unwrap_err();
    assert!(err.to_string().contains("/nonexistent/iceoryx2.toml"), "{err}");
}

/// A scratch directory for one test.
fn scratch(name: &str) -> std::path::PathBuf {
    // Short: an event socket's path under it must fit Unix's 107 bytes.
    let dir = std::env::temp_dir().join(format!("sp{}{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The project's configuration with its iceoryx2 files under `root`.
fn env_rooted_at(dir: &Path, root: &Path, pipeline: &str) -> IoxEnv {
    let text = std::fs::read_to_string(PROJECT_CONFIG).unwrap();
    let moved = text.replace("root-path = \"/tmp/iceoryx2/\"", &format!("root-path = \"{}/\"", root.display()));
    assert_ne!(moved, text, "config/iceoryx2.toml no longer sets root-path = \"/tmp/iceoryx2/\"");
    let config = dir.join("iceoryx2.toml");
    std::fs::write(&config, moved).unwrap();
    IoxEnv::new(&PipelineName::new(pipeline).unwrap(), &IoxOptions::new().config_file(Some(&config)).signal_handling(SignalHandling::Untouched)).unwrap()
}

/// iceoryx2's own errors name no file: ours add the pipeline, where its files are and the
/// likely cause.
#[test]
fn an_iceoryx2_failure_names_the_pipeline_its_files_and_the_likely_cause() {
    let dir = scratch("f");
    std::fs::write(dir.join("a-file"), "").unwrap();
    let root = dir.join("a-file").join("iox");
    let env = env_rooted_at(&dir, &root, "iox-fail");
    let error = IpcContext::new(&env, "stage").unwrap_err().to_string();
    for needle in [
        "create node",
        "\"stage\"",
        "pipeline iox-fail",
        &format!("files {}/**/{}*", root.display(), env.pipeline().iceoryx_prefix()),
        "likely cause: the root directory",
        "Not a directory",
    ] {
        assert!(error.contains(needle), "no {needle:?} in: {error}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The node counter iceoryx2 makes 0666 is the pipeline's own, 0600; one of another user
/// is refused by name.
#[test]
fn the_node_counter_is_private_and_one_of_another_user_is_refused() {
    use std::os::unix::fs::MetadataExt;
    let dir = scratch("c");
    let env = env_rooted_at(&dir, &dir.join("iox"), &format!("c{}", std::process::id()));
    drop(IpcContext::new(&env, "first").unwrap());
    let counter = env.leftover_files().into_iter().find(|p| p.to_string_lossy().ends_with(".global_mgmt")).expect("a node counter in /dev/shm");
    assert_eq!(std::fs::metadata(&counter).unwrap().mode() & 0o777, 0o600, "{}", counter.display());
    // Only root can give a file away; others have the mode check above.
    if sinscal_pipeline::run_state::effective_uid() == 0 {
        std::os::unix::fs::chown(&counter, Some(54_321), None).unwrap();
        let error = IpcContext::new(&env, "second").unwrap_err().to_string();
        assert!(error.contains(&*counter.to_string_lossy()) && error.contains("belongs to uid 54321"), "{error}");
    }
    env.remove_all().unwrap();
    let _ = std::fs::remove_dir_all(dir);
}
