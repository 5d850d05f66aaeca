//! The closed loop and what consumes it.
//!
//! - [`ClosedLoop`]: one experiment on one stage, a sample a
//!   [`ClosedLoop::step`], in constant memory: read, guard, law, guard,
//!   write, hold; the reference with preview produced on the fly; trips,
//!   stops and the park ramp ([`crate::safety`]); live parameter changes
//!   ([`prepare_param`], [`ClosedLoop::apply`]). What the real-time thread
//!   of `hw-bridge` and the firmware run.
//! - [`Sink`]s of its [`Row`]s: [`StreamMetrics`] (every figure of
//!   [`crate::metrics::compute`], bit-identical, as rows stream), [`Digest`]
//!   (the determinism golden, streamable), [`Trace`] (every row, only where
//!   someone wants the whole trace).
//! - [`MeasuredLoop`]: the convenience of the lab, the tuner and the tests: a
//!   `ClosedLoop` with metrics, digest and, unless [`MeasuredLoop::untraced`], the
//!   trace; [`run`] runs an experiment to the end with it.
//!
//! Only [`Phase::Run`] rows are the experiment: the metrics, the digest and
//! `samples` count them. The ramp rows after a trip or a stop are recorded
//! (the stage saw them) but are not part of the run's figures.

use alloc::boxed::Box;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::experiment::Experiment;
use crate::metrics::Metrics;
use crate::safety::TripReason;
use crate::stage::{Stage, StageError};

mod closed;
mod param_change;
mod preview;
mod sink;

pub use crate::metrics::StreamMetrics;
pub use closed::{ClosedLoop, Phase, Row, State};
pub use param_change::{Applied, ParamChange, prepare_param};
pub use preview::Preview;
pub use sink::{BASE_COLUMNS, Digest, Sink, Trace, csv_header, telemetry_columns, write_csv_row};

/// Timing of a paced run, filled by the host that paces it (core keeps no
/// clock): `{"rate_hz", "jitter_us": {"p50", "p99", "p999", "max"}, "overruns"}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingSummary {
    /// The sample rate the loop was paced at, Hz.
    pub rate_hz: f64,
    /// The period jitter's percentiles, µs.
    pub jitter_us: JitterUs,
    /// Samples whose deadline was missed.
    pub overruns: u64,
}

/// Percentiles of the period jitter, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JitterUs {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

/// A trip as reported: its sample, its stable code and its sentence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TripRecord {
    /// The sample at which it took effect.
    pub k: usize,
    /// [`TripReason::code`].
    pub code: u16,
    /// [`TripReason`]'s `Display`.
    pub reason: String,
}

impl TripRecord {
    /// The record of `reason` at sample `k`.
    pub fn new(k: usize, reason: &TripReason) -> Self {
        Self {
            k,
            code: reason.code(),
            reason: reason.to_string(),
        }
    }
}

/// What `hw-bridge run --json` prints (the trace goes to `--csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The controller's kind.
    pub controller: String,
    /// Samples of the run that ran (its [`Phase::Run`] rows).
    pub samples: usize,
    /// The figures.
    pub metrics: Metrics,
    /// Guarantee conditions that failed, and run events (held samples).
    pub warnings: Vec<String>,
    /// The stage, e.g. `sim:ps1h80` (extension).
    pub stage: String,
    /// The run's [`Digest`] as 16 hex digits (extension: the determinism golden).
    pub digest: String,
    /// The pacing's timing, when a host paced the run in real time
    /// (extension; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing: Option<TimingSummary>,
    /// The trips of the run (extension; absent when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trips: Vec<TripRecord>,
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// The JSON summary.
    pub summary: Summary,
    /// Every row (run and ramp); empty for an untraced run ([`MeasuredLoop::untraced`]).
    pub trace: Trace,
    /// The stage error that stopped the run early, if any (the trace keeps
    /// what was recorded); a non-finite reading shows as
    /// [`StageError::NotFinite`]. See `trip` for every reason.
    pub stopped: Option<StageError>,
    /// The trip that ended the run early, and its sample, if any.
    pub trip: Option<(usize, TripReason)>,
}

