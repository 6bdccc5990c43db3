//! The iceoryx2 environment of one pipeline: configuration, logging, nodes, clean-up.
//!
//! [`IoxEnv::new`] builds the pipeline's iceoryx2 [`Config`]: the settings of the repository's
//! `config/iceoryx2.toml`, compiled into the binary (so no run depends on its working
//! directory) with the root path replaced by this user's ([`crate::run_state::iceoryx_root`]),
//! or a file given explicitly, with `global.prefix` replaced by the
//! pipeline's prefix (see [`crate::names`]). A pipeline whose name would make an event
//! socket's path longer than Unix allows ([`MAX_SOCKET_PATH_BYTES`]) is refused here, naming
//! the longest name that fits. Every file the pipeline creates therefore
//! starts with `sinscal.<pipeline>.`, which is what makes [`IoxEnv::leftover_files`] and
//! [`IoxEnv::remove_all`] exact.
//!
//! It also raises iceoryx2's log level (default [`DEFAULT_LOG_LEVEL`], unless the
//! `IOX2_LOG_LEVEL` environment variable says otherwise), which silences the "No config
//! file was loaded" warning every process would print.
//!
//! # Clean-up after a crash
//!
//! A process killed with SIGKILL leaves a *dead node*: its ports stay registered in the
//! services, so a publisher would keep waiting for its dead subscriber's buffer. iceoryx2
//! 0.10 removes such nodes with `Node::list` + `DeadNodeView::try_remove_stale_resources`
//! (and also does so on its own when a node is created or a service opened, with the
//! default `cleanup-dead-nodes-on-*` settings). [`IoxEnv::remove_dead_nodes`] does the
//! first; [`IoxEnv::remove_all`] additionally removes every remaining file of the pipeline
//! once none of its nodes is alive.
//!
//! ```no_run
//! use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
//! use sinscal_pipeline::names::PipelineName;
//!
//! let env = IoxEnv::new(&PipelineName::new("demo")?, &IoxOptions::new())?;
//! for node in env.nodes()? {
//!     println!("{} pid {:?}: {:?}", node.name, node.pid, node.liveness);
//! }
//! let report = env.remove_all()?; // after the pipeline's processes have ended
//! println!("removed {} dead nodes, {} files", report.dead_nodes.len(), report.files.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::prelude::{ipc, set_log_level_from_env_or, CallbackProgression, FileName, FilePath, LogLevel, Node, NodeState, SemanticString, SignalHandlingMode};
use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, SignalHandler};

use crate::error::TransportError;
use crate::names::PipelineName;
use crate::termination::TerminationSignal;

pub mod files;

/// iceoryx2 log level set by [`IoxEnv::new`] unless `IOX2_LOG_LEVEL` is set.
pub const DEFAULT_LOG_LEVEL: LogLevel = LogLevel::Error;

/// Directory where POSIX shared memory objects appear on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// What happens to SIGTERM / SIGINT in a process using the iceoryx2 transport.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SignalHandling {
    /// iceoryx2 captures the signals, and every blocking transport call returns
    /// [`TransportError::TerminationRequested`], so the stage can drop its ports and node and
    /// leave no stale resources. The default.
    #[default]
    Surface,
    /// Leave the signals alone: they end the process at once, leaving a dead node for the
    /// supervisor to remove.
    Untouched,
}

impl SignalHandling {
    pub(crate) fn iceoryx_mode(self) -> SignalHandlingMode {
        match self {
            Self::Surface => SignalHandlingMode::HandleTerminationRequests,
            Self::Untouched => SignalHandlingMode::Disabled,
        }
    }

    /// The termination signal that arrived, if any (always `None` for [`Self::Untouched`]).
    /// Consumes the signal, as iceoryx2's WaitSet does. Read from iceoryx2's last captured
    /// signal rather than `SignalHandler::termination_requested`, which folds SIGINT and
    /// SIGTERM into one answer: a service must die by the signal it was sent, so that its
    /// supervisor names that one.
    pub(crate) fn termination_requested(self) -> Option<TerminationSignal> {
        if self != Self::Surface {
            return None;
        }
        match SignalHandler::last_signal()? {
            NonFatalFetchableSignal::Interrupt => Some(TerminationSignal::Interrupt),
            NonFatalFetchableSignal::Terminate => Some(TerminationSignal::Terminate),
            _ => None,
        }
    }
}

/// Options of [`IoxEnv::new`].
#[derive(Clone, Debug)]
pub struct IoxOptions {
    config_file: Option<PathBuf>,
    log_level: LogLevel,
    signal_handling: SignalHandling,
}

impl Default for IoxOptions {
    fn default() -> Self {
        Self { config_file: None, log_level: DEFAULT_LOG_LEVEL, signal_handling: SignalHandling::default() }
    }
}

