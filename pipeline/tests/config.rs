//! The project's iceoryx2 configuration file loads and is scoped per pipeline.

use std::path::Path;

use sinscal_pipeline::iox::{IoxEnv, IoxOptions, SignalHandling};
use sinscal_pipeline::names::PipelineName;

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
