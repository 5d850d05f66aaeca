//! `hw-bridge`: runs piezolab's core against a real or simulated stage.
//!
//! Subcommands: `run` (an experiment, headless), `identify` (least-squares
//! ARX model of a stage or a CSV), `tune` (PSO), `analyze` (closed-loop
//! analysis), `autotune` (identify + tune, end to end), `serve` (the lab),
//! `emulate-stage` (a DAQ microcontroller over a pseudo-terminal).
//! Exit status: 0 success, 2 refused input (one line on stderr), 1 other failure.
#![deny(clippy::unwrap_used)]

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use piezolab_hw_bridge::{analyze, autotune, emulate, identify, realtime, run, serve, tune};

/// Runs piezolab experiments against a real or simulated piezo stage.
#[derive(Parser, Debug)]
#[command(name = "hw-bridge", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run an experiment file and print its metrics.
    Run(run::RunArgs),
    /// Identify an ARX model of a stage (simulated) or of measured data (CSV).
    Identify(identify::IdentifyArgs),
    /// Tune a controller's parameters by particle swarm optimisation.
    Tune(tune::TuneArgs),
    /// Closed-loop analysis of an experiment's controller on its nominal model.
    Analyze(analyze::AnalyzeArgs),
    /// Identify the stage, then tune a law on it: plug and run.
    Autotune(autotune::AutotuneArgs),
    /// Serve the browser lab, and a stage to it over WebSocket (loopback only by default).
    Serve(serve::ServeArgs),
    /// Play a DAQ microcontroller over a pseudo-terminal, the simulated stage behind it.
    EmulateStage(emulate::EmulateArgs),
    /// Jitter benchmark of the real-time thread (developers).
    #[command(hide = true)]
    RtBench(realtime::bench::RtBenchArgs),
    /// Paces synthetic rows through the recorder (developers, the kill -9 test).
    #[command(hide = true)]
    RecordDemo(realtime::bench::RecordDemoArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
            }
            // A bad command line is refused input: one line, status 2.
            // clap's message, up to its usage block, folded into one line.
            let msg = e.to_string();
            let what: Vec<&str> = msg
                .lines()
                .map(str::trim)
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more"))
                .filter(|l| !l.is_empty())
                .collect();
            let what = what.join(" ");
            let what = what.strip_prefix("error: ").unwrap_or(&what);
            eprintln!("hw-bridge: {what} (see hw-bridge --help)");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Run(a) => run::main(a),
        Command::Identify(a) => identify::main(a),
        Command::Tune(a) => tune::main(a),
        Command::Analyze(a) => analyze::main(a),
        Command::Autotune(a) => autotune::main(a),
        Command::Serve(a) => serve::main(a),
        Command::EmulateStage(a) => emulate::main(a),
        Command::RtBench(a) => realtime::bench::rt_bench(a),
        Command::RecordDemo(a) => realtime::bench::record_demo(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hw-bridge: {}", e.one_line());
            ExitCode::from(e.exit_code())
        }
    }
}
