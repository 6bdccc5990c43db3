//! `sinscal monitor --pipeline NAME`: attaches to a running pipeline's live services (see
//! [`sinscal_pipeline::live`]) and shows each parameter's estimate, sigma and trend, and each
//! stage's latency, in a terminal UI (ratatui on crossterm), or as one text line per update
//! (`--plain`, or when stdout is not a terminal). It only subscribes to lossy services, so it
//! starts, stops or dies without the pipeline noticing.
//!
//! `sinscal monitor --zenoh ENDPOINT --pipeline NAME` shows the same from another host: it
//! connects to a `sinscal-bridge` (or a Zenoh router it publishes to) and subscribes to
//! `sinscal/NAME/*` (see [`crate::service::bridge`]); with `--plain` it exits on the run's result. It
//! shows only samples that open with the key of `--zenoh-key` and are not replays
//! ([`crate::service::bridge::seal`]); the others are counted and said, never shown or acted on.

use std::collections::VecDeque;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use clap::Args;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Gauge, Paragraph, Row, Table};
use ratatui::Frame;
use sinscal::model::errors::PARAMETER_NAMES;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions, SignalHandling};
use sinscal_pipeline::live::{Health, LiveEstimate, LiveSubscriber, ESTIMATE_LINK, HEALTH_LINK, HEALTH_SERIES, LIVE_PARAMETERS, OBSERVER_NODE};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::transport::ipc::IpcContext;
use zenoh::Wait;

use crate::service::bridge::key::ZenohKey;
use crate::service::bridge::seal::{Opener, Refusal};
use crate::service::bridge::{self, BridgeResult};

/// How often the monitor looks for new samples and keys.
const REFRESH: Duration = Duration::from_millis(100);
/// Estimates kept per parameter for its trend.
const TREND_LEN: usize = 40;
/// How long the monitor waits for a pipeline before it says what it waits for.
const WAITING_NOTICE_AFTER: Duration = Duration::from_secs(2);
/// Glyphs of the trend, lowest to highest.
const SPARK: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];

#[derive(Args, Clone, Debug)]
pub struct MonitorArgs {
    /// The pipeline to watch (its `--pipeline` name).
    #[arg(long)]
    pipeline: String,
    /// Watch from another host: connect to this Zenoh endpoint (a `sinscal-bridge
    /// --zenoh-listen` endpoint or a Zenoh router), e.g. tcp/10.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT", requires = "zenoh_key")]
    zenoh: Option<String>,
    /// With --zenoh (required there): the bridge's shared key file (the one given to
    /// `sinscal-bridge --zenoh-key`; mode 0600, yours). Samples that do not open with it are
    /// refused and counted, never shown.
    #[arg(long = "zenoh-key", value_name = "FILE", requires = "zenoh")]
    zenoh_key: Option<PathBuf>,
    /// One text line per update instead of the terminal UI (also when stdout is not a terminal);
    /// exits when the pipeline ends.
    #[arg(long)]
    plain: bool,
}

/// What the monitor has seen.
#[derive(Default)]
struct View {
    estimate: Option<LiveEstimate>,
    health: Option<Health>,
    trend: Vec<VecDeque<f64>>,
    seen_publisher: bool,
    ended: bool,
    /// The run's result, when it came over Zenoh.
    result: Option<BridgeResult>,
    /// What the monitor waits for, once it has waited [`WAITING_NOTICE_AFTER`] for nothing.
    waiting: Option<String>,
    /// The Zenoh samples refused.
    refused: Refused,
}

/// The Zenoh samples the monitor refused (none is shown or acted on).
#[derive(Default)]
struct Refused {
    /// Samples that were not sealed with the key (or were changed on the way).
    unsealed: u64,
    /// Samples sealed with the key that were replays (an older run, or not newer).
    replays: u64,
    /// The first refusal: its key expression and why.
    first: Option<String>,
}

impl Refused {
    fn count(&mut self, key: &str, refusal: &Refusal) {
        match refusal.is_replay() {
            true => self.replays += 1,
            false => self.unsealed += 1,
        }
        self.first.get_or_insert_with(|| format!("a Zenoh sample on {key} refused: {refusal}; such samples are counted, never shown"));
    }

