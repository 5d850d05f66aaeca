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

use super::stats::LateStats;
use super::{Flow, RtConfig, Tick, Timing};
use crate::BridgeError;
use crate::record::{RecordEnd, Recorder, csv_columns};
use piezolab_core::runner::JitterUs;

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
    /// Spin without the CPU's pause hint (see [`super::RtConfig::spin_pause`]).
    #[arg(long)]
    pub spin_no_pause: bool,
    /// Run `cyclictest` (Debian's rt-tests) at the same rate for the same
    /// time, interleaved with the loop, `--rounds` times each, and print
    /// both side by side.
    #[arg(long)]
    pub against_cyclictest: bool,
    /// Rounds of the comparison (each: the loop, then cyclictest, the order
    /// swapped every other round).
    #[arg(long, default_value_t = 3)]
    pub rounds: u32,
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
    cfg.spin_pause = true;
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
    /// When the last sample's body ended.
    last_end: Option<Instant>,
    /// The lateness of the samples that woke up for their deadline: the
    /// ones whose deadline had not passed when the sample before ended.
    wake: LateStats,
    /// The other samples: due before the sample before them ended, run at
    /// once, back to back (the catch-up after a stall or an overrun).
    catch_up: u64,
    /// The first [`STALLS`] wake-ups later than [`STALL_NS`]: (k, ns late).
    stalls: [(u64, u64); STALLS],
    stall_count: usize,
}

/// How many stalls rt-bench lists.
const STALLS: usize = 32;
/// A wake-up this late (ns) is listed as a stall.
const STALL_NS: u64 = 1_000_000;

impl super::Body for StageBody {
    fn tick(&mut self, t: &Tick) -> Flow {
        let start = Instant::now();
        // cyclictest counts one latency per wake-up and skips the periods a
        // stall made it miss; the loop runs every sample, so a stall of
        // n periods adds n late samples to its jitter. The wake-up latency
        // counts as cyclictest does: only samples the thread waited for.
        match self.last_end {
            Some(end) if end >= t.deadline => self.catch_up += 1,
            _ => {
                self.wake.record(t.late_ns);
                if t.late_ns >= STALL_NS {
                    if let Some(slot) = self.stalls.get_mut(self.stall_count) {
                        *slot = (t.k, t.late_ns);
                    }
                    self.stall_count += 1;
                }
            }
        }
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
        let end = Instant::now();
        self.busy += end - start;
        self.last_end = Some(end);
        self.samples = t.k + 1;
        Flow::Continue
    }
}

/// One run of the loop in rt-bench.
struct LoopRun {
    timing: Timing,
    wake: JitterUs,
    catch_up: u64,
    /// Wake-ups 1 ms late or more: how many, and the first ones as
    /// (s since the start, ms late).
    stalls: (usize, Vec<(f64, f64)>),
    setup: super::RtSetup,
    spin: Duration,
    body_us: f64,
}

/// Runs the benchmark's loop once.
fn run_loop(args: &RtBenchArgs, period: Duration, n: u64) -> Result<LoopRun, BridgeError> {
    let ts = period.as_secs_f64();
    let stage = stage::build(&StageConfig::default(), ts)?;
    let info = stage.info().limits;
    let body = StageBody {
        stage,
        u_lo: info.u_min_v,
        u_hi: info.u_max_v,
        ts,
        samples: 0,
        busy: Duration::ZERO,
        failed: None,
        last_end: None,
        wake: LateStats::new().map_err(BridgeError::Other)?,
        catch_up: 0,
        stalls: [(0, 0); STALLS],
        stall_count: 0,
    };
    let mut cfg = rt_config(period, args.no_rt, args.spin_us);
    cfg.spin_pause = !args.spin_no_pause;
    let spin = cfg.spin.min(period / 2);
    let last = n - 1;
    let h = super::spawn(cfg, Stopper { body, last }).map_err(rt_err)?;
    let setup = h.setup().clone();
    let (timing, Stopper { body, .. }) = h.join().map_err(rt_err)?;
    if let Some(e) = body.failed {
        return Err(BridgeError::Other(format!("the stage failed: {e}")));
    }
    Ok(LoopRun {
        timing,
        wake: body.wake.jitter(),
        catch_up: body.catch_up,
        stalls: (
            body.stall_count,
            body.stalls[..body.stall_count.min(STALLS)]
                .iter()
                .map(|&(k, ns)| (k as f64 * ts, ns as f64 * 1e-6))
                .collect(),
        ),
        setup,
        spin,
        body_us: body.busy.as_secs_f64() * 1e6 / body.samples.max(1) as f64,
    })
}

