//! Hidden developer commands for the real-time thread and the recorder.
//!
//! * `hw-bridge rt-bench --rate-hz R --seconds S [--json] [--no-rt] [--spin-us N]`:
//!   the jitter benchmark. Each sample steps core's simulated stage
//!   (`stage::build(&StageConfig::default(), ts)`, ps1h80 with hysteresis
//!   and creep) under a proportional law through the `Stage` trait (read,
//!   compute, clamp, write): about the work of one real sample.
//! * `hw-bridge record-demo --record-dir D [--rate-hz R] [--seconds S]`:
//!   paces synthetic rows through the real recorder on the real-time
//!   thread; prints the CSV's path as its first stdout line. The `kill -9`
//!   test kills it mid-run and checks the file.

use std::io::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use piezolab_core::ConfigError;
use piezolab_core::stage::{self, Stage, StageConfig};
use serde_json::json;

use super::{Flow, RtConfig, Tick, Timing};
use crate::BridgeError;
use crate::record::{RecordEnd, Recorder, csv_columns};

/// Options of `hw-bridge rt-bench`.
#[derive(clap::Args, Debug)]
pub struct RtBenchArgs {
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 20_000.0)]
    pub rate_hz: f64,
    /// How long to run, s.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Print one JSON object instead of a line of text.
    #[arg(long)]
    pub json: bool,
    /// Do not ask for SCHED_FIFO and locked memory.
    #[arg(long)]
    pub no_rt: bool,
    /// Spin this long before each deadline, µs (default: the loop's default).
    #[arg(long)]
    pub spin_us: Option<f64>,
}

/// Checks a rate and a duration; returns (period, samples).
fn schedule(rate_hz: f64, seconds: f64) -> Result<(Duration, u64), BridgeError> {
    if !(rate_hz.is_finite() && (1.0..=1_000_000.0).contains(&rate_hz)) {
        return Err(
            ConfigError::invalid("--rate-hz", format!("{rate_hz}: out of range [1, 1e6]")).into(),
        );
    }
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 86_400.0) {
        return Err(ConfigError::invalid(
            "--seconds",
            format!("{seconds}: out of range (0, 86400]"),
        )
        .into());
    }
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    Ok((period, (seconds * rate_hz).round().max(1.0) as u64))
}

fn rt_config(period: Duration, no_rt: bool, spin_us: Option<f64>) -> RtConfig {
    let mut cfg = RtConfig::paced(period);
    if no_rt {
        cfg.realtime_priority = false;
        cfg.lock_memory = false;
    }
    if let Some(us) = spin_us {
        cfg.spin = Duration::from_secs_f64(us.max(0.0) / 1e6);
    }
    cfg
}

/// The benchmark's body: a simulated stage under a P law.
struct StageBody {
    stage: Box<dyn Stage>,
    u_lo: f64,
    u_hi: f64,
    ts: f64,
    samples: u64,
    busy: Duration,
    failed: Option<String>,
}

impl super::Body for StageBody {
    fn tick(&mut self, t: &Tick) -> Flow {
        let start = Instant::now();
        let y = match self.stage.read() {
            Ok(y) => y,
            Err(e) => {
                self.failed = Some(e.to_string());
                return Flow::Stop;
            }
        };
        // A 10 Hz, 10 µm sine about mid-travel; u = Kp·e plus the static
        // feed-forward at 0.4646 µm/V (the ps1h80's gain).
        let tk = t.k as f64 * self.ts;
        let y_d = 15.0 + 10.0 * (std::f64::consts::TAU * 10.0 * tk).sin();
        let u = (y_d / 0.4646 + 0.5 * (y_d - y)).clamp(self.u_lo, self.u_hi);
        if let Err(e) = self.stage.write(u) {
            self.failed = Some(e.to_string());
            return Flow::Stop;
        }
        self.busy += start.elapsed();
        self.samples = t.k + 1;
        Flow::Continue
    }
}