    /// What was refused, in words; `None` when nothing was.
    fn summary(&self) -> Option<String> {
        let unsealed = (self.unsealed > 0).then(|| format!("refused {} Zenoh samples that were not sealed with the key", self.unsealed));
        let replays = (self.replays > 0)
            .then(|| format!("refused {} replayed Zenoh samples (sealed with the key, but of an older run or not newer than the last one shown)", self.replays));
        match (unsealed, replays) {
            (Some(u), Some(r)) => Some(format!("{u}; {r}")),
            (u, r) => u.or(r),
        }
    }
}

impl View {
    fn add_estimate(&mut self, estimate: LiveEstimate) {
        if self.trend.is_empty() {
            self.trend = vec![VecDeque::with_capacity(TREND_LEN); LIVE_PARAMETERS];
        }
        for (history, value) in self.trend.iter_mut().zip(estimate.estimate) {
            if history.len() == TREND_LEN {
                history.pop_front();
            }
            history.push_back(value);
        }
        self.estimate = Some(estimate);
    }

    /// The trend of parameter `index` as a sparkline, and its last change in sigmas.
    fn trend(&self, index: usize, sigma: f64) -> (String, Option<f64>) {
        let Some(history) = self.trend.get(index) else { return (String::new(), None) };
        let (low, high) = history.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
        let spark = history
            .iter()
            .map(|v| {
                let level = if high > low { ((v - low) / (high - low) * (SPARK.len() - 1) as f64).round() as usize } else { SPARK.len() / 2 };
                SPARK[level.min(SPARK.len() - 1)]
            })
            .collect();
        let change = (history.len() >= 2 && sigma > 0.0).then(|| (history[history.len() - 1] - history[history.len() - 2]) / sigma);
        (spark, change)
    }

    /// Forgets what came before a new run began (the refusal counts stay).
    fn begin_new_run(&mut self) {
        *self = View { refused: std::mem::take(&mut self.refused), ..View::default() };
    }

    fn status(&self) -> String {
        let refused = self.refused.summary().map_or(String::new(), |summary| format!(" [{summary}]"));
        format!("{}{refused}", self.progress())
    }

    fn progress(&self) -> String {
        match (&self.health, self.ended) {
            (_, true) if self.result.as_ref().is_some_and(|r| r.completed) => "calibration done (result received)".into(),
            (_, true) => "pipeline ended".into(),
            (None, _) => self.waiting.clone().unwrap_or_else(|| "waiting for the pipeline's estimator".into()),
            (Some(h), _) if h.header.passes_done >= h.header.passes && h.header.passes > 0 => "calibration done".into(),
            (Some(h), _) => format!("pass {} of {}", h.header.pass + 1, h.header.passes),
        }
    }
}

/// Where the monitor's samples come from.
trait Feed {
    /// Adds whatever arrived since the last call to `view`.
    fn poll(&mut self, view: &mut View) -> Result<()>;
    /// What it waits for while nothing comes, in words.
    fn waiting_for(&self) -> String;
}

/// The words for a local pipeline that has shown nothing: its live services, and the
/// pipelines that are running here (a mistyped `--pipeline` waits forever otherwise).
fn waiting_for_local(pipeline: &PipelineName) -> String {
    // This monitor's own attachment gives its pipeline iceoryx2 resources: not a sign of a run.
    let running: Vec<String> = crate::service::pipeline_run::run_directory::running_pipelines().into_iter().filter(|name| name != pipeline.as_str()).collect();
    let others = if running.is_empty() {
        "no other pipeline is on this machine (start one: sinscal calibrate --pipeline NAME)".to_string()
    } else {
        format!("other pipelines on this machine (a supervisor's run, or iceoryx2 resources of services): {}", running.join(", "))
    };
    format!("waiting for pipeline {pipeline}'s estimator (its live services {ESTIMATE_LINK} and {HEALTH_LINK}); {others}")
}

