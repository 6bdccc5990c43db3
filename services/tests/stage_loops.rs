//! The stage loops on their own, over the in-process queues of `transport::local`: one pass
//! through the four loops gives the engine's bits, the parameter update carries the filter's
//! sigma, and every protocol breach (order, an upstream error, an update for another pass)
//! is an error naming the link; the in-process host (the same stages polled round-robin in
//! one thread) gives the engine's bits and the threads host's over several passes.

use std::path::{Path, PathBuf};
use std::time::Duration;

use sinscal::calibration::feedback::Feedback;
use sinscal::calibration::passes::Passes;
use sinscal::calibration::precalibration::Precalibration;
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::stages::messages::ImuSample;
use sinscal_pipeline::host::{in_process, threads};
use sinscal_pipeline::protocol::{run_compensator, run_estimator, run_navigator, run_source, EstimatorOutcome, FeedbackPlan, Pacing, ProtocolError, Silent, Simulated};
use sinscal_pipeline::stamps::Stamps;
use sinscal_pipeline::topology::Link;
use sinscal_pipeline::transport::local::{self, LocalReceiver, LocalSender};
use sinscal_pipeline::transport::{Message, Receiver, Sender};
use sinscal_pipeline::wire::{CompensatedBatchMsg, MessageKind, NavBatchMsg, ParameterMsg, RawBatchMsg};
use sinscal_services::options::overrides::ConfigOverrides;

/// Local queues never wait; a loop that finds its queue empty gives up after this.
const IDLE: Duration = Duration::from_millis(1);

fn short_config(passes: u32) -> Config {
    let path: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/short.toml");
    ConfigOverrides { passes: Some(Passes::Fixed(passes)), ..ConfigOverrides::default() }.load(&path).unwrap()
}

fn queue<T: Message>(link: Link) -> (LocalSender<T>, LocalReceiver<T>) {
    local::queue(link.name(), link.sender_options(), link.receiver_options())
}

/// One pass of the simulated source through compensator, navigator and estimator, each loop
/// run to its end of stream in turn; the parameter link is returned for inspection. The
/// source finds the verdict "end of stream" waiting after its pass, so it publishes one.
fn one_pass(config: &Config) -> (Result<EstimatorOutcome, ProtocolError>, LocalReceiver<ParameterMsg>) {
    let (mut raw_tx, mut raw_rx) = queue::<RawBatchMsg>(Link::Raw);
    let (mut compensated_tx, mut compensated_rx) = queue::<CompensatedBatchMsg>(Link::Compensated);
    let (mut nav_tx, mut nav_rx) = queue::<NavBatchMsg>(Link::Nav);
    let (mut params_tx, mut params_rx) = queue::<ParameterMsg>(Link::Params);
    let (mut verdicts_tx, mut verdicts_rx) = queue::<ParameterMsg>(Link::Passes);
    let mut end = verdicts_tx.loan().unwrap();
    end.set_header(MessageKind::EndOfStream, Stamps::new(0, 1));
    verdicts_tx.commit(end).unwrap();
    run_source(&mut Simulated::new(config.simulator().unwrap(), None), &mut verdicts_rx, Pacing::AsFastAsPossible, &mut raw_tx, &mut []).unwrap();
    run_compensator(&mut raw_rx, &mut params_rx, &mut compensated_tx, FeedbackPlan::default(), IDLE).unwrap();
    run_navigator(config.navigator_settings().unwrap(), &mut compensated_rx, &mut nav_tx, IDLE).unwrap();
    let outcome = run_estimator(Calibration::from_config(config).unwrap(), &mut nav_rx, &mut params_tx, &mut verdicts_tx, IDLE, None, &mut Silent);
    (outcome, params_rx)
}

/// The in-process host's calibration of the same samples (the stages polled round-robin in
/// one thread), against which the loops run one after another and the threads host are checked.
fn reference(config: &Config) -> Calibration {
    let raw: Vec<ImuSample> = config.simulator().unwrap().collect();
    in_process::calibrate(&raw, Calibration::from_config(config).unwrap()).unwrap()
}

