//! What consumes the closed loop's rows: the streaming metrics, the digest,
//! the full trace. Each is a [`Sink`]; none allocates per row (the trace
//! reserves its rows up front, see [`Trace::with_capacity`]).

use alloc::string::{String, ToString};
use alloc::vec::Vec;

use super::closed::{Phase, Row};
use crate::metrics::StreamMetrics;

/// Takes the closed loop's rows, one a sample, in order.
pub trait Sink {
    /// One row ([`Phase::Run`] rows first, then the ramp's, if any).
    fn push(&mut self, row: &Row<'_>);
}

impl<S: Sink + ?Sized> Sink for &mut S {
    #[inline(always)]
    fn push(&mut self, row: &Row<'_>) {
        (**self).push(row);
    }
}

/// The metrics of the run: only [`Phase::Run`] rows count (the ramp after a
/// trip or a stop is recorded, but it is not the experiment).
impl Sink for StreamMetrics {
    #[inline(always)]
    fn push(&mut self, row: &Row<'_>) {
        if row.phase == Phase::Run {
            self.push_sample(row.e, row.y, row.u);
        }
    }
}

/// The multiplier of the digest's word step (FxHash's 64-bit constant).
const DIGEST_K: u64 = 0x517c_c1b7_2722_0a95;
/// The digest's start value (FNV-1a's 64-bit offset basis).
const DIGEST_SEED: u64 = 0xcbf2_9ce4_8422_2325;

/// The determinism golden: a 64-bit hash of every [`Phase::Run`] row's bits,
/// computed as the rows stream (row-major, one 64-bit word at a time).
///
/// Definition (what a firmware or a script must compute to agree):
/// - start with `h = 0xcbf2_9ce4_8422_2325`;
/// - for each run row k = 0, 1, …, for each word `w` of the row in this
///   order: `y_d, y, u, e`, then the controller's signals in the order of
///   `signal_names`, each as `f64::to_bits`:
///   `h = (h.rotate_left(5) ^ w).wrapping_mul(0x517c_c1b7_2722_0a95)`;
/// - then `h ^= rows` (the number of rows) and the avalanche of
///   MurmurHash3's `fmix64`: `h ^= h >> 33; h *= 0xff51_afd7_ed55_8ccd;
///   h ^= h >> 33; h *= 0xc4ce_b9fe_1a85_ec53; h ^= h >> 33` (wrapping).
///
/// Printed as 16 lower-case hex digits. Each word step is a bijection of
/// `h` for a fixed `w`, and of `w` for a fixed `h`, so a run that differs
/// from another in a single word always gets another digest. It replaced
/// a byte-wise, column-major FNV-1a, which needed the whole trace in
/// memory and cost a multiply per byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest {
    h: u64,
    rows: u64,
}

impl Default for Digest {
    fn default() -> Self {
        Self::new()
    }
}

impl Digest {
    /// The digest of no row yet.
    pub const fn new() -> Self {
        Self {
            h: DIGEST_SEED,
            rows: 0,
        }
    }

    #[inline(always)]
    fn word(&mut self, x: f64) {
        self.h = (self.h.rotate_left(5) ^ x.to_bits()).wrapping_mul(DIGEST_K);
    }

    /// Adds one run row given by its values.
    #[inline(always)]
    pub fn push_values(&mut self, y_d: f64, y: f64, u: f64, e: f64, signals: &[f64]) {
        self.word(y_d);
        self.word(y);
        self.word(u);
        self.word(e);
        for &s in signals {
            self.word(s);
        }
        self.rows += 1;
    }

    /// Rows hashed.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// The digest of the rows so far.
    pub fn value(&self) -> u64 {
        let mut h = self.h ^ self.rows;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        h ^ (h >> 33)
    }

    /// [`Digest::value`] as 16 hex digits, as `summary.digest` prints it.
    pub fn hex(&self) -> String {
        alloc::format!("{:016x}", self.value())
    }
}

impl Sink for Digest {
    #[inline(always)]
    fn push(&mut self, row: &Row<'_>) {
        if row.phase == Phase::Run {
            self.push_values(row.y_d, row.y, row.u, row.e, row.signals);
        }
    }
}

/// The columns of every row before the law's signals, in order: y_{d,k}
/// (µm), y_k (µm), u_k (V), e_k (µm). A live run's telemetry sends these
/// ([`telemetry_columns`]); the CSV puts `t_s` first ([`csv_header`]).
pub const BASE_COLUMNS: [&str; 4] = ["y_d_um", "y_um", "u_v", "e_um"];

/// The telemetry columns of a run (the lab protocol's `RunStarted`):
/// [`BASE_COLUMNS`], then the law's signals.
pub fn telemetry_columns<S: AsRef<str>>(signal_names: &[S]) -> Vec<String> {
    (BASE_COLUMNS.iter().copied())
        .chain(signal_names.iter().map(AsRef::as_ref))
        .map(String::from)
        .collect()
}

/// The CSV header of `hw-bridge run --csv`: `t_s,y_d_um,y_um,u_v,e_um`, then
/// the controller's signals.
pub fn csv_header<S: AsRef<str>>(signal_names: &[S]) -> String {
    let mut h = String::from("t_s");
    for n in BASE_COLUMNS
        .iter()
        .copied()
        .chain(signal_names.iter().map(AsRef::as_ref))
    {
        h.push(',');
        h.push_str(n);
    }
    h
}

