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
    /// The first [`STALLS`] wake-ups later than [`STALL_NS`]: (period,
    /// ns late, periods skipped).
    stalls: [(u64, u64, u64); STALLS],
    stall_count: usize,
    /// Periods skipped so far (the period index is k + this).
    skipped: u64,
    /// Every sample's wake-up latency (the loop's own histogram is not
    /// handed out), to pool the rounds.
    late: LateStats,
}

/// How many stalls rt-bench lists.
const STALLS: usize = 32;
/// A wake-up this late (ns) is listed as a stall.
const STALL_NS: u64 = 1_000_000;

impl StageBody {
    fn new(stage: Box<dyn Stage>, ts: f64) -> Result<Self, BridgeError> {
        let info = stage.info().limits;
        Ok(Self {
            stage,
            u_lo: info.u_min_v,
            u_hi: info.u_max_v,
            ts,
            samples: 0,
            busy: Duration::ZERO,
            failed: None,
            stalls: [(0, 0, 0); STALLS],
            stall_count: 0,
            skipped: 0,
            late: LateStats::new().map_err(BridgeError::Other)?,
        })
    }
}

impl super::Body for StageBody {
    fn tick(&mut self, t: &Tick) -> Flow {
        let start = Instant::now();
        self.skipped += t.missed;
        self.late.record(t.late_ns);
        if t.late_ns >= STALL_NS {
            if let Some(slot) = self.stalls.get_mut(self.stall_count) {
                *slot = (t.k + self.skipped, t.late_ns, t.missed);
            }
            self.stall_count += 1;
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
        self.busy += start.elapsed();
        self.samples = t.k + 1;
        Flow::Continue
    }
}

/// What the machine did while one run went: the load average at its start
/// and the CPU time the hypervisor stole during it (`/proc/stat`'s `steal`
/// column, per CPU; its resolution is the kernel's tick, 10 ms at 100 Hz).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
struct Machine {
    load_1min: f64,
    steal_ms: Vec<f64>,
}

/// `/proc/stat`'s steal column of each `cpuN` line, in clock ticks.
fn steal_ticks(stat: &str) -> Vec<u64> {
    stat.lines()
        .filter(|l| l.starts_with("cpu") && l.as_bytes().get(3).is_some_and(u8::is_ascii_digit))
        .map(|l| {
            l.split_whitespace()
                .nth(8)
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        })
        .collect()
}

/// Runs `f`, sampling the machine around it.
fn on_machine<T>(f: impl FnOnce() -> T) -> (T, Machine) {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let load_1min = read("/proc/loadavg")
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    let before = steal_ticks(&read("/proc/stat"));
    let out = f();
    let after = steal_ticks(&read("/proc/stat"));
    // USER_HZ is 100 on Linux (what /proc/stat counts in).
    let steal_ms = after
        .iter()
        .zip(before.iter().chain(std::iter::repeat(&0)))
        .map(|(a, b)| a.saturating_sub(*b) as f64 * 10.0)
        .collect();
    (
        out,
        Machine {
            load_1min,
            steal_ms,
        },
    )
}

fn steal_text(m: &Machine) -> String {
    let v: Vec<String> = m.steal_ms.iter().map(|x| format!("{x:.0}")).collect();
    format!("load {:.1}, steal {} ms", m.load_1min, v.join("+"))
}

/// One run of the loop in rt-bench.
struct LoopRun {
    timing: Timing,
    usage: super::LoopUsage,
    /// Wake-ups 1 ms late or more: how many, and the first ones as
    /// (s since the start, ms late, periods skipped).
    stalls: (usize, Vec<(f64, f64, u64)>),
    setup: super::RtSetup,
    spin: Duration,
    body_us: f64,
    machine: Machine,
    late: LateStats,
}

/// Runs the benchmark's loop once.
fn run_loop(args: &RtBenchArgs, period: Duration, n: u64) -> Result<LoopRun, BridgeError> {
    let ts = period.as_secs_f64();
    let body = StageBody::new(stage::build(&StageConfig::default(), ts)?, ts)?;
    let mut cfg = rt_config(period, args.no_rt, args.spin_us);
    cfg.spin_pause = !args.spin_no_pause;
    let spin = cfg.spin.min(period / 2);
    let last = n - 1;
    let (joined, machine) = on_machine(|| {
        let h = super::spawn(cfg, Stopper { body, last })?;
        let setup = h.setup().clone();
        h.join_usage().map(|j| (setup, j))
    });
    let (setup, (timing, usage, Stopper { body, .. })) = joined.map_err(rt_err)?;
    if let Some(e) = body.failed {
        return Err(BridgeError::Other(format!("the stage failed: {e}")));
    }
    Ok(LoopRun {
        timing,
        usage,
        stalls: (
            body.stall_count,
            body.stalls[..body.stall_count.min(STALLS)]
                .iter()
                .map(|&(p, ns, missed)| (p as f64 * ts, ns as f64 * 1e-6, missed))
                .collect(),
        ),
        setup,
        spin,
        body_us: body.busy.as_secs_f64() * 1e6 / body.samples.max(1) as f64,
        machine,
        late: body.late,
    })
}

/// What the kernel counted for the loop's thread, one line.
fn usage_text(u: &super::LoopUsage) -> String {
    format!(
        "{} prio {}, timer slack {} ns, CPU {:.0} %, {} periods skipped in {} stalls, \
         {} minor + {} major page faults, {} involuntary switches, {:.0} µs runnable but \
         not running, {} migrations",
        u.policy,
        u.fifo_priority,
        u.timer_slack_ns.map_or("?".into(), |v| v.to_string()),
        100.0 * u.cpu_us / u.wall_us.max(1.0),
        u.missed_periods,
        u.stalls,
        u.minor_faults,
        u.major_faults,
        u.involuntary_switches,
        u.run_delay_us,
        u.migrations
    )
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
            "usage": r.usage,
            "machine": r.machine,
            "stalls_over_1ms": r.stalls.0,
            "first_stalls_s_ms_skipped": r.stalls.1,
        })
        .to_string()
    } else {
        let j = r.timing.jitter_us;
        format!(
            "rt-bench: {} Hz for {} s (SCHED_FIFO {}, mlockall {}, spin {} µs{}): \
             rate {:.1} Hz, wake-up latency p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, \
             max {:.1} µs, overruns {}/{}, body {:.2} µs; {}; {}",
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
            usage_text(&r.usage),
            steal_text(&r.machine),
        )
    };
    println!("{out}");
    Ok(())
}

