//! The `leap` binary: a thin layer of orchestration, I/O and printing over the
//! libraries (leap-hsa, leap-sim, leap-data, leap-bag, leap-method), which do the work.
//!
//! Errors surface here through anyhow with context naming the file or argument;
//! the process exits non-zero and prints the whole cause chain, never a panic.

mod cli;
mod cmd;
mod demo;
mod io;
mod plot;
mod progress;
mod units;

use clap::Parser;

use cli::{Command, SimCommand};

fn main() {
    default_sigpipe();
    let args = cli::Cli::parse();
    if let Err(e) = run(args) {
        eprintln!("error: {}", error_chain(&e));
        std::process::exit(1);
    }
}

/// Rust ignores SIGPIPE, so printing into a closed pipe (`leap sim characterize |
/// head`) makes `println!` panic; restoring the default ends the process quietly,
/// as every Unix tool does. Output files are unaffected (they are written to a
/// temporary file and renamed, never to stdout).
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The cause chain on one line. Some library errors already print their source in
/// their own message; a cause whose text is already there is not repeated.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

fn run(args: cli::Cli) -> anyhow::Result<()> {
    match args.command {
        Command::Sim(SimCommand::Characterize(a)) => cmd::sim::characterize(a),
        Command::Sim(SimCommand::Wrench(a)) => cmd::sim::wrench(a),
        Command::Sim(SimCommand::Record(a)) => cmd::sim::record(a),
        Command::Sim(SimCommand::Campaign(a)) => cmd::sim::campaign(a),
        Command::Sim(SimCommand::WristRecord(a)) => cmd::wrist_sim::record(a),
        Command::Sim(SimCommand::WristRom(a)) => cmd::wrist_sim::rom(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Adapt(a) => cmd::adapt::run(a),
        Command::Predict(a) => cmd::predict::run(a),
        Command::Diagnose(a) => cmd::diagnose::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Track(a) => cmd::track::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Import(a) => cmd::bag::import(a),
        Command::Export(a) => cmd::bag::export(a),
        Command::Ros2(a) => cmd::ros2::run(a),
        Command::Wrist(c) => cmd::wrist::run(c),
    }
}

#[cfg(test)]
mod tests {
    use super::error_chain;

    #[test]
    fn causes_already_in_a_message_are_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(io).context("I/O error on m.json: no such file");
        let e = e.context("loading model bundle m");
        assert_eq!(
            error_chain(&e),
            "loading model bundle m: I/O error on m.json: no such file"
        );
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_chain(&e), "outer: inner");
    }
}