#[test]
fn one_pass_through_the_loops_gives_the_engines_bits() {
    let config = short_config(1);
    let (outcome, _) = one_pass(&config);
    let outcome = outcome.unwrap();
    let expected = reference(&config);
    assert_eq!(outcome.calibration.estimate().to_array(), expected.estimate().to_array());
    assert_eq!(outcome.calibration.sigma().unwrap().to_array(), expected.sigma().unwrap().to_array());
    assert_eq!(outcome.samples, config.simulator().unwrap().sample_count());
}

#[test]
fn the_in_process_host_gives_the_engines_bits_and_the_threads_hosts() {
    let config = short_config(2);
    let run_in_process = || {
        let mut source = Simulated::new(config.simulator().unwrap(), None);
        in_process::run(&mut source, config.navigator_settings().unwrap(), Calibration::from_config(&config).unwrap(), &mut Silent).unwrap()
    };
    let outcome = run_in_process();
    let expected = reference(&config);
    assert_eq!(outcome.calibration.passes_done(), 2);
    assert_eq!(outcome.calibration.estimate().to_array(), expected.estimate().to_array());
    assert_eq!(outcome.calibration.sigma().unwrap().to_array(), expected.sigma().unwrap().to_array());
    assert_eq!(outcome.calibration.history(), expected.history());
    // Every sample of both passes went through the stamped links.
    assert_eq!(outcome.latency.report().0["end_to_end"].count, 2 * config.simulator().unwrap().sample_count());
    let mut source = Simulated::new(config.simulator().unwrap(), None);
    let (threaded, _) =
        threads::run(&mut source, config.navigator_settings().unwrap(), Calibration::from_config(&config).unwrap(), Default::default(), &mut Silent).unwrap();
    assert_eq!(threaded.calibration.estimate().to_array(), outcome.calibration.estimate().to_array());
    assert_eq!(threaded.calibration.covariance(), outcome.calibration.covariance());
    assert_eq!((threaded.samples, threaded.data_seconds), (outcome.samples, outcome.data_seconds));
}

/// The closed loop of the first pass (feedback = navigation, at every dwell end of the short
/// scheme) over the in-process and threads hosts gives the engine's bits, both passes; and
/// it does close the loop (the open-loop estimate differs).
#[test]
fn closed_loop_feedback_gives_the_engines_bits_on_both_hosts() {
    let mut config = short_config(2);
    let open_loop = reference(&config);
    config.calibration.feedback = Feedback::Navigation;
    let expected = reference(&config);
    assert!(Calibration::from_config(&config).unwrap().closes_loop());
    assert_ne!(expected.estimate().to_array(), open_loop.estimate().to_array());
    let local = assert_both_hosts_give(&config, &expected);
    // Every sample went through, split batches or not.
    assert_eq!(local.latency.report().0["end_to_end"].count, 2 * config.simulator().unwrap().sample_count());
}

/// Runs `config` over the in-process and threads hosts and checks both against the engine's
/// `expected` (pre-calibration, history, estimate, covariance); the in-process outcome.
fn assert_both_hosts_give(config: &Config, expected: &Calibration) -> EstimatorOutcome {
    let mut source = Simulated::new(config.simulator().unwrap(), None);
    let local = in_process::run(&mut source, config.navigator_settings().unwrap(), Calibration::from_config(config).unwrap(), &mut Silent).unwrap();
    let mut source = Simulated::new(config.simulator().unwrap(), None);
    let (threaded, _) =
        threads::run(&mut source, config.navigator_settings().unwrap(), Calibration::from_config(config).unwrap(), Default::default(), &mut Silent).unwrap();
    for outcome in [&local, &threaded] {
        assert_eq!(outcome.calibration.precalibration(), expected.precalibration());
        assert_eq!(outcome.calibration.history(), expected.history());
        assert_eq!(outcome.calibration.estimate().to_array(), expected.estimate().to_array());
        assert_eq!(outcome.calibration.covariance(), expected.covariance());
    }
    local
}