/// The closed loop with its metrics, digest and (optionally) trace, one
/// sample at a time: the lab animates it, the tuner runs it, [`run`] runs it
/// to the end. `hw-bridge`'s real-time thread drives a [`ClosedLoop`] and
/// its own sinks instead.
pub struct MeasuredLoop {
    cl: ClosedLoop,
    metrics: StreamMetrics,
    digest: Digest,
    trace: Trace,
    traced: bool,
}

/// A [`MeasuredLoop`]'s sinks as one, for [`ClosedLoop::run_running`]; the same
/// pushes, in the same order, as [`MeasuredLoop::step_with`]. The metrics and the
/// digest are copies, written back after the run (see [`MeasuredLoop::run_sinks`]);
/// the trace is `&mut Trace` or, untraced, [`NoSink`].
struct MeasuredSinks<'a, T: Sink, X: Sink + ?Sized> {
    metrics: StreamMetrics,
    digest: Digest,
    trace: T,
    extra: &'a mut X,
}

/// No sink ([`MeasuredLoop::run_to_end`]'s extra, an untraced loop's trace).
struct NoSink;

impl Sink for NoSink {
    #[inline(always)]
    fn push(&mut self, _: &Row<'_>) {}
}

impl<T: Sink, X: Sink + ?Sized> Sink for MeasuredSinks<'_, T, X> {
    #[inline(always)]
    fn push(&mut self, row: &Row<'_>) {
        self.metrics.push(row);
        self.digest.push(row);
        self.trace.push(row);
        self.extra.push(row);
    }
}

impl core::fmt::Debug for MeasuredLoop {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("MeasuredLoop")
            .field("closed_loop", &self.cl)
            .field("traced", &self.traced)
            .finish()
    }
}

impl MeasuredLoop {
    /// The loop of a validated experiment on its own (simulated) stage,
    /// recording the trace.
    pub fn new(exp: &Experiment) -> Result<Self, ConfigError> {
        Self::traced_from(ClosedLoop::new_sim(exp)?, exp)
    }

    /// The loop of a validated experiment on the given stage (a real one),
    /// recording the trace.
    pub fn with_stage(exp: &Experiment, stage: Box<dyn Stage>) -> Result<Self, ConfigError> {
        Self::traced_from(ClosedLoop::new(exp, stage)?, exp)
    }

    /// The loop on the simulated stage without a trace: metrics and digest
    /// only, in constant memory whatever the run's length.
    pub fn untraced(exp: &Experiment) -> Result<Self, ConfigError> {
        Ok(Self::untraced_from(ClosedLoop::new_sim(exp)?, exp))
    }

    /// Wraps a closed loop built from `exp` without a trace: metrics and
    /// digest only, in constant memory (a board's run). Cannot fail.
    pub fn untraced_from(cl: ClosedLoop, exp: &Experiment) -> Self {
        Self {
            metrics: StreamMetrics::new(exp.ts(), exp.k_ss(), exp.file().reference.as_step()),
            digest: Digest::new(),
            trace: Trace::with_capacity(exp.ts(), 0, cl.signal_names()),
            traced: false,
            cl,
        }
    }

    /// Wraps a closed loop built from `exp` (metrics take `exp`'s
    /// steady-state start and step), reserving the whole trace; refused
    /// past [`MAX_TRACE_SAMPLES`](crate::experiment::MAX_TRACE_SAMPLES).
    pub fn traced_from(cl: ClosedLoop, exp: &Experiment) -> Result<Self, ConfigError> {
        if exp.samples() > crate::experiment::MAX_TRACE_SAMPLES {
            return Err(ConfigError::invalid(
                "run.duration_s",
                alloc::format!(
                    "gives {} samples; a run whose whole trace is kept in memory holds at \
                     most {} (hw-bridge run --json, --csv and --record-dir stream any \
                     length up to {})",
                    exp.samples(),
                    crate::experiment::MAX_TRACE_SAMPLES,
                    crate::experiment::MAX_SAMPLES
                ),
            ));
        }
        let ramp = cl.guard().limits().max_ramp_samples().min(exp.samples());
        let rows = exp.samples().saturating_add(ramp);
        Ok(Self {
            metrics: StreamMetrics::new(exp.ts(), exp.k_ss(), exp.file().reference.as_step()),
            digest: Digest::new(),
            trace: Trace::with_capacity(exp.ts(), rows, cl.signal_names()),
            traced: true,
            cl,
        })
    }

