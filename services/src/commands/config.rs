//! `sinscal config list` and `sinscal config show NAME`: the configs and schemes compiled into
//! the program, to start a case of one's own from.

use anyhow::{bail, Result};
use clap::Subcommand;
use sinscal::config::{builtin_file, builtin_files};

/// Longest description `config list` prints beside a name, in characters.
const DESCRIPTION_CHARS: usize = 90;

/// The `sinscal config` subcommands.
#[derive(Subcommand)]
pub enum ConfigCommand {
    /// List the shipped configs and schemes, each with the first sentence of its comment.
    List,
    /// Print a shipped config or scheme (by path, file name or name: `config/short.toml`,
    /// `short`, `schemes/short`, `z_only`), to save and edit. A config names its scheme
    /// relative to itself (`scheme = "schemes/short.toml"`); a scheme not found there is the
    /// shipped one of that name.
    Show {
        /// The config or scheme.
        name: String,
    },
}

/// The first sentence of a file's leading comment, at most [`DESCRIPTION_CHARS`] long.
fn description(text: &str) -> String {
    let comment: Vec<&str> = text.lines().map_while(|line| line.strip_prefix('#')).map(str::trim).collect();
    let joined = comment.join(" ");
    // A sentence ends at a full stop before a capital ("Fig. 5" goes on).
    let end = joined.match_indices(". ").find(|(at, _)| joined[at + 2..].starts_with(char::is_uppercase)).map_or(joined.len(), |(at, _)| at);
    let sentence = joined[..end].trim_end_matches('.');
    if sentence.chars().count() > DESCRIPTION_CHARS {
        let cut: String = sentence.chars().take(DESCRIPTION_CHARS - 3).collect();
        format!("{cut}...")
    } else {
        sentence.to_string()
    }
}

/// The listing: one line per shipped file, its path and its description.
pub fn listing() -> String {
    let width = builtin_files().map(|(name, _)| name.len()).max().unwrap_or(0);
    builtin_files().map(|(name, text)| format!("{name:<width$}  {}\n", description(text))).collect()
}

/// Run `sinscal config`.
pub fn run(command: ConfigCommand) -> Result<()> {
    match command {
        ConfigCommand::List => print!("{}", listing()),
        ConfigCommand::Show { name } => match builtin_file(&name) {
            Some((_, text)) => print!("{text}"),
            None => bail!("{name}: not a shipped config or scheme (`sinscal config list` lists them)"),
        },
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_listing_names_every_shipped_file_with_its_first_sentence() {
        let listing = listing();
        assert_eq!(listing.lines().count(), builtin_files().count());
        let z_only = listing.lines().find(|line| line.starts_with("config/schemes/z_only.toml")).unwrap();
        assert!(z_only.contains("A scheme a user might write: the alignment dwell, then turns about z only"), "{z_only}");
    }

    #[test]
    fn a_description_is_cut_to_its_first_sentence_and_length() {
        assert_eq!(description("# One dwell. Then more.\nname = 1"), "One dwell");
        assert_eq!(description("# As in Fig. 5 of the paper.\n# Then more."), "As in Fig. 5 of the paper");
        assert_eq!(description(&format!("# {}", "a".repeat(200))).chars().count(), DESCRIPTION_CHARS);
        assert_eq!(description("name = 1"), "");
    }
}
