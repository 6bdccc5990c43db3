//! The documentation cannot drift from the command line: every command line the README and
//! the book (`docs/**/*.md`) show in a code block (fenced or indented) that runs `sinscal`,
//! a `sinscal-<service>` binary or `cargo run --bin sinscal -- ...` must parse with the
//! parser the binaries use. Parse only: nothing is run, so placeholders such as `FILE` are
//! fine wherever the option takes any value.

mod common;

use std::fs;
use std::path::{Path, PathBuf};

use clap::{Args, FromArgMatches};
use sinscal_services::cli::Cli;
use sinscal_services::service::bridge::BridgeArgs;

/// The service binaries whose options are those of `sinscal service <name>` (each binary's
/// `main` parses the same argument struct as that subcommand).
const SERVICE_BINARIES: [(&str, &str); 6] = [
    ("sinscal-imu-sim", "imu-sim"),
    ("sinscal-compensator", "compensator"),
    ("sinscal-navigator", "navigator"),
    ("sinscal-estimator", "estimator"),
    ("sinscal-replay", "replay"),
    ("sinscal-record", "record"),
];

/// One command line found in the documentation.
#[derive(Debug)]
struct DocCommand {
    file: PathBuf,
    text: String,
}

/// README.md and every Markdown file under docs/, in a fixed order.
fn documentation_files(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, found: &mut Vec<PathBuf>) {
        let entries = fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()));
        for entry in entries {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                walk(&path, found);
            } else if path.extension().is_some_and(|ext| ext == "md") {
                found.push(path);
            }
        }
    }
    let mut files = vec![root.join("README.md")];
    walk(&root.join("docs"), &mut files);
    files.sort();
    files
}

/// The lines of `text` inside code blocks, numbered from 1, with `\` continuations joined
/// (numbered by their first line). A fenced block runs between two ``` (or ~~~) lines; an
/// indented one is a run of lines indented by four spaces or a tab that follows a blank line.
fn code_lines(text: &str) -> Vec<(usize, String)> {
    let mut lines = Vec::new();
    let mut in_fence = false;
    let mut previous_blank = true;
    let mut previous_indented_code = false;
    let mut pending: Option<(usize, String)> = None;
    for (index, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let is_code = if trimmed.starts_with("```") || trimmed.starts_with("~~~") {
            in_fence = !in_fence;
            false
        } else if in_fence {
            true
        } else {
            let indented = line.starts_with("    ") || line.starts_with('\t');
            let code = indented && !trimmed.is_empty() && (previous_blank || previous_indented_code);
            previous_indented_code = code || (previous_indented_code && trimmed.is_empty());
            code
        };
        previous_blank = trimmed.is_empty();
        if !is_code {
            continue;
        }
        let (number, mut joined) = pending.take().unwrap_or((index + 1, String::new()));
        match trimmed.strip_suffix('\\') {
            Some(head) => {
                joined.push_str(head);
                joined.push(' ');
                pending = Some((number, joined));
            }
            None => {
                joined.push_str(trimmed);
                lines.push((number, joined));
            }
        }
    }
    lines
}

/// `line` up to the first shell operator or comment outside quotes (`|`, `>`, `<`, `&`, `;`,
/// or a `#` that starts a word): what the shell passes to the first program.
fn first_command(line: &str) -> &str {
    let mut quote = None;
    let mut previous = ' ';
    for (at, c) in line.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '\'' || c == '"' => quote = Some(c),
            None if matches!(c, '|' | '>' | '<' | '&' | ';') => return &line[..at],
            None if c == '#' && previous.is_whitespace() => return &line[..at],
            None => {}
        }
        previous = c;
    }
    line
}

/// What a documented command line runs, as the argument vector of the parser to check it
/// with; `None` when it runs no sinscal binary.
fn sinscal_argv(words: &[String]) -> Option<(Checker, Vec<String>)> {
    // Leading `NAME=value` assignments set the environment, not arguments.
    let words: Vec<&str> = words.iter().map(String::as_str).skip_while(|w| w.contains('=') && !w.starts_with('-')).collect();
    let (program, arguments): (&str, &[&str]) = match words.as_slice() {
        ["cargo", "run", rest @ ..] => {
            let bin = rest.iter().position(|w| *w == "--bin").and_then(|at| rest.get(at + 1))?;
            let separator = rest.iter().position(|w| *w == "--");
            (bin, separator.map_or(&[][..], |at| &rest[at + 1..]))
        }
        [first, rest @ ..] => (first.rsplit('/').next().unwrap_or(first), rest),
        [] => return None,
    };
    let arguments = arguments.iter().map(|w| w.to_string());
    if program == "sinscal" {
        return Some((Checker::Sinscal, std::iter::once("sinscal".to_string()).chain(arguments).collect()));
    }
    if program == "sinscal-bridge" {
        return Some((Checker::Bridge, std::iter::once(program.to_string()).chain(arguments).collect()));
    }
    let (_, service) = SERVICE_BINARIES.iter().find(|(binary, _)| *binary == program)?;
    let head = ["sinscal", "service", service].map(String::from);
    Some((Checker::Sinscal, head.into_iter().chain(arguments).collect()))
}