    /// The sample index of the next step.
    pub fn k(&self) -> usize {
        self.cl.k()
    }

    /// Total samples of the run.
    pub fn len(&self) -> usize {
        self.cl.len()
    }

    /// True for a run of no sample (never: experiments have at least one).
    pub fn is_empty(&self) -> bool {
        self.cl.is_empty()
    }

    /// True once no more row will come: every sample ran, or the loop
    /// tripped (or was stopped) and parked the stage.
    pub fn done(&self) -> bool {
        self.cl.finished()
    }

    /// The trace so far (empty for an untraced loop).
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The metrics so far.
    pub fn metrics(&self) -> Metrics {
        self.metrics.metrics()
    }

    /// The stage (to hit it, in the lab).
    pub fn stage_mut(&mut self) -> &mut dyn Stage {
        self.cl.stage_mut()
    }

    /// The closed loop (state, trip, guard counts).
    pub fn closed_loop(&self) -> &ClosedLoop {
        &self.cl
    }

    /// The closed loop, to trip, stop or apply a parameter change.
    pub fn closed_loop_mut(&mut self) -> &mut ClosedLoop {
        &mut self.cl
    }

    /// One sample: [`ClosedLoop::step`], its row into the metrics, the
    /// digest and the trace. Returns false when the run is over ([`MeasuredLoop::done`]).
    /// Never allocates.
    pub fn step(&mut self) -> bool {
        if let Some(row) = self.cl.step() {
            self.metrics.push(&row);
            self.digest.push(&row);
            if self.traced {
                self.trace.push(&row);
            }
        }
        !self.done()
    }

    /// [`MeasuredLoop::step`], with each row also handed to `extra` (the bridge's
    /// record and telemetry queues). Never allocates (unless `extra` does).
    pub fn step_with(&mut self, extra: &mut dyn Sink) -> bool {
        if let Some(row) = self.cl.step() {
            self.metrics.push(&row);
            self.digest.push(&row);
            if self.traced {
                self.trace.push(&row);
            }
            extra.push(&row);
        }
        !self.done()
    }

    /// Runs every remaining sample: the running ones through
    /// [`ClosedLoop::run_running`] (core's simulated stages by their
    /// type), the rest one [`MeasuredLoop::step`] at a time; the same rows either way.
    pub fn run_to_end(&mut self) {
        self.run_sinks(&mut NoSink);
        while self.step() {}
    }

    /// [`MeasuredLoop::run_to_end`], with each row also handed to `extra`.
    pub fn run_to_end_with(&mut self, extra: &mut dyn Sink) {
        self.run_sinks(&mut *extra);
        while self.step_with(extra) {}
    }

    /// The running samples into the metrics, the digest, the trace (if
    /// kept) and `extra`. The metrics and the digest run on copies that are
    /// locals of this function (inside the sink it moves through the sample
    /// loop), not behind references to the loop: their sums then stay in
    /// registers instead of being stored and reloaded every sample. The
    /// same operations in the same order: the same bits. Out of line, one
    /// sample loop for a traced run and one for an untraced run, which
    /// has no trace to push to.
    #[inline(never)]
    fn run_sinks<X: Sink + ?Sized>(&mut self, extra: &mut X) {
        let Self {
            cl,
            metrics,
            digest,
            trace,
            traced,
        } = self;
        let (m, d) = if *traced {
            let s = cl.run_running_owned(
                usize::MAX,
                MeasuredSinks {
                    metrics: *metrics,
                    digest: *digest,
                    trace,
                    extra,
                },
            );
            (s.metrics, s.digest)
        } else {
            let s = cl.run_running_owned(
                usize::MAX,
                MeasuredSinks {
                    metrics: *metrics,
                    digest: *digest,
                    trace: NoSink,
                    extra,
                },
            );
            (s.metrics, s.digest)
        };
        *metrics = m;
        *digest = d;
    }

    /// The summary and the trace (of what ran, if stopped early).
    pub fn finish(self) -> RunOutput {
        self.finish_with_stage().0
    }

