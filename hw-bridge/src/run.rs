//! `hw-bridge run FILE [--json] [--csv OUT]`: one experiment, headless.
//!
//! Output and errors exactly as the experiment format's "What a run reports":
//! `--json` prints core's [`Summary`] as one JSON object on stdout; `--csv`
//! writes the trace; a refused file exits with status 2 and one line on stderr.
//! Loading (read, parse, resolve `samples` files) lives here too, in
//! [`load`], for every subcommand that takes an experiment file.

use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use piezolab_core::reference::ReferenceConfig;
use piezolab_core::runner::{self, MeasuredLoop, Row, RunOutput, Sink, Summary};
use piezolab_core::{ConfigError, Experiment, ExperimentFile};

use crate::BridgeError;
use crate::backend::Backend;
use crate::session::{LiveRun, Plan};

/// Options of `hw-bridge run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The experiment file (TOML or JSON).
    pub file: PathBuf,
    /// Print the summary as one JSON object on stdout (the spec's format).
    #[arg(long)]
    pub json: bool,
    /// Write the trace as CSV to this file (header `t_s,y_d_um,y_um,u_v,e_um`
    /// then the controller's own signals), streamed as the run goes.
    #[arg(long, value_name = "OUT")]
    pub csv: Option<PathBuf>,
    /// Pace the run in real time at Ts on the real-time thread (the JSON
    /// gains `timing`: rate, jitter percentiles, overruns).
    #[arg(long)]
    pub paced: bool,
    /// Run at this sample rate instead of the file's `run.sample_time_s`
    /// (Ts = 1/R; the run keeps its duration), Hz.
    #[arg(long, value_name = "R")]
    pub rate_hz: Option<f64>,
    /// The stage: `sim` (the file's simulated stage) or `serial:PATH` (a DAQ
    /// microcontroller, or `hw-bridge emulate-stage`).
    #[arg(long, value_name = "sim | serial:PATH", default_value = "sim",
          value_parser = crate::backend::parse_backend)]
    pub backend: Backend,
    /// Record every sample to `DIR/NAME.csv` and the summary to
    /// `DIR/NAME.json` as the run goes (flushed every few ms).
    #[arg(long, value_name = "DIR")]
    pub record_dir: Option<PathBuf>,
}

/// Runs `hw-bridge run`.
pub fn main(args: RunArgs) -> Result<(), BridgeError> {
    let mut file = load(&args.file)?;
    if let Some(r) = args.rate_hz {
        if !(r.is_finite() && r > 0.0) {
            return Err(ConfigError::invalid(
                "--rate-hz",
                format!("{r}: expected a rate above 0 Hz"),
            )
            .into());
        }
        file.run.sample_time_s = 1.0 / r;
    }
    let exp = Experiment::new(file)?;
    let live = args.paced || args.backend != Backend::Sim || args.record_dir.is_some();
    if live {
        if args.csv.is_some() {
            return Err(ConfigError::invalid(
                "--csv",
                "with --paced, --backend or --record-dir, the trace is recorded by \
                 --record-dir (the same columns): give that instead",
            )
            .into());
        }
        return run_live(&args, exp);
    }
    // Open the CSV before the run: an unwritable path fails at once, not
    // after the run's time is spent.
    let csv = match &args.csv {
        Some(path) => Some(CsvSink::create(path, exp.ts())?),
        None => None,
    };
    // No trace in memory: the CSV streams, the metrics and the digest too,
    // so memory stays bounded however long the run.
    let lp = MeasuredLoop::untraced(&exp)?;
    let (out, csv) = run_to_end(lp, csv);
    if let Some(c) = csv {
        c.finish()?;
    }
    report(
        &args,
        &exp,
        &out.summary,
        out.trip.as_ref().map(|t| t.1.to_string()),
    )
}

/// Runs a loop to its end, streaming its rows into the CSV, if any.
fn run_to_end(mut lp: MeasuredLoop, mut csv: Option<CsvSink>) -> (RunOutput, Option<CsvSink>) {
    match &mut csv {
        Some(c) => {
            c.header(lp.closed_loop().signal_names());
            lp.run_to_end_with(c);
        }
        None => lp.run_to_end(),
    }
    (lp.finish(), csv)
}