/// The parser a documented command line is checked with.
#[derive(Clone, Copy, Debug)]
enum Checker {
    /// `sinscal` (its subcommands and the hidden `service` ones).
    Sinscal,
    /// `sinscal-bridge`.
    Bridge,
}

/// Parse `argv` as the binary would; `Err` holds clap's first line of complaint.
fn parse(parser: Checker, argv: &[String]) -> Result<(), String> {
    let outcome = match parser {
        Checker::Sinscal => Cli::try_parse_args(argv).map(drop),
        Checker::Bridge => BridgeArgs::augment_args(clap::Command::new("sinscal-bridge").version("0"))
            .try_get_matches_from(argv)
            .and_then(|matches| BridgeArgs::from_arg_matches(&matches))
            .map(drop),
    };
    match outcome {
        Ok(()) => Ok(()),
        // `--help` and `--version` are parsed successfully; clap reports them as "errors".
        Err(e) if matches!(e.kind(), clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion) => Ok(()),
        Err(e) => Err(e.to_string().lines().next().unwrap_or("").to_string()),
    }
}

/// Every sinscal command line of the documentation, and what each failure says.
fn check_documentation(root: &Path) -> (Vec<DocCommand>, Vec<String>) {
    let mut commands = Vec::new();
    let mut failures = Vec::new();
    for file in documentation_files(root) {
        let text = fs::read_to_string(&file).unwrap_or_else(|e| panic!("cannot read {}: {e}", file.display()));
        let shown = file.strip_prefix(root).unwrap_or(&file).to_path_buf();
        for (line, code) in code_lines(&text) {
            let command = first_command(code.strip_prefix("$ ").unwrap_or(&code));
            let Some(words) = shlex::split(command) else {
                if command.contains("sinscal") {
                    failures.push(format!("{}:{line}: unbalanced quotes: {code}", shown.display()));
                }
                continue;
            };
            let Some((parser, argv)) = sinscal_argv(&words) else { continue };
            if let Err(reason) = parse(parser, &argv) {
                failures.push(format!("{}:{line}: {reason}\n    {code}", shown.display()));
            }
            commands.push(DocCommand { file: shown.clone(), text: code.clone() });
        }
    }
    (commands, failures)
}

#[test]
fn every_documented_command_line_parses() {
    let root = common::workspace();
    let (commands, failures) = check_documentation(&root);
    assert!(failures.is_empty(), "{} of {} documented command lines do not parse:\n{}", failures.len(), commands.len(), failures.join("\n"));
    // The check found what it is for: the README's main command, and the book's commands.
    let main = "cargo run --release --bin sinscal -- calibrate --config config/swing.toml";
    assert!(commands.iter().any(|c| c.file == Path::new("README.md") && c.text == main), "the README's main command was not found: {commands:#?}");
    assert!(commands.iter().filter(|c| c.file.starts_with("docs")).count() >= 50, "too few command lines found in docs/: {commands:#?}");
}

#[test]
fn a_command_line_the_cli_refuses_is_reported_with_its_file_and_line() {
    let dir = common::scratch("docs-commands", "refused");
    fs::create_dir_all(dir.join("docs/src")).expect("a scratch docs directory");
    fs::write(dir.join("README.md"), "Run:\n\n    sinscal calibrate --config config/swing.toml\n").expect("a scratch README");
    let page = "# Page\n\n```sh\nsinscal calibrate --no-such-option 3   # a typo\nsinscal-estimator --pipeline p1 --result r.json\n```\n\n    cargo run --release --bin sinscal -- plan\n";
    fs::write(dir.join("docs/src/page.md"), page).expect("a scratch page");
    let (commands, failures) = check_documentation(&dir);
    assert_eq!(commands.len(), 4, "{commands:#?}");
    assert_eq!(failures.len(), 2, "{failures:#?}");
    assert!(failures[0].starts_with("docs/src/page.md:4: error: unexpected argument '--no-such-option'"), "{}", failures[0]);
    assert!(failures[1].starts_with("docs/src/page.md:8: error: the following required arguments were not provided"), "{}", failures[1]);
    fs::remove_dir_all(&dir).expect("the scratch directory removed");
}

#[test]
fn the_cli_definition_is_consistent() {
    Cli::tree().debug_assert();
}