    /// [`MeasuredLoop::finish`], giving the stage back too (see
    /// [`ClosedLoop::into_stage`]).
    pub fn finish_with_stage(self) -> (RunOutput, Box<dyn Stage>) {
        let cl = &self.cl;
        let n = cl.len();
        let mut warnings: Vec<String> = cl.warnings().iter().map(|w| w.message.clone()).collect();
        let g = cl.guard();
        if g.held() > 0 {
            warnings.push(alloc::format!(
                "the controller returned a non-finite u in {} samples; the last input was held",
                g.held()
            ));
        }
        if g.slewed() > 0 {
            warnings.push(alloc::format!(
                "the slew limit ({} V/s) cut u in {} samples",
                cl.stage_info().limits.slew_v_per_s,
                g.slewed()
            ));
        }
        if let Some((k, r)) = cl.trip_info() {
            warnings.push(alloc::format!("the run stopped at sample {k} of {n}: {r}"));
        } else if let Some(k) = cl.stopped_at().filter(|&k| k < n) {
            warnings.push(alloc::format!("the run was stopped at sample {k} of {n}"));
        }
        if let Some(e) = cl.park_error() {
            warnings.push(alloc::format!("parking the stage failed: {e}"));
        }
        let trip = cl.trip_info().map(|(k, r)| (k, r.clone()));
        let stopped = match &trip {
            Some((_, TripReason::Stage(e))) => Some(e.clone()),
            Some((_, TripReason::SensorNotFinite)) => Some(StageError::NotFinite),
            _ => None,
        };
        let out = RunOutput {
            summary: Summary {
                controller: cl.law().kind.to_string(),
                samples: self.metrics.count(),
                metrics: self.metrics.metrics(),
                warnings,
                stage: cl.stage_info().name.to_string(),
                digest: self.digest.hex(),
                timing: None,
                trips: trip.iter().map(|(k, r)| TripRecord::new(*k, r)).collect(),
            },
            trace: self.trace,
            stopped,
            trip,
        };
        (out, self.cl.into_stage())
    }
}

/// Runs a validated experiment on its simulated stage, to the end,
/// recording the trace.
pub fn run(exp: &Experiment) -> Result<RunOutput, ConfigError> {
    let mut l = MeasuredLoop::new(exp)?;
    l.run_to_end();
    Ok(l.finish())
}

