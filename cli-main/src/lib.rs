//! The shared `main()` of the workspace's binaries: tracing to stderr (`RUST_LOG`, default
//! `warn`), the clap parse (exit 2 on a usage error, 0 for `--help` / `--version`), and the
//! error print with the binary's mapping of error types to exit codes.

use std::process::ExitCode;

/// How a binary's `main()` reports: its error prefix and its log colouring.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preamble {
    /// Printed before an error's chain on stderr, e.g. `"error: "`.
    pub error_prefix: &'static str,
    /// Colour the log only when stderr is a terminal (otherwise the subscriber's default).
    pub ansi_only_on_terminal: bool,
}

impl Preamble {
    /// Set up tracing, parse the command line into `C`, run `body` and turn its error into
    /// the exit code `exit_code` gives (after printing it with the prefix).
    pub fn run<C: clap::Parser>(
        &self,
        body: impl FnOnce(C) -> anyhow::Result<ExitCode>,
        exit_code: impl FnOnce(&anyhow::Error) -> u8,
    ) -> ExitCode {
        self.init_tracing();
        let cli = match C::try_parse() {
            Ok(c) => c,
            Err(e) => return usage_exit(&e),
        };
        match body(cli) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("{}{e:#}", self.error_prefix);
                ExitCode::from(exit_code(&e))
            }
        }
    }

    fn init_tracing(&self) {
        let builder = tracing_subscriber::fmt()
            .with_env_filter(
                tracing_subscriber::EnvFilter::try_from_default_env()
                    .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
            )
            .with_writer(std::io::stderr);
        if self.ansi_only_on_terminal {
            builder
                .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
                .init();
        } else {
            builder.init();
        }
    }
}

/// Print a clap parse error (or the help / version text) and give its exit code: 2 for a
/// usage error, 0 for `--help` and `--version`.
pub fn usage_exit(e: &clap::Error) -> ExitCode {
    let _ = e.print();
    if e.use_stderr() {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[arg(long)]
        n: u32,
    }

    #[test]
    fn a_usage_error_exits_2_and_help_exits_0() {
        let bad = Cli::try_parse_from(["x", "--n", "nope"]).unwrap_err();
        assert_eq!(usage_exit(&bad), ExitCode::from(2));
        let help = Cli::try_parse_from(["x", "--help"]).unwrap_err();
        assert_eq!(usage_exit(&help), ExitCode::SUCCESS);
    }
}
