//! The `vgyro` command line. Errors are typed in the library and turned into messages
//! here; exit codes: 0 success, 1 runtime failure, 2 bad usage or bad configuration.

mod commands;

use clap::{Parser, Subcommand};
use commands::cli::UsageError;
use vgyro::config::ConfigError;

#[derive(Parser)]
#[command(
    name = "vgyro",
    version,
    about = "Gyro-array daemon: N MEMS gyros -> one virtual gyro"
)]
struct Cli {
    /// Log level (error, warn, info, debug, trace); RUST_LOG overrides it.
    #[arg(long, global = true, default_value = "info")]
    log_level: String,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the daemon on the configured ports (or the built-in simulated board).
    Run(Box<commands::run::Args>),
    /// Generate a simulated board's byte stream (and its ground truth).
    Simulate(commands::simulate::Args),
    /// Record the raw bytes of a serial port into a dump file.
    Record(commands::record::Args),
    /// Replay a dump through the whole pipeline.
    Replay(Box<commands::replay::Args>),
    /// Allan deviation analysis of a dump or a column file, with a noise-model fit.
    Allan(commands::allan::Args),
    /// Solve the Riccati equation for the configured array and print the theory.
    Analyze(commands::analyze::Args),
    /// Accuracy benchmark against known truth on the simulated board.
    Eval(commands::eval::Args),
    /// Decode and print the UDP output (binary or JSON) arriving at ADDR.
    Listen(commands::listen::Args),
    /// Import logs (a CSV per unit, CSV column groups, a ROS 2 MCAP bag) into a dump.
    Import(Box<commands::import::Args>),
    /// Decode a dump and print its counters and a summary.
    Inspect(commands::inspect::Args),
}

fn main() {
    let cli = Cli::parse();
    // RustDDS (`[ros2]`) logs every discovery step it retries at warn level, several a
    // second while a peer is only reachable by loopback; its write errors reach the log
    // and the summary through the publisher anyway. `RUST_LOG=rustdds=warn` shows them.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| {
            tracing_subscriber::EnvFilter::try_new(format!("{},rustdds=off", cli.log_level))
        })
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,rustdds=off"));
    // Colour only on a terminal, and never with NO_COLOR set (https://no-color.org): a
    // log file or the systemd journal gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .init();
    if let Err(e) = real_main(cli) {
        let code = if e.downcast_ref::<ConfigError>().is_some()
            || e.downcast_ref::<UsageError>().is_some()
            || e.downcast_ref::<vgyro::import::ImportError>()
                .is_some_and(vgyro::import::ImportError::is_usage)
        {
            2
        } else {
            1
        };
        // The cause chain, each cause once: most of our errors already name their
        // source in their own message (`path: No such file or directory`).
        let mut msg = e.to_string();
        for cause in e.chain().skip(1) {
            let c = cause.to_string();
            if !msg.contains(&c) {
                msg.push_str(": ");
                msg.push_str(&c);
            }
        }
        eprintln!("vgyro: {msg}");
        std::process::exit(code);
    }
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    match cli.cmd {
        Cmd::Run(a) => commands::run::run(*a),
        Cmd::Simulate(a) => commands::simulate::run(a),
        Cmd::Record(a) => commands::record::run(a),
        Cmd::Replay(a) => commands::replay::run(*a),
        Cmd::Allan(a) => commands::allan::run(a),
        Cmd::Analyze(a) => commands::analyze::run(a),
        Cmd::Eval(a) => commands::eval::run(a),
        Cmd::Listen(a) => commands::listen::run(a),
        Cmd::Import(a) => commands::import::run(*a),
        Cmd::Inspect(a) => commands::inspect::run(a),
    }
}