/// [`run`] without the trace: the summary only, in constant memory
/// (`RunOutput::trace` is empty).
pub fn run_untraced(exp: &Experiment) -> Result<RunOutput, ConfigError> {
    let mut l = MeasuredLoop::untraced(exp)?;
    l.run_to_end();
    Ok(l.finish())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::experiment::{ExperimentFile, RunConfig};
    use crate::metrics;
    use crate::params::{Params, Value};
    use crate::reference::{ReferenceConfig, SineComponent};
    use crate::stage::{Preset, StageConfig};

    fn exp(kind: &str, preset: Preset, reference: ReferenceConfig, dur: f64) -> Experiment {
        let mut c = Params::new();
        c.insert("kind".into(), Value::Str(kind.into()));
        Experiment::new(ExperimentFile {
            run: RunConfig {
                sample_time_s: 0.0005,
                duration_s: dur,
                steady_state_from_s: dur / 4.0,
            },
            stage: StageConfig {
                preset,
                ..StageConfig::default()
            },
            reference,
            controller: c,
        })
        .unwrap()
    }

    fn several() -> Vec<Experiment> {
        let step = ReferenceConfig::Step {
            from_um: 1.0,
            to_um: 8.0,
            at_s: 0.01,
        };
        let multi = ReferenceConfig::Multisine {
            offset_um: 6.0,
            component: alloc::vec![
                SineComponent {
                    amplitude_um: 3.0,
                    frequency_hz: 10.0,
                    phase_rad: 0.0,
                },
                SineComponent {
                    amplitude_um: 1.0,
                    frequency_hz: 45.0,
                    phase_rad: 1.0,
                },
            ],
        };
        alloc::vec![
            exp("pid", Preset::Ps1h80, ReferenceConfig::default(), 0.5),
            exp("pid", Preset::Nominal, ReferenceConfig::default(), 0.3),
            exp("pid", Preset::Ps1h80, step.clone(), 0.3),
            exp("dsmc", Preset::Nominal, step.clone(), 0.2),
            exp("ppf-dsmc", Preset::Ps1h80, step, 0.3),
            exp("fopid", Preset::Ps1h80, multi.clone(), 0.3),
            exp("mpc", Preset::Nominal, multi, 0.2),
        ]
    }

    /// [`several`] and, last, a run that trips on the travel (a 50 µm force
    /// on ps1h80) and ramps.
    fn several_and_a_trip() -> Vec<Experiment> {
        let mut exps = several();
        let mut f = exps[0].file().clone();
        f.stage.disturbance.push(crate::stage::DisturbanceConfig {
            kind: crate::stage::DisturbanceKind::Step,
            at_s: 0.1,
            amplitude_um: 50.0,
            duration_s: 0.01,
            frequency_hz: 1.0,
        });
        exps.push(Experiment::new(f).unwrap());
        exps
    }

    /// `run_to_end` (the running samples with the stage, and the PID, called
    /// by their type) gives the rows, summary and digest of one `step` at a
    /// time (the law through the vtable), on both simulated stages, and on a run that trips on the travel (a 50 µm
    /// force on ps1h80) and ramps; `run_to_end_with` hands `extra` every row.
    #[test]
    fn run_to_end_is_step_by_step() {
        let exps = several_and_a_trip();
        for (i, e) in exps.iter().enumerate() {
            // The PID is one of the laws the loop calls by its type.
            let mut law = e.law().0.controller.clone();
            assert_eq!(
                matches!(law.concrete(), Some(crate::control::ConcreteLaw::Pid(_))),
                e.controller_kind() == "pid",
                "{i}"
            );
            let mut a = MeasuredLoop::new(e).unwrap();
            a.run_to_end();
            let mut b = MeasuredLoop::new(e).unwrap();
            while b.step() {}
            let mut c = MeasuredLoop::new(e).unwrap();
            let mut t =
                Trace::with_capacity(e.ts(), e.samples() + 1000, c.closed_loop().signal_names());
            c.run_to_end_with(&mut t);
            let (a, b, c) = (a.finish(), b.finish(), c.finish());
            assert_eq!(a.summary, b.summary, "{i}");
            assert_eq!(a.summary, c.summary, "{i}");
            let csv = |t: &Trace| {
                let mut s = String::new();
                t.write_csv(&mut s).unwrap();
                s
            };
            assert_eq!(csv(&a.trace), csv(&b.trace), "{i}");
            assert_eq!(csv(&a.trace), csv(&t), "{i}");
            if i == exps.len() - 1 {
                assert_eq!(a.summary.trips.len(), 1, "{:?}", a.summary);
                assert!(a.trace.len() > a.trace.run_len);
            }
        }
    }

    /// `run_running_until` in chunks (as the tuner's evaluator runs up to
    /// each bound check), with one `step` where it runs nothing, gives the
    /// rows of one `step` at a time, bit for bit, and stops before `until`.
    #[test]
    fn run_running_until_is_step_by_step() {
        type Bits = (usize, Phase, u64, u64, u64, u64);
        struct Rows(Vec<Bits>);
        impl Sink for Rows {
            fn push(&mut self, r: &Row<'_>) {
                let b = |x: f64| x.to_bits();
                self.0
                    .push((r.k, r.phase, b(r.y_d), b(r.y), b(r.u), b(r.e)));
            }
        }
        let exps = several_and_a_trip();
        for (i, e) in exps.iter().enumerate() {
            let mut a = ClosedLoop::new_sim(e).unwrap();
            let mut rows_a = Rows(Vec::new());
            while !a.finished() {
                if let Some(r) = a.step() {
                    rows_a.push(&r);
                }
            }
            let mut b = ClosedLoop::new_sim(e).unwrap();
            let mut rows_b = Rows(Vec::new());
            while !b.finished() {
                let k0 = b.k();
                let until = (k0 / 7 + 1) * 7;
                b.run_running_until(until, &mut rows_b);
                assert!(b.k() <= until.max(k0 + 1), "{i}: ran past {until}");
                if b.k() == k0
                    && let Some(r) = b.step()
                {
                    rows_b.push(&r);
                }
            }
            assert_eq!(rows_a.0, rows_b.0, "{i}");
            assert_eq!(a.trip_info().is_some(), i == exps.len() - 1, "{i}");
            assert_eq!(b.trip_info().is_some(), i == exps.len() - 1, "{i}");
        }
    }

    /// The streaming metrics equal the batch functions over the trace's
    /// columns, bit for bit, on several experiments (step figures included).
    #[test]
    fn streaming_metrics_equal_batch() {
        for e in several() {
            let out = run(&e).unwrap();
            let t = &out.trace;
            let batch = metrics::compute(
                &t.e,
                &t.y,
                &t.u,
                e.ts(),
                e.k_ss(),
                e.file().reference.as_step(),
            );
            let s = out.summary.metrics;
            assert_eq!(
                alloc::format!("{s:?}"),
                alloc::format!("{batch:?}"),
                "{}",
                e.controller_kind()
            );
            for (a, b) in [
                (s.rmste_um, batch.rmste_um),
                (s.rmste_ss_um, batch.rmste_ss_um),
                (s.itae, batch.itae),
                (s.maxte_ss_um, batch.maxte_ss_um),
            ] {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }

    /// The streamed digest is the trace's; an untraced run gives the same
    /// summary as a traced one and keeps no row.
    #[test]
    fn untraced_summary_and_digest_agree() {
        for e in several() {
            let a = run(&e).unwrap();
            let b = run_untraced(&e).unwrap();
            assert_eq!(a.summary, b.summary);
            assert_eq!(
                a.summary.digest,
                alloc::format!("{:016x}", a.trace.digest())
            );
            assert!(b.trace.is_empty());
            assert_eq!(a.trace.run_len, a.trace.len());
        }
    }

    /// One CSV writer: a row's line is the trace's line for it.
    #[test]
    fn row_csv_is_trace_csv() {
        let e = &several()[2];
        let mut cl = ClosedLoop::new_sim(e).unwrap();
        let mut t = Trace::with_capacity(e.ts(), e.samples(), cl.signal_names());
        let mut lines = String::from(csv_header(cl.signal_names()).as_str());
        lines.push('\n');
        while let Some(r) = cl.step() {
            t.push(&r);
            r.write_csv(&mut lines, e.ts()).unwrap();
            lines.push('\n');
        }
        let mut whole = String::new();
        t.write_csv(&mut whole).unwrap();
        assert_eq!(whole, lines);
    }

    /// A trip shows in the summary: trips, the warning, and `samples`
    /// counting the run rows only (the ramp is recorded in the trace).
    #[test]
    fn trip_in_summary() {
        let e = exp("pid", Preset::Ps1h80, ReferenceConfig::default(), 0.2);
        let mut l = MeasuredLoop::new(&e).unwrap();
        for _ in 0..100 {
            l.step();
        }
        l.closed_loop_mut().trip(TripReason::Watchdog);
        l.run_to_end();
        let out = l.finish();
        assert_eq!(out.summary.samples, 100);
        assert_eq!(out.trace.run_len, 100);
        assert_eq!(out.trace.len(), 101);
        assert_eq!(
            out.summary.trips,
            [TripRecord {
                k: 100,
                code: TripReason::WATCHDOG,
                reason: "watchdog: the controlling client went silent".into()
            }]
        );
        assert!(out.stopped.is_none());
        assert!(
            out.summary
                .warnings
                .iter()
                .any(|w| w.starts_with("the run stopped at sample 100 of 400")),
            "{:?}",
            out.summary.warnings
        );
    }

    /// The JSON summary of a normal run has no extension it did not use;
    /// `timing` and `trips` appear as the bridge's format says.
    #[cfg(feature = "text")]
    #[test]
    fn summary_json_extensions() {
        let e = exp("pid", Preset::Ps1h80, ReferenceConfig::default(), 0.05);
        let mut s = run_untraced(&e).unwrap().summary;
        let j = serde_json::to_value(&s).unwrap();
        assert!(j.get("timing").is_none() && j.get("trips").is_none());
        s.timing = Some(TimingSummary {
            rate_hz: 20000.0,
            jitter_us: JitterUs {
                p50: 1.0,
                p99: 2.0,
                p999: 3.0,
                max: 4.0,
            },
            overruns: 0,
        });
        s.trips.push(TripRecord::new(3, &TripReason::EStop));
        let j = serde_json::to_value(&s).unwrap();
        assert_eq!(j["timing"]["jitter_us"]["p999"], 3.0);
        assert_eq!(j["trips"][0]["code"], 4);
        let back: Summary = serde_json::from_value(j).unwrap();
        assert_eq!(back, s);
    }
}
