//! Every option and positional that takes a value takes a negative number too:
//! `--latitude -33.9` is a southern site, and `--gravity -1` must reach the option's own
//! range check rather than stop at clap's "unexpected argument '-1'". A value that is not a
//! number still cannot start with `-`, so a forgotten value (`--replay --realtime`) is still
//! caught. The `sinscal` tree and each `sinscal-<service>` binary's are made with it.

/// `command` and all its subcommands with every value-taking argument accepting a negative
/// number (clap 4 sets this per argument only).
pub fn numbers_may_be_negative(command: clap::Command) -> clap::Command {
    command.mut_args(|arg| if arg.get_action().takes_values() { arg.allow_negative_numbers(true) } else { arg }).mut_subcommands(numbers_may_be_negative)
}