/// The run on the real-time thread (`--paced`, `--backend`, `--record-dir`):
/// the same path `hw-bridge serve` runs experiments on. SIGINT and SIGTERM
/// stop the run: the output ramps to the safe value, the stage is parked,
/// the record is closed with every sample, and the status is 1.
fn run_live(args: &RunArgs, exp: Experiment) -> Result<(), BridgeError> {
    let signalled = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&signalled))
            .map_err(|e| BridgeError::Other(format!("signal handlers: {e}")))?;
    }
    // A file-size limit (RLIMIT_FSIZE) must fail the record's write
    // (EFBIG, reported), not kill the process with the stage driven:
    // SIGXFSZ's default action is to terminate.
    signal_hook::flag::register(
        signal_hook::consts::SIGXFSZ,
        Arc::new(AtomicBool::new(false)),
    )
    .map_err(|e| BridgeError::Other(format!("signal handlers: {e}")))?;
    let samples = exp.samples();
    let plan = Plan {
        exp: exp.clone(),
        backend: args.backend.clone(),
        paced: args.paced,
        record_dir: args.record_dir.clone(),
        record_tag: "run".into(),
        watchdog: None,
    };
    let live = LiveRun::start(plan)?;
    let controls = live.controls();
    while !live.is_finished() {
        if signalled.load(Ordering::Relaxed) {
            controls.stop.raise();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = live.finish()?;
    if let Some(r) = &out.record {
        eprintln!(
            "hw-bridge: recorded {} and {}",
            r.csv.display(),
            r.json.display()
        );
    }
    let mut stopped = out.summary.trips.first().map(|t| t.reason.clone());
    if stopped.is_none() && out.summary.samples < samples {
        stopped = Some(if signalled.load(Ordering::Relaxed) {
            "stopped by a signal".to_string()
        } else {
            "stopped".to_string()
        });
    }
    let reported = report(args, &exp, &out.summary, stopped);
    match out.record_error {
        // The summary is out (stdout); the status says the record is not whole.
        Some(e) if reported.is_ok() => Err(BridgeError::Other(format!("the record failed: {e}"))),
        _ => reported,
    }
}

/// Prints the summary, and turns an early stop into an error (exit status 1).
fn report(
    args: &RunArgs,
    exp: &Experiment,
    summary: &Summary,
    stopped: Option<String>,
) -> Result<(), BridgeError> {
    let stdout = std::io::stdout();
    let mut w = stdout.lock();
    let printed = if args.json {
        serde_json::to_writer(&mut w, summary)
            .map_err(std::io::Error::other)
            .and_then(|()| writeln!(w))
    } else {
        w.write_all(human(&args.file, exp, summary).as_bytes())
    };
    printed
        .and_then(|()| w.flush())
        .map_err(|source| BridgeError::Write {
            path: "stdout".into(),
            source,
        })?;
    match stopped {
        None => Ok(()),
        Some(e) => Err(BridgeError::Other(format!(
            "the run stopped at sample {} of {}: {e}{}",
            summary.samples,
            exp.samples(),
            if args.csv.is_some() || args.record_dir.is_some() {
                " (the CSV holds every sample recorded)"
            } else {
                ""
            }
        ))),
    }
}

/// Reads, parses and completes an experiment file: a `samples` reference
/// given as `file = "x.csv"` is read (relative to the experiment file's
/// folder) into `values_um`, so that [`Experiment::new`] can validate it.
/// Only regular files are read, the experiment file up to
/// [`MAX_EXPERIMENT_BYTES`](crate::input::MAX_EXPERIMENT_BYTES), the CSV up
/// to [`MAX_CSV_BYTES`](crate::input::MAX_CSV_BYTES).
pub fn load(path: &Path) -> Result<ExperimentFile, BridgeError> {
    let key = crate::input::echo(&path.display().to_string());
    let text = crate::input::read_text(path, &key, crate::input::MAX_EXPERIMENT_BYTES)?;
    load_text(&text, path.parent().unwrap_or(Path::new("")))
}

/// [`load`] of the text of an experiment file whose folder is `base` (where
/// a `reference.file` is looked up).
pub fn load_text(text: &str, base: &Path) -> Result<ExperimentFile, BridgeError> {
    let mut file = ExperimentFile::parse(text)?;
    if let ReferenceConfig::Samples {
        values_um,
        file: Some(csv),
    } = &mut file.reference
    {
        // Core's one reader, the lab's too: the same rules and words.
        piezolab_core::csv::load_reference_file(csv, values_um, file.run.sample_time_s, |name| {
            let path = base.join(name);
            let text =
                crate::input::read_text(&path, "reference.file", crate::input::MAX_CSV_BYTES)?;
            Ok((text, crate::input::echo(&path.display().to_string())))
        })?;
    }
    Ok(file)
}

/// `io::Write` seen as `fmt::Write` for core's row formatting, keeping the I/O error.
struct FmtIo<W: Write> {
    inner: W,
    err: Option<std::io::Error>,
}

impl<W: Write> std::fmt::Write for FmtIo<W> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        if self.err.is_some() {
            return Err(std::fmt::Error);
        }
        self.inner.write_all(s.as_bytes()).map_err(|e| {
            self.err = Some(e);
            std::fmt::Error
        })
    }
}

/// `--csv`: every row as the run streams it, formatted by core (the same
/// line as [`piezolab_core::Trace::write_csv`]), through a buffer. The
/// first write error is kept and reported at the end; the run goes on.
struct CsvSink {
    path: PathBuf,
    w: FmtIo<BufWriter<std::fs::File>>,
    ts: f64,
}