/// Notes in `view` what the monitor waits for once it has waited long enough for nothing;
/// true the first time (for the plain mode to say it once).
fn note_waiting(feed: &dyn Feed, view: &mut View, started: Instant) -> bool {
    let nothing = view.estimate.is_none() && view.health.is_none() && !view.seen_publisher && !view.ended;
    if nothing && view.waiting.is_none() && started.elapsed() >= WAITING_NOTICE_AFTER {
        view.waiting = Some(feed.waiting_for());
        return true;
    }
    false
}

/// The live services of one pipeline on this machine, opened once they exist.
struct Subscriptions {
    ctx: IpcContext,
    pipeline: PipelineName,
    estimate: Option<LiveSubscriber<LiveEstimate>>,
    health: Option<LiveSubscriber<Health>>,
}

impl Feed for Subscriptions {
    fn poll(&mut self, view: &mut View) -> Result<()> {
        if self.estimate.is_none() {
            self.estimate = LiveSubscriber::open(self.ctx.node(), &self.pipeline, ESTIMATE_LINK)?;
        }
        if self.health.is_none() {
            self.health = LiveSubscriber::open(self.ctx.node(), &self.pipeline, HEALTH_LINK)?;
        }
        if let Some(estimate) = &self.estimate {
            if let Some(sample) = estimate.latest()? {
                view.add_estimate(sample);
            }
            let live = estimate.has_publisher();
            view.ended |= view.seen_publisher && !live;
            view.seen_publisher |= live;
        }
        if let Some(health) = &self.health {
            if let Some(sample) = health.latest()? {
                view.health = Some(sample);
            }
        }
        Ok(())
    }

    fn waiting_for(&self) -> String {
        waiting_for_local(&self.pipeline)
    }
}

/// The live views of one pipeline relayed by a `sinscal-bridge` over Zenoh.
struct ZenohFeed {
    /// The endpoint and key expression subscribed to, for the waiting notice.
    source: String,
    subscriber: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    /// Opens the sealed samples and refuses the others and replays.
    opener: Opener,
    // Held for the subscriber's lifetime.
    _session: zenoh::Session,
}

impl ZenohFeed {
    fn connect(endpoint: &str, key: &ZenohKey, pipeline: &PipelineName) -> Result<Self> {
        let session = bridge::open_session(bridge::Role::Monitor, &[], &[endpoint.to_owned()])
            .with_context(|| format!("--zenoh {endpoint}: is a sinscal-bridge listening there?"))?;
        let topics = bridge::key(pipeline, "*");
        let subscriber =
            session.declare_subscriber(&topics).wait().map_err(|e| anyhow!("{}", bridge::zenoh_error_text(&e))).with_context(|| format!("subscribing to {topics}"))?;
        Ok(ZenohFeed { source: format!("{topics} on {endpoint}"), subscriber, opener: Opener::new(key), _session: session })
    }
}

/// An opened sample's `body` as a `T`, the error naming the key.
fn decode<T: serde::de::DeserializeOwned>(key: &str, body: serde_json::Value) -> Result<T> {
    serde_json::from_value(body).with_context(|| format!("the sample on {key} is not what sinscal-bridge publishes there (another version of sinscal?)"))
}