/// Writes one CSV line (no newline) in the columns of [`csv_header`]: t,
/// then `values` (y_d, y, u, e and the law's signals), each as `{}`: the
/// one row format of every CSV writer.
#[inline]
pub fn write_csv_row<W: core::fmt::Write>(
    w: &mut W,
    t: f64,
    values: impl IntoIterator<Item = f64>,
) -> core::fmt::Result {
    write!(w, "{t}")?;
    for v in values {
        write!(w, ",{v}")?;
    }
    Ok(())
}

/// The recorded run, one column a signal, one row a sample: every row the
/// loop produced, the [`Phase::Run`] rows first (`run_len` of them), then
/// the ramp to the safe output after a trip or a stop, if any (whose
/// controller signals are NaN: the law did not run).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// Ts, s (row k is at t = kTs).
    pub ts: f64,
    /// y_{d,k}, µm.
    pub y_d: Vec<f64>,
    /// y_k as measured, µm.
    pub y: Vec<f64>,
    /// u_k as applied (clamped and slew-limited), V.
    pub u: Vec<f64>,
    /// e_k = y_{d,k} − y_k, µm.
    pub e: Vec<f64>,
    /// Names of the controller's own signals (snake_case).
    pub signal_names: Vec<String>,
    /// The controller's signals, one column each.
    pub signals: Vec<Vec<f64>>,
    /// How many rows (from the first) are the run itself; the rest are the
    /// ramp after a trip or a stop.
    pub run_len: usize,
}

impl Trace {
    /// An empty trace with room for `n` rows, so that pushing never allocates.
    pub fn with_capacity(ts: f64, n: usize, names: &[&str]) -> Self {
        Self {
            ts,
            y_d: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            e: Vec::with_capacity(n),
            signal_names: names.iter().map(|s| s.to_string()).collect(),
            signals: names.iter().map(|_| Vec::with_capacity(n)).collect(),
            run_len: 0,
        }
    }

    /// The controller's signal `name`, one value a row, if the law has it.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        let i = self.signal_names.iter().position(|n| n == name)?;
        self.signals.get(i).map(Vec::as_slice)
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when no row was recorded.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// The [`Digest`] of the run's rows (the first `run_len`): the same
    /// value as the streaming digest of the same run.
    pub fn digest(&self) -> u64 {
        let mut d = Digest::new();
        let mut sig = Vec::with_capacity(self.signals.len());
        for k in 0..self.run_len.min(self.len()) {
            sig.clear();
            sig.extend(self.signals.iter().map(|c| c[k]));
            d.push_values(self.y_d[k], self.y[k], self.u[k], self.e[k], &sig);
        }
        d.value()
    }

    /// The CSV header: `t_s,y_d_um,y_um,u_v,e_um` then the controller's signals.
    pub fn csv_header(&self) -> String {
        csv_header(&self.signal_names)
    }

    /// Writes the trace as CSV (header first), one row a sample.
    pub fn write_csv<W: core::fmt::Write>(&self, w: &mut W) -> core::fmt::Result {
        writeln!(w, "{}", self.csv_header())?;
        self.write_csv_rows(w, 0, self.len())
    }

    /// Writes rows `from..to` (clamped to the trace) as [`Trace::write_csv`]
    /// writes them, without the header: a host that streams a long trace
    /// writes the header, then one slice of rows after another.
    pub fn write_csv_rows<W: core::fmt::Write>(
        &self,
        w: &mut W,
        from: usize,
        to: usize,
    ) -> core::fmt::Result {
        for k in from.min(self.len())..to.min(self.len()) {
            let base = [self.y_d[k], self.y[k], self.u[k], self.e[k]];
            let signals = self.signals.iter().map(|s| s[k]);
            write_csv_row(w, k as f64 * self.ts, base.into_iter().chain(signals))?;
            writeln!(w)?;
        }
        Ok(())
    }
}

impl Sink for Trace {
    /// Appends the row (every phase). Never allocates while within the
    /// reserved capacity.
    #[inline]
    fn push(&mut self, row: &Row<'_>) {
        if row.phase == Phase::Run && self.run_len == self.y.len() {
            self.run_len += 1;
        }
        self.y_d.push(row.y_d);
        self.y.push(row.y);
        self.u.push(row.u);
        self.e.push(row.e);
        for (col, v) in self.signals.iter_mut().zip(row.signals) {
            col.push(*v);
        }
    }
}

impl Row<'_> {
    /// Writes the row as one CSV line (no newline) in the columns of
    /// [`csv_header`], t = k·`ts`: what [`Trace::write_csv`] writes for it.
    pub fn write_csv<W: core::fmt::Write>(&self, w: &mut W, ts: f64) -> core::fmt::Result {
        let base = [self.y_d, self.y, self.u, self.e];
        let signals = self.signals.iter().copied();
        write_csv_row(w, self.k as f64 * ts, base.into_iter().chain(signals))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The header, then slices of rows (clamped to the trace), are the
    /// whole CSV byte for byte: what a host that streams a long trace
    /// writes.
    #[test]
    fn csv_in_slices_is_the_whole_csv() {
        let mut t = Trace::with_capacity(0.5, 7, &["s"]);
        for k in 0..7 {
            let x = k as f64;
            t.y_d.push(x);
            t.y.push(x / 3.0);
            t.u.push(-x);
            t.e.push(x * 0.1);
            t.signals[0].push(x * x);
        }
        let mut whole = String::new();
        t.write_csv(&mut whole).unwrap();
        let mut sliced = alloc::format!("{}\n", t.csv_header());
        for from in (0..10).step_by(3) {
            t.write_csv_rows(&mut sliced, from, from + 3).unwrap();
        }
        assert_eq!(sliced, whole);
        let mut none = String::new();
        t.write_csv_rows(&mut none, 5, 2).unwrap();
        assert!(none.is_empty());
    }
}