impl CsvSink {
    fn create(path: &Path, ts: f64) -> Result<Self, BridgeError> {
        let f = std::fs::File::create(path).map_err(|source| BridgeError::Write {
            path: path.display().to_string(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            w: FmtIo {
                inner: BufWriter::with_capacity(1 << 16, f),
                err: None,
            },
            ts,
        })
    }

    fn header(&mut self, signals: &[&str]) {
        use std::fmt::Write as _;
        let _ = writeln!(self.w, "{}", runner::csv_header(signals));
    }

    fn finish(mut self) -> Result<(), BridgeError> {
        let path = self.path.display().to_string();
        let fail = |source| BridgeError::Write {
            path: path.clone(),
            source,
        };
        if let Some(e) = self.w.err.take() {
            return Err(fail(e));
        }
        self.w.inner.flush().map_err(fail)?;
        self.w
            .inner
            .into_inner()
            .map_err(|e| fail(e.into_error()))?
            .sync_all()
            .map_err(fail)
    }
}

impl Sink for CsvSink {
    fn push(&mut self, row: &Row<'_>) {
        use std::fmt::Write as _;
        let _ = row
            .write_csv(&mut self.w, self.ts)
            .and_then(|()| self.w.write_char('\n'));
    }
}

/// The short human-readable summary printed without `--json`.
fn human(path: &Path, exp: &Experiment, s: &Summary) -> String {
    let m = &s.metrics;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{}: {} on {}, {} samples at Ts = {} ms ({} s)",
        path.display(),
        s.controller,
        s.stage,
        s.samples,
        exp.ts() * 1e3,
        s.samples as f64 * exp.ts()
    );
    let _ = writeln!(
        o,
        "  RMSTE  {:.4} µm   steady state (from {} s) {:.4} µm",
        m.rmste_um,
        exp.file().run.steady_state_from_s,
        m.rmste_ss_um
    );
    let _ = writeln!(
        o,
        "  MAXTE  {:.4} µm   steady state {:.4} µm",
        m.maxte_um, m.maxte_ss_um
    );
    let _ = writeln!(o, "  ITAE   {:.6} µm·s²", m.itae);
    if let Some(os) = m.overshoot_pct {
        let settle = m
            .settling_time_s
            .map_or("never (2 % band)".into(), |t| format!("{t} s (2 % band)"));
        let _ = writeln!(o, "  step   overshoot {os:.2} %, settling {settle}");
    }
    let _ = writeln!(o, "  u      {:.3} .. {:.3} V", m.u_min_v, m.u_max_v);
    for w in &s.warnings {
        let _ = writeln!(o, "  warning: {w}");
    }
    let _ = writeln!(o, "  digest {}", s.digest);
    o
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use piezolab_core::runner::MeasuredLoop;
    use piezolab_core::stage::{self, Stage, StageError, StageInfo};

    /// The simulated stage, whose link fails at sample `fail_at`.
    struct Failing {
        inner: Box<dyn Stage>,
        k: usize,
        fail_at: usize,
    }

    impl Stage for Failing {
        fn info(&self) -> StageInfo {
            self.inner.info()
        }
        fn read(&mut self) -> Result<f64, StageError> {
            if self.k == self.fail_at {
                return Err(StageError::Link("cable pulled".into()));
            }
            self.k += 1;
            self.inner.read()
        }
        fn write(&mut self, u: f64) -> Result<(), StageError> {
            self.inner.write(u)
        }
    }

    /// A run stopped early keeps every recorded sample in the CSV, says so
    /// in the summary's warnings, and ends as an error (exit status 1).
    #[test]
    fn stopped_run_keeps_its_samples() {
        let f = ExperimentFile::from_toml("[run]\nduration_s = 0.05\nsteady_state_from_s = 0.01\n")
            .unwrap();
        let exp = Experiment::new(f).unwrap();
        let inner = stage::build(&exp.file().stage, exp.ts()).unwrap();
        let stage = Box::new(Failing {
            inner,
            k: 0,
            fail_at: 37,
        });
        let dir = std::env::temp_dir().join(format!("hw-bridge-stop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("trace.csv");
        let l = MeasuredLoop::with_stage(&exp, stage).unwrap();
        let (out, csv) = run_to_end(l, Some(CsvSink::create(&path, exp.ts()).unwrap()));
        csv.unwrap().finish().unwrap();
        assert_eq!(out.summary.samples, 37);
        assert!(
            out.summary
                .warnings
                .iter()
                .any(|w| w.contains("stopped at sample 37"))
        );
        let args = RunArgs {
            file: "x.toml".into(),
            json: true,
            csv: Some(path.clone()),
            paced: false,
            rate_hz: None,
            backend: Backend::Sim,
            record_dir: None,
        };
        let why = out.trip.as_ref().map(|t| t.1.to_string());
        let e = report(&args, &exp, &out.summary, why).unwrap_err();
        assert_eq!(e.exit_code(), 1);
        assert!(e.one_line().contains("stopped at sample 37 of 100"), "{e}");
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 1 + 37);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