/// The gyro-bias pre-calibration ("pass 0", `gyro_bias_precalibration = "on"`) with the
/// closed loop of the first filter pass over the in-process and threads hosts gives the
/// engine's bits: stream pass 0 feeds the pre-calibration, stream pass 1 is filter pass 1 and
/// closes the loop, and the history holds the filter passes only.
#[test]
fn the_precalibration_and_the_first_filter_passs_feedback_give_the_engines_bits_on_both_hosts() {
    let mut config = short_config(2);
    config.calibration.feedback = Feedback::Navigation;
    config.calibration.gyro_bias_precalibration = Precalibration::On;
    let expected = reference(&config);
    assert!(expected.precalibration().is_some());
    assert_eq!(expected.history().len(), 2);
    let local = assert_both_hosts_give(&config, &expected);
    // Three stream passes went through the stamped links: pass 0 and the two filter passes.
    assert_eq!(local.latency.report().0["end_to_end"].count, 3 * config.simulator().unwrap().sample_count());
}

#[test]
fn the_parameter_update_carries_the_accumulated_state_and_the_filters_sigma() {
    // Two passes configured, one published: the estimator sends the update for pass 1,
    // then refuses the early end of the stream.
    let config = short_config(2);
    let (outcome, mut params_rx) = one_pass(&config);
    let error = outcome.err().expect("the stream ended early").to_string();
    assert!(error.contains("the stream ended after 1 passes, before the calibration was done (2 passes)"), "{error}");
    let update = params_rx.try_recv().unwrap().expect("an update for pass 1");
    assert_eq!(update.payload.pass, 1);
    let expected = reference(&short_config(1));
    assert_eq!(update.payload.state, expected.accumulated().to_state());
    let sigma = expected.last_sigma_state().unwrap();
    assert_eq!(update.payload.sigma, sigma);
    assert!(sigma.iter().any(|s| *s > 0.0));
}

/// A raw link with the messages `write` puts on it, and a compensator run over it.
fn compensate(write: impl FnOnce(&mut LocalSender<RawBatchMsg>, &mut LocalSender<ParameterMsg>)) -> String {
    let (mut raw_tx, mut raw_rx) = queue::<RawBatchMsg>(Link::Raw);
    let (mut params_tx, mut params_rx) = queue::<ParameterMsg>(Link::Params);
    let (mut compensated_tx, _compensated_rx) = queue::<CompensatedBatchMsg>(Link::Compensated);
    write(&mut raw_tx, &mut params_tx);
    format!("{:#}", run_compensator(&mut raw_rx, &mut params_rx, &mut compensated_tx, FeedbackPlan::default(), IDLE).expect_err("a protocol breach"))
}

fn control(raw: &mut LocalSender<RawBatchMsg>, kind: MessageKind, stamps: Stamps) {
    let mut out = raw.loan().unwrap();
    out.set_header(kind, stamps);
    out.payload.clear();
    raw.commit(out).unwrap();
}

#[test]
fn a_batch_out_of_order_is_refused_naming_the_link() {
    let message = compensate(|raw, _| {
        control(raw, MessageKind::StartOfPass, Stamps::new(0, 0));
        let mut out = raw.loan().unwrap();
        out.set_header(MessageKind::Sample, Stamps::new(5, 0));
        out.payload.clear();
        out.payload.push(ImuSample { seq: 5, time_s: 0.06, dt_s: 0.01, ..ImuSample::default() });
        raw.commit(out).unwrap();
    });
    assert!(message.contains("\"raw\"") && message.contains("sample 5 arrived where 0 was due"), "{message}");
}

#[test]
fn an_upstream_error_stops_the_stage() {
    let message = compensate(|raw, _| control(raw, MessageKind::Error, Stamps::new(0, 0)));
    assert!(message.contains("upstream of link \"raw\" failed"), "{message}");
}

#[test]
fn a_parameter_update_for_another_pass_is_refused() {
    let message = compensate(|raw, params| {
        control(raw, MessageKind::StartOfPass, Stamps::new(0, 0));
        control(raw, MessageKind::EndOfPass, Stamps::new(0, 0));
        control(raw, MessageKind::StartOfPass, Stamps::new(0, 1));
        let mut update = params.loan().unwrap();
        update.set_header(MessageKind::Sample, Stamps::new(0, 2));
        update.payload.pass = 2;
        params.commit(update).unwrap();
    });
    assert!(message.contains("parameter update for pass 2 arrived at the start of pass 1"), "{message}");
}