/// Percentiles of a cyclictest histogram, µs.
#[derive(Clone, Debug, Default, PartialEq)]
struct CyclicStats {
    jitter: JitterUs,
    /// Wake-ups measured (cyclictest skips the periods it missed).
    cycles: u64,
    /// Wake-ups beyond the histogram's range (their percentile is reported
    /// as the range's end: a lower bound).
    overflows: u64,
    /// The histogram: (latency µs, wake-ups), by latency.
    counts: Vec<(u64, u64)>,
    /// The largest latency, µs, if cyclictest gave it.
    max_us: Option<u64>,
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
    CyclicStats::from_counts(counts, overflows, max)
}

impl CyclicStats {
    fn from_counts(
        mut counts: Vec<(u64, u64)>,
        overflows: u64,
        max_us: Option<u64>,
    ) -> Result<Self, String> {
        counts.sort_unstable();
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
        Ok(Self {
            jitter: JitterUs {
                p50: at(0.5),
                p99: at(0.99),
                p999: at(0.999),
                max: max_us.map_or(top as f64, |m| m as f64),
            },
            cycles: total,
            overflows,
            counts,
            max_us,
        })
    }

    /// The histograms of several runs as one.
    fn pooled(runs: &[CyclicStats]) -> Result<Self, String> {
        let mut merged = std::collections::BTreeMap::<u64, u64>::new();
        for r in runs {
            for &(lat, n) in &r.counts {
                *merged.entry(lat).or_default() += n;
            }
        }
        Self::from_counts(
            merged.into_iter().collect(),
            runs.iter().map(|r| r.overflows).sum(),
            runs.iter().filter_map(|r| r.max_us).max(),
        )
    }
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
    let mut pool_loop = LateStats::new().map_err(BridgeError::Other)?;
    let mut pool_ct: Vec<CyclicStats> = Vec::new();
    let (mut loop_missed, mut loop_steal, mut ct_steal) = (0u64, 0.0f64, 0.0f64);
    for round in 1..=args.rounds.max(1) {
        let loop_first = round % 2 == 1;
        let mut lr = None;
        let mut ct = None;
        for step in 0..2 {
            if (step == 0) == loop_first {
                lr = Some(run_loop(args, period, n)?);
            } else {
                let (c, m) = on_machine(|| run_cyclictest(period, args.seconds, &hist));
                ct = Some((c?, m));
            }
        }
        let (Some(lr), Some((ct, cm))) = (lr, ct) else {
            continue;
        };
        lines.push(fmt(
            round,
            "loop",
            &lr.timing.jitter_us,
            format!(
                "{} samples, {} periods skipped, {} overruns; {}",
                lr.timing.samples,
                lr.usage.missed_periods,
                lr.timing.overruns,
                steal_text(&lr.machine)
            ),
        ));
        lines.push(fmt(
            round,
            "cyclictest",
            &ct.jitter,
            format!(
                "{} wake-ups, {} periods skipped{}; {}",
                ct.cycles,
                n.saturating_sub(ct.cycles),
                if ct.overflows > 0 {
                    format!(", {} beyond 10 ms", ct.overflows)
                } else {
                    String::new()
                },
                steal_text(&cm)
            ),
        ));
        pool_loop.add(&lr.late).map_err(BridgeError::Other)?;
        loop_missed += lr.usage.missed_periods;
        loop_steal += lr.machine.steal_ms.iter().sum::<f64>();
        ct_steal += cm.steal_ms.iter().sum::<f64>();
        lines.push(format!(
            "{:>5}  loop thread: mlockall {}, {}",
            "",
            granted(args.no_rt, lr.setup.memory_locked),
            usage_text(&lr.usage)
        ));
        rows.push(json!({
            "round": round,
            "loop_first": loop_first,
            "loop": {"timing": lr.timing, "usage": lr.usage, "machine": lr.machine,
                     "stalls_over_1ms": lr.stalls.0, "first_stalls_s_ms_skipped": lr.stalls.1,
                     "fifo": lr.setup.fifo, "memory_locked": lr.setup.memory_locked,
                     "spin_us": lr.spin.as_secs_f64() * 1e6, "spin_pause": !args.spin_no_pause},
            "cyclictest": {"jitter_us": ct.jitter, "cycles": ct.cycles, "overflows": ct.overflows,
                           "machine": cm},
        }));
        pool_ct.push(ct);
    }
    // The rounds pooled: the two histograms over the same minutes.
    let pooled_loop = pool_loop.jitter();
    let pooled_ct = CyclicStats::pooled(&pool_ct).map_err(BridgeError::Other)?;
    let rounds = pool_ct.len() as u64;
    lines.push(fmt(
        0,
        "loop, all",
        &pooled_loop,
        format!(
            "{} samples, {loop_missed} periods skipped; steal {loop_steal:.0} ms",
            rounds * n
        ),
    ));
    lines.push(fmt(
        0,
        "cyclic, all",
        &pooled_ct.jitter,
        format!(
            "{} wake-ups, {} periods skipped; steal {ct_steal:.0} ms",
            pooled_ct.cycles,
            (rounds * n).saturating_sub(pooled_ct.cycles)
        ),
    ));
    let _ = std::fs::remove_file(&hist);
    if args.json {
        println!(
            "{}",
            json!({"rate_hz": args.rate_hz, "seconds": args.seconds, "rounds": rows,
                   "pooled": {"loop": {"jitter_us": pooled_loop, "missed_periods": loop_missed,
                                       "steal_ms": loop_steal},
                              "cyclictest": {"jitter_us": pooled_ct.jitter,
                                             "cycles": pooled_ct.cycles,
                                             "overflows": pooled_ct.overflows,
                                             "steal_ms": ct_steal}},
                   "cyclictest": format!("cyclictest -m -p 80 -q -h 10000 -i{} -D{}",
                       (period.as_secs_f64() * 1e6).round() as u64, args.seconds.ceil() as u64)})
        );
    } else {
        println!(
            "rt-bench against cyclictest: {} Hz, {} s each, {} rounds interleaved \
             (cyclictest -m -p 80 -i{} -D{}; uname -v: {}; RT throttling: {}); both count \
             one latency per wake-up and skip the periods a stall covered; round 0: all \
             rounds pooled",
            args.rate_hz,
            args.seconds,
            args.rounds.max(1),
            (period.as_secs_f64() * 1e6).round() as u64,
            args.seconds.ceil() as u64,
            kernel_version(),
            rt_throttling()
        );
        for l in lines {
            println!("{l}");
        }
    }
    Ok(())
}