impl IoxOptions {
    /// The embedded [`EMBEDDED_CONFIG`] (the same settings as `config/iceoryx2.toml`, so the
    /// working directory never matters), [`DEFAULT_LOG_LEVEL`], [`SignalHandling::Surface`].
    pub fn new() -> Self {
        Self::default()
    }
    /// Read the base configuration from `path` (`None`: the embedded [`EMBEDDED_CONFIG`]).
    pub fn config_file(mut self, path: Option<&Path>) -> Self {
        self.config_file = path.map(Path::to_path_buf);
        self
    }
    /// iceoryx2 log level unless `IOX2_LOG_LEVEL` is set.
    pub fn log_level(mut self, level: LogLevel) -> Self {
        self.log_level = level;
        self
    }
    /// What SIGTERM / SIGINT do.
    pub fn signal_handling(mut self, mode: SignalHandling) -> Self {
        self.signal_handling = mode;
        self
    }
}

/// Whether a node's process is alive, as iceoryx2 sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeLiveness {
    /// The process is running.
    Alive,
    /// The process died without cleaning up.
    Dead,
    /// This process may not inspect it.
    Inaccessible,
    /// Its resources are inconsistent.
    Undefined,
}

/// One iceoryx2 node of the pipeline.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node's name (the stage name, for nodes made by [`crate::transport::ipc`]).
    pub name: String,
    /// The node's process id, when known.
    pub pid: Option<i32>,
    /// Alive or dead.
    pub liveness: NodeLiveness,
}

impl NodeInfo {
    fn from_state(state: &NodeState<ipc::Service>) -> Self {
        let details = |view: &dyn NodeView| view.details().as_ref().map(|d| (d.name().as_str().to_owned(), d.process_id().value()));
        let (details, liveness) = match state {
            NodeState::Alive(view) => (details(view), NodeLiveness::Alive),
            NodeState::Dead(view) => (details(view), NodeLiveness::Dead),
            NodeState::Inaccessible(_) => (None, NodeLiveness::Inaccessible),
            NodeState::Undefined(_) => (None, NodeLiveness::Undefined),
        };
        let (name, pid) = match details {
            Some((name, pid)) => (name, Some(pid)),
            None => (format!("node {}", state.node_id().value()), None),
        };
        Self { name, pid, liveness }
    }
}

/// What [`IoxEnv::remove_all`] removed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RemovalReport {
    /// Dead nodes whose stale resources were removed.
    pub dead_nodes: Vec<NodeInfo>,
    /// Remaining files of the pipeline that were deleted.
    pub files: Vec<PathBuf>,
}

/// Errors of the clean-up functions.
#[derive(Debug, thiserror::Error)]
pub enum CleanupError {
    /// Nodes of the pipeline are still alive: stop their processes first.
    #[error("pipeline {pipeline} still has live nodes: {}", names(.alive))]
    StillAlive {
        /// The pipeline.
        pipeline: String,
        /// Its live nodes.
        alive: Vec<NodeInfo>,
    },
    /// A dead node's resources could not be removed.
    #[error("removing the stale resources of dead node {node}: {detail}")]
    StaleNode {
        /// The node.
        node: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Listing nodes failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Deleting a file failed.
    #[error("removing {path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        cause: std::io::Error,
    },
}