/// Runs `hw-bridge rt-bench`.
pub fn rt_bench(args: RtBenchArgs) -> Result<(), BridgeError> {
    let (period, n) = schedule(args.rate_hz, args.seconds)?;
    let ts = period.as_secs_f64();
    let stage = stage::build(&StageConfig::default(), ts)?;
    let info = stage.info();
    let body = StageBody {
        stage,
        u_lo: info.u_min_v,
        u_hi: info.u_max_v,
        ts,
        samples: 0,
        busy: Duration::ZERO,
        failed: None,
    };
    let cfg = rt_config(period, args.no_rt, args.spin_us);
    let spin = cfg.spin;
    let last = n - 1;
    let h = super::spawn(cfg, Stopper { body, last }).map_err(rt_err)?;
    let setup = h.setup().clone();
    let (timing, Stopper { body, .. }) = h.join().map_err(rt_err)?;
    if let Some(e) = body.failed {
        return Err(BridgeError::Other(format!("the stage failed: {e}")));
    }
    let body_us = body.busy.as_secs_f64() * 1e6 / body.samples.max(1) as f64;
    let out = if args.json {
        json!({
            "rate_hz_requested": args.rate_hz,
            "seconds": args.seconds,
            "fifo": setup.fifo,
            "memory_locked": setup.memory_locked,
            "spin_us": spin.as_secs_f64() * 1e6,
            "body_us_mean": body_us,
            "warnings": setup.warnings,
            "timing": timing,
        })
        .to_string()
    } else {
        let j = timing.jitter_us;
        format!(
            "rt-bench: {} Hz for {} s (SCHED_FIFO {}, mlockall {}, spin {} µs): \
             rate {:.1} Hz, jitter p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs, \
             overruns {}/{}, body {:.2} µs",
            args.rate_hz,
            args.seconds,
            granted(args.no_rt, setup.fifo),
            granted(args.no_rt, setup.memory_locked),
            spin.as_secs_f64() * 1e6,
            timing.rate_hz,
            j.p50,
            j.p99,
            j.p999,
            j.max,
            timing.overruns,
            timing.samples,
            body_us
        )
    };
    println!("{out}");
    Ok(())
}

fn granted(not_asked: bool, b: bool) -> &'static str {
    match (not_asked, b) {
        (true, _) => "not asked",
        (false, true) => "granted",
        (false, false) => "refused",
    }
}

fn rt_err(e: super::RtError) -> BridgeError {
    BridgeError::Other(e.to_string())
}

/// Runs a body until sample `last`.
struct Stopper<B> {
    body: B,
    last: u64,
}

impl<B: super::Body> super::Body for Stopper<B> {
    fn tick(&mut self, t: &Tick) -> Flow {
        match self.body.tick(t) {
            Flow::Stop => Flow::Stop,
            Flow::Continue if t.k >= self.last => Flow::Stop,
            Flow::Continue => Flow::Continue,
        }
    }
}

/// Options of `hw-bridge record-demo`.
#[derive(clap::Args, Debug)]
pub struct RecordDemoArgs {
    /// Where the record goes.
    #[arg(long, value_name = "DIR")]
    pub record_dir: PathBuf,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 20_000.0)]
    pub rate_hz: f64,
    /// How long to run, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Do not ask for SCHED_FIFO and locked memory.
    #[arg(long)]
    pub no_rt: bool,
}

/// Runs `hw-bridge record-demo`: prints the CSV's path, records, prints
/// the report as JSON.
pub fn record_demo(args: RecordDemoArgs) -> Result<(), BridgeError> {
    let (period, n) = schedule(args.rate_hz, args.seconds)?;
    let ts = period.as_secs_f64();
    let header = csv_columns(&["phase"]);
    let meta = json!({"experiment": "record-demo", "rate_hz": args.rate_hz});
    let (rec, mut sink) =
        Recorder::start(&args.record_dir, "demo", &header, ts, meta).map_err(rec_err)?;
    let stdout = std::io::stdout();
    writeln!(stdout.lock(), "{}", rec.files().csv.display())
        .and_then(|()| stdout.lock().flush())
        .map_err(|source| BridgeError::Write {
            path: "stdout".into(),
            source,
        })?;
    let last = n - 1;
    let body = move |t: &Tick| {
        let tk = t.k as f64 * ts;
        let phase = std::f64::consts::TAU * 10.0 * tk;
        let y_d = 10.0 * phase.sin();
        let y = 0.9 * y_d;
        sink.push(t.k, y_d, y, y_d / 0.4646, y_d - y, &[phase]);
        if t.k >= last {
            Flow::Stop
        } else {
            Flow::Continue
        }
    };
    let h = super::spawn(rt_config(period, args.no_rt, None), body).map_err(rt_err)?;
    let (timing, _body): (Timing, _) = h.join().map_err(rt_err)?;
    let report = rec
        .finish(RecordEnd {
            summary: json!({"samples": timing.samples}),
            timing: Some(timing),
            trips: json!([]),
        })
        .map_err(rec_err)?;
    println!(
        "{}",
        json!({
            "name": report.files.name,
            "rows_written": report.rows_written,
            "rows_dropped": report.rows_dropped,
            "timing": timing,
        })
    );
    Ok(())
}

fn rec_err(e: crate::record::RecordError) -> BridgeError {
    BridgeError::Other(e.to_string())
}