/// The kernel's build line (`uname -v`: says PREEMPT_RT on a real-time
/// kernel, PREEMPT_DYNAMIC on one whose preemption mode is set at boot).
fn kernel_version() -> String {
    std::fs::read_to_string("/proc/sys/kernel/version")
        .map(|v| v.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// The kernel's real-time throttling: SCHED_FIFO threads may use
/// `sched_rt_runtime_us` of every `sched_rt_period_us` per CPU, then wait
/// for the next period (a spinning loop past that share would stall).
fn rt_throttling() -> String {
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .ok()
            .map(|v| v.trim().to_string())
    };
    match (
        read("/proc/sys/kernel/sched_rt_runtime_us"),
        read("/proc/sys/kernel/sched_rt_period_us"),
    ) {
        (Some(r), _) if r == "-1" => "off".into(),
        (Some(r), Some(p)) => format!("{r} of every {p} µs"),
        _ => "unknown".into(),
    }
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

    /// Pooled cyclictest histograms: counts added by latency, overflows
    /// summed, the largest max.
    #[test]
    fn cyclictest_histograms_pooled() {
        let a = CyclicStats::from_counts(vec![(5, 990), (40, 10)], 0, Some(41)).unwrap();
        let b = CyclicStats::from_counts(vec![(5, 980), (90, 19)], 1, Some(20_000)).unwrap();
        assert_eq!(a.jitter.p999, 40.0);
        let p = CyclicStats::pooled(&[a, b]).unwrap();
        assert_eq!(p.cycles, 2000);
        assert_eq!(p.overflows, 1);
        assert_eq!(p.jitter.p50, 5.0);
        assert_eq!(p.jitter.p99, 40.0);
        assert_eq!(p.jitter.p999, 90.0);
        assert_eq!(p.jitter.max, 20_000.0);
        assert!(CyclicStats::pooled(&[]).is_err());
    }

    /// `/proc/stat`'s steal column, per CPU, the summary line left out.
    #[test]
    fn steal_column_per_cpu() {
        let stat = "cpu  1379074 123176 225702 592085 9472 0 2970 13304 0 0\n\
                    cpu0 660730 56565 106457 338379 2595 0 1151 6651 0 0\n\
                    cpu1 718343 66610 119244 253705 6877 0 1818 6653 0 0\n\
                    intr 1 2 3\n";
        assert_eq!(steal_ticks(stat), vec![6651, 6653]);
        assert!(steal_ticks("").is_empty());
    }

    /// A wake-up 1 ms late or more is listed with the periods it skipped.
    #[test]
    fn stalls_listed() {
        let ts = 1e-4;
        let mut b = StageBody::new(stage::build(&StageConfig::default(), ts).unwrap(), ts).unwrap();
        let t0 = Instant::now();
        let tick = |k: u64, late_us: u64, missed: u64| Tick {
            k,
            deadline: t0 + Duration::from_micros(100 * k),
            late_ns: late_us * 1000,
            missed,
        };
        use super::super::Body as _;
        b.tick(&tick(0, 3, 0));
        b.tick(&tick(1, 1_230, 12));
        b.tick(&tick(2, 999, 9));
        assert_eq!(b.stall_count, 1);
        assert_eq!(b.stalls[0], (13, 1_230_000, 12));
        assert_eq!(b.skipped, 21);
        assert!(b.failed.is_none());
    }
}