/// Runs `hw-bridge rt-bench`.
pub fn rt_bench(args: RtBenchArgs) -> Result<(), BridgeError> {
    let (period, n) = schedule(args.rate_hz, args.seconds)?;
    if args.against_cyclictest {
        return against_cyclictest(&args, period, n);
    }
    let r = run_loop(&args, period, n)?;
    let out = if args.json {
        json!({
            "rate_hz_requested": args.rate_hz,
            "seconds": args.seconds,
            "fifo": r.setup.fifo,
            "memory_locked": r.setup.memory_locked,
            "spin_us": r.spin.as_secs_f64() * 1e6,
            "spin_pause": !args.spin_no_pause,
            "body_us_mean": r.body_us,
            "warnings": r.setup.warnings,
            "timing": r.timing,
            "wake_us": r.wake,
            "catch_up_samples": r.catch_up,
            "stalls_over_1ms": r.stalls.0,
            "first_stalls_s_ms": r.stalls.1,
        })
        .to_string()
    } else {
        let j = r.timing.jitter_us;
        format!(
            "rt-bench: {} Hz for {} s (SCHED_FIFO {}, mlockall {}, spin {} µs{}): \
             rate {:.1} Hz, jitter p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs, \
             overruns {}/{}, body {:.2} µs; wake-up latency (catch-up samples excluded, \
             as cyclictest counts) p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs, \
             catch-up samples {}",
            args.rate_hz,
            args.seconds,
            granted(args.no_rt, r.setup.fifo),
            granted(args.no_rt, r.setup.memory_locked),
            r.spin.as_secs_f64() * 1e6,
            if args.spin_no_pause {
                ", no pause hint"
            } else {
                ""
            },
            r.timing.rate_hz,
            j.p50,
            j.p99,
            j.p999,
            j.max,
            r.timing.overruns,
            r.timing.samples,
            r.body_us,
            r.wake.p50,
            r.wake.p99,
            r.wake.p999,
            r.wake.max,
            r.catch_up,
        )
    };
    println!("{out}");
    Ok(())
}

/// Percentiles of a cyclictest histogram, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct CyclicStats {
    jitter: JitterUs,
    /// Wake-ups measured (cyclictest skips the periods it missed).
    cycles: u64,
    /// Wake-ups beyond the histogram's range (their percentile is reported
    /// as the range's end: a lower bound).
    overflows: u64,
}

/// Parses cyclictest's `--histfile` (one thread): `LAT COUNT` lines, µs,
/// then `# Total`, `# Max Latencies` and `# Histogram Overflows`.
fn parse_cyclictest_hist(text: &str) -> Result<CyclicStats, String> {
    let mut counts: Vec<(u64, u64)> = Vec::new();
    let mut max = None;
    let mut overflows = 0;
    let field =
        |l: &str| -> Option<u64> { l.split(':').nth(1)?.split_whitespace().next()?.parse().ok() };
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim();
            if rest.starts_with("Max Latencies") {
                max = field(rest);
            } else if rest.starts_with("Histogram Overflows") {
                overflows = field(rest).unwrap_or(0);
            }
            continue;
        }
        let mut it = line.split_whitespace();
        if let (Some(a), Some(b)) = (it.next(), it.next())
            && let (Ok(lat), Ok(n)) = (a.parse::<u64>(), b.parse::<u64>())
        {
            counts.push((lat, n));
        }
    }
    let in_range: u64 = counts.iter().map(|c| c.1).sum();
    let total = in_range + overflows;
    if total == 0 {
        return Err("cyclictest's histogram is empty".into());
    }
    let top = counts.last().map_or(0, |c| c.0 + 1);
    let at = |q: f64| -> f64 {
        let want = (q * total as f64).ceil() as u64;
        let mut seen = 0;
        for (lat, n) in &counts {
            seen += n;
            if seen >= want {
                return *lat as f64;
            }
        }
        top as f64
    };
    Ok(CyclicStats {
        jitter: JitterUs {
            p50: at(0.5),
            p99: at(0.99),
            p999: at(0.999),
            max: max.map_or(top as f64, |m| m as f64),
        },
        cycles: total,
        overflows,
    })
}