impl Feed for ZenohFeed {
    fn poll(&mut self, view: &mut View) -> Result<()> {
        while let Ok(Some(sample)) = self.subscriber.try_recv() {
            let key = sample.key_expr().as_str();
            let opened = match self.opener.open(key, &sample.payload().to_bytes()) {
                Ok(opened) => opened,
                Err(Refusal::NotAnEnvelope(error)) => anyhow::bail!("the sample on {key}: {}", Refusal::NotAnEnvelope(error)),
                Err(refusal) => {
                    view.refused.count(key, &refusal);
                    continue;
                }
            };
            if opened.new_run {
                view.begin_new_run();
            }
            let body = opened.body;
            match key.rsplit('/').next() {
                Some("estimate") => view.add_estimate(decode(key, body)?),
                Some("health") => view.health = Some(decode(key, body)?),
                Some("result") => {
                    let result: BridgeResult = decode(key, body)?;
                    if let Some(estimate) = result.estimate.filter(|_| result.completed) {
                        view.add_estimate(estimate);
                    }
                    view.result = Some(result);
                    view.ended = true;
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn waiting_for(&self) -> String {
        format!("waiting for {} (is a sinscal-bridge relaying that pipeline, and its name spelt as the run's --pipeline?)", self.source)
    }
}

/// Runs the monitor until the user quits (or, plain, until the pipeline ends).
pub fn run(args: MonitorArgs) -> Result<()> {
    let pipeline = PipelineName::new(&args.pipeline).context("--pipeline")?;
    let mut feed: Box<dyn Feed> = match (&args.zenoh, &args.zenoh_key) {
        (Some(endpoint), Some(key)) => {
            let key = ZenohKey::read(key).context("--zenoh-key")?;
            Box::new(ZenohFeed::connect(endpoint, &key, &pipeline)?)
        }
        (Some(_), None) => anyhow::bail!("--zenoh needs --zenoh-key FILE: the bridge's samples are sealed with it (make one with: sinscal zenoh-key new FILE)"),
        (None, _) => {
            let options = IoxOptions::new().log_level(iceoryx2::prelude::LogLevel::Fatal).signal_handling(SignalHandling::Untouched);
            let env = IoxEnv::new(&pipeline, &options)?;
            let ctx = IpcContext::new(&env, OBSERVER_NODE)?;
            Box::new(Subscriptions { ctx, pipeline: pipeline.clone(), estimate: None, health: None })
        }
    };
    let mut view = View::default();
    if args.plain || !std::io::stdout().is_terminal() {
        return run_plain(feed.as_mut(), &mut view);
    }
    let mut terminal = ratatui::init();
    let started = Instant::now();
    let outcome = (|| -> Result<()> {
        loop {
            feed.poll(&mut view)?;
            note_waiting(feed.as_ref(), &mut view, started);
            terminal.draw(|frame| draw(frame, &pipeline, &view))?;
            if event::poll(REFRESH)? {
                if let Event::Key(key) = event::read()? {
                    let ctrl_c = key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
                    if key.kind == KeyEventKind::Press && (matches!(key.code, KeyCode::Char('q') | KeyCode::Esc) || ctrl_c) {
                        return Ok(());
                    }
                }
            }
        }
    })();
    ratatui::restore();
    say_refused(&view);
    outcome
}

/// Says what was refused, once, when the monitor ends.
fn say_refused(view: &View) {
    if let Some(summary) = view.refused.summary() {
        tracing::warn!("sinscal monitor: {summary}");
    }
}

fn run_plain(feed: &mut dyn Feed, view: &mut View) -> Result<()> {
    let mut last_seq = None;
    let started = Instant::now();
    let mut said_refusal = false;
    loop {
        feed.poll(view)?;
        if let Some(first) = view.refused.first.as_deref().filter(|_| !said_refusal) {
            tracing::warn!("sinscal monitor: {first}");
            said_refusal = true;
        }
        if note_waiting(feed, view, started) {
            eprintln!("sinscal monitor: {}", view.waiting.as_deref().unwrap_or_default());
        }
        if let (Some(estimate), Some(health)) = (&view.estimate, &view.health) {
            if last_seq != Some(estimate.header.seq) {
                last_seq = Some(estimate.header.seq);
                println!("{}", plain_line(estimate, health));
            }
        }
        if view.ended {
            match &view.result {
                Some(BridgeResult { completed: true, estimate: Some(estimate), .. }) => println!("result {}", parameters_text(estimate)),
                Some(_) => println!("result none: the pipeline ended before its last pass"),
                None => {}
            }
            println!("pipeline ended after {:.1} s", started.elapsed().as_secs_f64());
            say_refused(view);
            return Ok(());
        }
        std::thread::sleep(REFRESH);
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 * 1e-3
}

/// One update as text: progress, lateness, end-to-end latency, then every parameter.
fn plain_line(estimate: &LiveEstimate, health: &Health) -> String {
    let end_to_end = &health.series[HEALTH_SERIES.len() - 1];
    format!(
        "pass {}/{} samples {}/{} late {} e2e_p99_us {:.1} | {}",
        health.header.pass + 1,
        health.header.passes,
        health.samples_done,
        health.samples_per_pass,
        health.late_samples,
        us(end_to_end.p99_ns),
        parameters_text(estimate)
    )
}

/// Every parameter of `estimate` as `NAME VALUE +- SIGMA`, comma separated.
fn parameters_text(estimate: &LiveEstimate) -> String {
    let parameters: Vec<String> = PARAMETER_NAMES
        .iter()
        .zip(estimate.estimate.iter().zip(estimate.sigma))
        .map(|((name, _), (value, sigma))| format!("{name} {value:.9e} +- {sigma:.2e}"))
        .collect();
    parameters.join(", ")
}

fn draw(frame: &mut Frame, pipeline: &PipelineName, view: &View) {
    let [header, gauge, body] = Layout::vertical([Constraint::Length(3), Constraint::Length(3), Constraint::Min(10)]).areas(frame.area());
    let [parameters, stages] = Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).areas(body);
    let late = view.health.map_or("-".to_string(), |h| match h.late_threshold_ns {
        0 => "not counted (not paced)".to_string(),
        threshold => format!("{} (end to end later than {:.0} us, one sample period, paced passes only)", h.late_samples, us(threshold)),
    });
    let data_time = view.estimate.map_or("-".to_string(), |e| format!("{:.1} s", e.data_time_s));
    let title = format!(" sinscal monitor: pipeline {pipeline} (q quits; the pipeline is not affected) ");
    let text = Line::from(format!("{}   data time {data_time}   late samples {late}", view.status()));
    frame.render_widget(Paragraph::new(text).block(Block::bordered().title(title)), header);

    let ratio = view.health.filter(|h| h.samples_per_pass > 0).map_or(0.0, |h| (h.samples_done as f64 / h.samples_per_pass as f64).clamp(0.0, 1.0));
    let label = view.health.map_or("-".into(), |h| format!("{} / {} samples of the pass", h.samples_done, h.samples_per_pass));
    frame.render_widget(Gauge::default().block(Block::bordered().title(" progress ")).ratio(ratio).label(label), gauge);

    let bold = Style::default().add_modifier(Modifier::BOLD);
    let rows = PARAMETER_NAMES.iter().enumerate().map(|(index, (name, unit))| {
        // Before the first estimate arrives the cells say "-", not NaN.
        let (value, sigma) = view.estimate.map_or((f64::NAN, f64::NAN), |e| (e.estimate[index], e.sigma[index]));
        let (spark, change) = view.trend(index, sigma);
        let change = change.map_or(String::new(), |c| format!("{c:+.2}"));
        let (value, sigma) = match view.estimate {
            Some(_) => (format!("{value:.6}"), format!("{sigma:.2e}")),
            None => ("-".to_string(), "-".to_string()),
        };
        Row::new([name.to_string(), unit.to_string(), value, sigma, change, spark])
    });
    let widths = [Constraint::Length(6), Constraint::Length(12), Constraint::Length(13), Constraint::Length(9), Constraint::Length(7), Constraint::Min(10)];
    let table = Table::new(rows, widths)
        .header(Row::new(["param", "unit", "estimate", "1-sigma", "d/sig", "trend"]).style(bold))
        .block(Block::bordered().title(" estimates (running, this pass's filter) "));
    frame.render_widget(table, parameters);

    let rows = HEALTH_SERIES.iter().enumerate().map(|(index, key)| {
        let s = view.health.map(|h| h.series[index]).unwrap_or_default();
        Row::new([
            key.replace("hop:", "").replace("stage:", ""),
            s.count.to_string(),
            format!("{:.1}", us(s.p50_ns)),
            format!("{:.1}", us(s.p99_ns)),
            format!("{:.1}", us(s.max_ns)),
        ])
    });
    let widths = [Constraint::Min(14), Constraint::Length(7), Constraint::Length(8), Constraint::Length(8), Constraint::Length(9)];
    let table =
        Table::new(rows, widths).header(Row::new(["series", "count", "p50 us", "p99 us", "max us"]).style(bold)).block(Block::bordered().title(" latency, last second "));
    frame.render_widget(table, stages);
}