fn names(nodes: &[NodeInfo]) -> String {
    nodes
        .iter()
        .map(|n| match n.pid {
            Some(pid) => format!("{} (pid {pid})", n.name),
            None => n.name.clone(),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The iceoryx2 configuration and resources of one pipeline.
#[derive(Debug, Clone)]
pub struct IoxEnv {
    pipeline: PipelineName,
    config: Config,
    signal_handling: SignalHandling,
}

impl IoxEnv {
    /// Loads the base configuration, scopes it to `pipeline`, sets the log level and, for
    /// [`SignalHandling::Surface`], installs iceoryx2's signal capture right away (so a
    /// SIGTERM before the first wait is not lost).
    pub fn new(pipeline: &PipelineName, options: &IoxOptions) -> Result<Self, TransportError> {
        set_log_level_from_env_or(options.log_level);
        let mut config = base_config(options)?;
        let prefix = pipeline.iceoryx_prefix();
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| TransportError::Config(format!("prefix {prefix:?} is not a valid file name: {e:?}")))?;
        check_socket_path(pipeline, &config)?;
        if options.signal_handling == SignalHandling::Surface {
            // Touching the handler installs it; a signal already pending is dropped, which
            // cannot matter before the pipeline has started.
            let _ = SignalHandler::termination_requested();
        }
        Ok(Self { pipeline: pipeline.clone(), config, signal_handling: options.signal_handling })
    }

    /// The pipeline's name.
    pub fn pipeline(&self) -> &PipelineName {
        &self.pipeline
    }

    /// The pipeline's iceoryx2 configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The signal handling chosen at construction.
    pub fn signal_handling(&self) -> SignalHandling {
        self.signal_handling
    }

    /// `error` with the pipeline, where its files are and the likely cause
    /// ([`files::diagnosis`]) when it is iceoryx2's own.
    pub fn explain(&self, error: TransportError) -> TransportError {
        match error {
            TransportError::Iceoryx { operation, link, detail, context: None } => {
                TransportError::Iceoryx { operation, link, detail, context: Some(files::diagnosis(self)) }
            }
            other => other,
        }
    }

    /// All iceoryx2 nodes of this pipeline, alive or dead.
    pub fn nodes(&self) -> Result<Vec<NodeInfo>, TransportError> {
        let mut nodes = Vec::new();
        self.for_each_node(|state| nodes.push(NodeInfo::from_state(&state)))?;
        Ok(nodes)
    }

    /// Removes the stale resources of every dead node of this pipeline; returns those nodes.
    pub fn remove_dead_nodes(&self) -> Result<Vec<NodeInfo>, CleanupError> {
        let mut dead = Vec::new();
        self.for_each_node(|state| {
            if let NodeState::Dead(view) = state {
                let info = NodeInfo::from_state(&NodeState::Dead(view.clone()));
                dead.push((info, view));
            }
        })?;
        let mut removed = Vec::with_capacity(dead.len());
        for (info, view) in dead {
            match view.try_remove_stale_resources() {
                // Its resources went with an earlier clean-up cut short (its files are
                // removed with the rest below): nothing is left to do for it.
                Ok(()) | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {}
                Err(e) => return Err(CleanupError::StaleNode { node: info.name.clone(), detail: format!("{e:?}") }),
            }
            removed.push(info);
        }
        Ok(removed)
    }

    /// Removes everything this pipeline left behind: the stale resources of its dead nodes,
    /// then every remaining file with its prefix. Fails, removing nothing, while any of its
    /// nodes is alive. A live viewer ([`crate::live::OBSERVER_NODE`]) does not count: it holds
    /// what it mapped until it leaves, and must never keep a pipeline from ending.
    pub fn remove_all(&self) -> Result<RemovalReport, CleanupError> {
        let alive: Vec<NodeInfo> = self.nodes()?.into_iter().filter(|n| n.liveness == NodeLiveness::Alive && n.name != crate::live::OBSERVER_NODE).collect();
        if !alive.is_empty() {
            return Err(CleanupError::StillAlive { pipeline: self.pipeline.to_string(), alive });
        }
        let dead_nodes = self.remove_dead_nodes()?;
        let files = self.leftover_files();
        for path in &files {
            match std::fs::remove_file(path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(CleanupError::Io { path: path.clone(), cause: source }),
            }
        }
        // A dead node's own directory (named by its node id, all digits) goes once empty;
        // iceoryx2's shared `nodes` and `services` directories stay.
        let node_dirs: std::collections::BTreeSet<&Path> = files
            .iter()
            .filter_map(|f| f.parent())
            .filter(|d| d.file_name().and_then(|n| n.to_str()).is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())))
            .collect();
        for dir in node_dirs {
            let _ = std::fs::remove_dir(dir);
        }
        Ok(RemovalReport { dead_nodes, files })
    }

    /// Removes what this pipeline left behind ([`Self::remove_all`]) only if it is
    /// abandoned: every node it has is dead (none alive, being created or unreadable), and
    /// none of its files changed in the last `min_age` (a pipeline whose first node is still
    /// being created has young files). `Ok(None)`: not abandoned, nothing touched.
    pub fn remove_if_abandoned(&self, min_age: std::time::Duration) -> Result<Option<RemovalReport>, CleanupError> {
        if self.nodes()?.iter().any(|n| n.liveness != NodeLiveness::Dead) {
            return Ok(None);
        }
        let files = self.leftover_files();
        let young = |path: &PathBuf| std::fs::symlink_metadata(path).and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_none_or(|age| age < min_age);
        if files.is_empty() || files.iter().any(young) {
            return Ok(None);
        }
        self.remove_all().map(Some)
    }

    /// Every file of this pipeline under the iceoryx2 root directory and in [`SHM_DIR`].
    pub fn leftover_files(&self) -> Vec<PathBuf> {
        let prefix = self.pipeline.iceoryx_prefix();
        let root = String::from_utf8_lossy(self.config.global.root_path().as_bytes()).into_owned();
        let mut files = Vec::new();
        collect_prefixed(Path::new(&root), &prefix, true, &mut files);
        collect_prefixed(Path::new(SHM_DIR), &prefix, false, &mut files);
        files.sort();
        files
    }

    fn for_each_node(&self, mut f: impl FnMut(NodeState<ipc::Service>)) -> Result<(), TransportError> {
        Node::<ipc::Service>::list(&self.config, |state| {
            f(state);
            CallbackProgression::Continue
        })
        .map_err(|e| TransportError::iceoryx("list nodes", self.pipeline.as_str(), e))
    }
}