/// Runs cyclictest once at `period` for `seconds`.
fn run_cyclictest(
    period: Duration,
    seconds: f64,
    hist: &std::path::Path,
) -> Result<CyclicStats, BridgeError> {
    let interval_us = (period.as_secs_f64() * 1e6).round().max(1.0) as u64;
    let out = std::process::Command::new("cyclictest")
        .args(["-m", "-p", "80", "-q", "-h", "10000"])
        .arg(format!("-i{interval_us}"))
        .arg(format!("-D{}", seconds.ceil() as u64))
        .arg(format!("--histfile={}", hist.display()))
        .output()
        .map_err(|e| {
            BridgeError::Other(format!(
                "cyclictest: {e} (it is Debian's rt-tests: apt-get install rt-tests)"
            ))
        })?;
    if !out.status.success() {
        return Err(BridgeError::Other(format!(
            "cyclictest failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let text = std::fs::read_to_string(hist).map_err(|e| BridgeError::Io {
        path: hist.display().to_string(),
        source: e,
    })?;
    parse_cyclictest_hist(&text).map_err(BridgeError::Other)
}

/// `rt-bench --against-cyclictest`: the loop and cyclictest, interleaved,
/// at the same rate for the same time; a table of both.
fn against_cyclictest(args: &RtBenchArgs, period: Duration, n: u64) -> Result<(), BridgeError> {
    let hist =
        std::env::temp_dir().join(format!("hw-bridge-cyclictest-{}.txt", std::process::id()));
    let mut rows: Vec<serde_json::Value> = Vec::new();
    let mut lines = vec![format!(
        "{:>5}  {:<12} {:>9} {:>9} {:>9} {:>9}  {}",
        "round", "who", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "counted"
    )];
    let fmt = |round: u32, who: &str, j: &JitterUs, counted: String| {
        format!(
            "{round:>5}  {who:<12} {:>9.1} {:>9.1} {:>9.1} {:>9.1}  {counted}",
            j.p50, j.p99, j.p999, j.max
        )
    };
    for round in 1..=args.rounds.max(1) {
        let loop_first = round % 2 == 1;
        let mut lr = None;
        let mut ct = None;
        for step in 0..2 {
            if (step == 0) == loop_first {
                lr = Some(run_loop(args, period, n)?);
            } else {
                ct = Some(run_cyclictest(period, args.seconds, &hist)?);
            }
        }
        let (Some(lr), Some(ct)) = (lr, ct) else {
            continue;
        };
        lines.push(fmt(
            round,
            "loop/sample",
            &lr.timing.jitter_us,
            format!(
                "{} samples, {} overruns",
                lr.timing.samples, lr.timing.overruns
            ),
        ));
        lines.push(fmt(
            round,
            "loop/wake-up",
            &lr.wake,
            format!(
                "{} wake-ups ({} catch-up samples)",
                lr.timing.samples - lr.catch_up,
                lr.catch_up
            ),
        ));
        lines.push(fmt(
            round,
            "cyclictest",
            &ct.jitter,
            format!(
                "{} wake-ups ({} periods skipped{})",
                ct.cycles,
                n.saturating_sub(ct.cycles),
                if ct.overflows > 0 {
                    format!(", {} beyond 10 ms", ct.overflows)
                } else {
                    String::new()
                }
            ),
        ));
        rows.push(json!({
            "round": round,
            "loop_first": loop_first,
            "loop": {"timing": lr.timing, "wake_us": lr.wake, "catch_up_samples": lr.catch_up,
                     "stalls_over_1ms": lr.stalls.0, "first_stalls_s_ms": lr.stalls.1,
                     "fifo": lr.setup.fifo, "memory_locked": lr.setup.memory_locked,
                     "spin_us": lr.spin.as_secs_f64() * 1e6, "spin_pause": !args.spin_no_pause},
            "cyclictest": {"jitter_us": ct.jitter, "cycles": ct.cycles, "overflows": ct.overflows},
        }));
    }
    let _ = std::fs::remove_file(&hist);
    if args.json {
        println!(
            "{}",
            json!({"rate_hz": args.rate_hz, "seconds": args.seconds, "rounds": rows,
                   "cyclictest": format!("cyclictest -m -p 80 -q -h 10000 -i{} -D{}",
                       (period.as_secs_f64() * 1e6).round() as u64, args.seconds.ceil() as u64)})
        );
    } else {
        println!(
            "rt-bench against cyclictest: {} Hz, {} s each, {} rounds interleaved \
             (cyclictest -m -p 80 -i{} -D{}); loop/sample counts every sample's lateness \
             (a stall of n periods is n late samples), loop/wake-up and cyclictest one \
             latency per wake-up",
            args.rate_hz,
            args.seconds,
            args.rounds.max(1),
            (period.as_secs_f64() * 1e6).round() as u64,
            args.seconds.ceil() as u64
        );
        for l in lines {
            println!("{l}");
        }
    }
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// cyclictest's histogram file gives its percentiles, its max and its
    /// count, overflows included in the count (as a lower bound at the
    /// range's end).
    #[test]
    fn cyclictest_histogram_parsed() {
        let mut text = String::from("# Histogram\n");
        // 985 wake-ups at 5 µs, 14 at 40 µs, then 1 overflow.
        for lat in 0..100u64 {
            let n = match lat {
                5 => 985,
                40 => 14,
                _ => 0,
            };
            text.push_str(&format!("{lat:06} {n:06}\n"));
        }
        text.push_str(
            "# Total: 000000999\n# Min Latencies: 00005\n# Avg Latencies: 00006\n\
             # Max Latencies: 01147\n# Histogram Overflows: 00001\n\
             # Histogram Overflow at cycle number:\n# Thread 0: 00017\n",
        );
        let s = parse_cyclictest_hist(&text).unwrap();
        assert_eq!(s.cycles, 1000);
        assert_eq!(s.overflows, 1);
        assert_eq!(s.jitter.p50, 5.0);
        assert_eq!(s.jitter.p99, 40.0);
        assert_eq!(s.jitter.p999, 40.0);
        assert_eq!(s.jitter.max, 1147.0);
        assert!(parse_cyclictest_hist("# Histogram\n").is_err());
    }

    /// A sample due before the one before it ended is a catch-up, not a
    /// wake-up: only wake-ups enter the wake-up latency.
    #[test]
    fn catch_up_samples_are_not_wake_ups() {
        let ts = 1e-4;
        let stage = stage::build(&StageConfig::default(), ts).unwrap();
        let info = stage.info().limits;
        let mut b = StageBody {
            stage,
            u_lo: info.u_min_v,
            u_hi: info.u_max_v,
            ts,
            samples: 0,
            busy: Duration::ZERO,
            failed: None,
            last_end: None,
            wake: LateStats::new().unwrap(),
            catch_up: 0,
            stalls: [(0, 0); STALLS],
            stall_count: 0,
        };
        let t0 = Instant::now();
        let tick = |k: u64, late_us: u64| Tick {
            k,
            deadline: t0 + Duration::from_micros(100 * k),
            late_ns: late_us * 1000,
        };
        use super::super::Body as _;
        b.tick(&tick(0, 3));
        // Sample 1's deadline (t0 + 100 µs) is long past: after a stall,
        // sample 1 woke 900 µs late, 2..=9 were due before it ended.
        std::thread::sleep(Duration::from_millis(1));
        b.last_end = Some(t0);
        b.tick(&tick(1, 900));
        for k in 2..10 {
            b.tick(&tick(k, 900 - 100 * (k - 1)));
        }
        assert_eq!(b.catch_up, 8);
        assert_eq!(b.wake.jitter().max, 900.0);
    }
}