/// The pipelines that have files under the iceoryx2 root directory of `options`' settings or
/// in [`SHM_DIR`] (names taken from this user's `sinscal.u<uid>.<pipeline>.` prefix), alive or not.
pub fn pipelines_with_files(options: &IoxOptions) -> Result<Vec<PipelineName>, TransportError> {
    let config = base_config(options)?;
    let root = String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned();
    let root_prefix = crate::names::user_prefix();
    let mut files = Vec::new();
    collect_prefixed(Path::new(&root), &root_prefix, true, &mut files);
    collect_prefixed(Path::new(SHM_DIR), &root_prefix, false, &mut files);
    let mut names: Vec<PipelineName> = files
        .iter()
        .filter_map(|path| {
            let file = path.file_name()?.to_str()?;
            let name = file.strip_prefix(&root_prefix)?.split('.').next()?;
            PipelineName::new(name).ok()
        })
        .collect();
    names.sort();
    names.dedup();
    Ok(names)
}

/// The pipeline's iceoryx2 settings, compiled in: `config/iceoryx2.toml` of the repository.
pub const EMBEDDED_CONFIG: &str = include_str!("../../config/iceoryx2.toml");

/// Longest path of a Unix socket, in bytes, without the final NUL (`sun_path` is 108 bytes).
pub const MAX_SOCKET_PATH_BYTES: usize = 107;
/// Longest listener id in an event socket's name (iceoryx2 0.10 writes a `u128` in decimal).
const LISTENER_ID_DIGITS: usize = 39;

/// Fails, naming the pipeline, its longest socket path and the limit, when an event socket
/// of `pipeline` could exceed the Unix socket path limit: iceoryx2 0.10 names it
/// `<root><prefix><listener id><event suffix>`, and the prefix holds the name.
fn check_socket_path(pipeline: &PipelineName, config: &Config) -> Result<(), TransportError> {
    let root = String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned();
    let longest = root.len() + config.global.prefix.as_bytes().len() + LISTENER_ID_DIGITS + config.global.service.event_connection_suffix.as_bytes().len();
    if longest <= MAX_SOCKET_PATH_BYTES {
        return Ok(());
    }
    let fits = pipeline.as_str().len().checked_sub(longest - MAX_SOCKET_PATH_BYTES).filter(|n| *n > 0);
    let advice = match fits {
        Some(n) => format!("use a name of at most {n} characters"),
        None => format!("no name fits under {root}: set {} or TMPDIR to a shorter directory", crate::run_state::RUNTIME_DIR_ENV),
    };
    Err(TransportError::Config(format!(
        "pipeline name {pipeline} is too long: its event sockets under {root} would need paths of up to {longest} bytes, and Unix allows {MAX_SOCKET_PATH_BYTES}; {advice}"
    )))
}

/// The settings before the pipeline's prefix: the file's, or the embedded ones with the root
/// path this user's own ([`crate::run_state::iceoryx_root`]), so users never share a
/// directory and another user's files are never opened.
fn base_config(options: &IoxOptions) -> Result<Config, TransportError> {
    match &options.config_file {
        Some(path) => load_config(path),
        None => {
            let mut config = embedded_config()?;
            let root = crate::run_state::iceoryx_root().map_err(|e| TransportError::Config(e.to_string()))?;
            let text = format!("{}/", root.display());
            let path = iceoryx2::prelude::Path::new(text.as_bytes()).map_err(|e| TransportError::Config(format!("iceoryx2 root {text}: not a valid path ({e:?})")))?;
            config.global.set_root_path(&path);
            Ok(config)
        }
    }
}

fn embedded_config() -> Result<Config, TransportError> {
    toml::from_str(EMBEDDED_CONFIG).map_err(|e| TransportError::Config(format!("embedded iceoryx2 settings: {e}")))
}

fn load_config(path: &Path) -> Result<Config, TransportError> {
    let text = path.to_string_lossy();
    let file = FilePath::new(text.as_bytes()).map_err(|e| TransportError::Config(format!("{text}: not a valid path ({e:?})")))?;
    Config::from_file(&file).map_err(|e| TransportError::Config(format!("{text}: {e:?}")))
}

/// Appends the files in `dir` (recursively if `recurse`) whose name starts with `prefix`.
/// Unreadable directories are skipped: they hold nothing this pipeline could have made.
fn collect_prefixed(dir: &Path, prefix: &str, recurse: bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            if recurse {
                collect_prefixed(&path, prefix, recurse, out);
            }
        } else if entry.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
}
