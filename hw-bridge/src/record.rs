//! Nothing lost: every sample of a run goes to `--record-dir` as it happens.
//!
//! [`Recorder::start`] creates `DIR/NAME.csv` (the `run --csv` columns) and
//! `DIR/NAME.json` (`{"status": "running", …meta}`), and starts a writer
//! thread. The real-time thread pushes rows into a [`RowSink`]: a lock-free
//! SPSC queue of fixed-size rows, holding about one second of rows; a push
//! never allocates, locks or waits, and a row that finds the queue full is
//! counted as dropped (reported in the JSON), never waited for.
//! [`Recorder::finish`] drains the queue, fsyncs the CSV and replaces the
//! JSON atomically (write `NAME.json.tmp`, fsync, rename) with the summary.
//! Every file of a record is created new (`O_CREAT | O_EXCL | O_NOFOLLOW`):
//! a file or link planted in the folder is never opened, so it cannot
//! redirect a record's bytes elsewhere.
//!
//! The CSV is byte for byte what `hw-bridge run --csv` writes for the same
//! run (core's [`piezolab_core::Trace::write_csv`]: `t = k as f64 * ts`,
//! then each value with Rust's `{}` f64 formatting, comma separated, `\n`).
//!
//! What survives a crash: the writer formats rows into its own buffer and
//! hands the kernel only whole rows, at least every [`FLUSH_INTERVAL`] (with
//! [`POLL`], a row reaches the file about 4 ms after its push at most, when
//! the writer gets the CPU). After `kill -9` the file holds every row up to
//! that moment and no torn row: the page cache outlives the process (a
//! power cut is another matter: only `finish` fsyncs). A `write()` of a
//! regular file can be cut short by SIGKILL only between pages of the page
//! cache, so each write is split at the file's 4 KiB page boundaries, at a
//! row end: a write that holds several rows never crosses a page boundary,
//! and one that crosses it holds a single row (the residual window is the
//! copy of that one row, a fraction of a µs).
//!
//! A failing disk (full, gone) never stalls the real-time thread: the
//! writer records the error (see [`Recorder::health`]), truncates the file
//! to its last whole row, and from then on drains and counts the rows as
//! dropped; `finish` writes the JSON with `"status": "failed"` and returns
//! the error. When the disk has no room for the JSON's new document either,
//! `finish` overwrites the "running" one in place, within the bytes it
//! holds already, with `"status": "failed"` and what could not be written
//! (see `overwrite_in_place`), and leaves no temporary file.

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use piezolab_core::runner;
use serde_json::{Map, Value, json};

use crate::realtime::Timing;

/// The writer hands the kernel what it has at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(2);
/// The writer looks at its queue this often.
pub const POLL: Duration = Duration::from_millis(1);
/// The queue holds this many seconds of rows (at the run's Ts), so that a
/// writer late by far more than its flush cadence drops nothing.
pub const QUEUE_SECONDS: f64 = 1.0;
/// The writer thread's SCHED_FIFO priority where the OS allows (below the
/// real-time loop's [`crate::realtime::DEFAULT_FIFO_PRIORITY`]): a build
/// loading every core cannot then delay a flush past its cadence. The
/// writer sleeps between polls and spends a few % of a core formatting at
/// 20 kHz, so it cannot starve ordinary threads.
pub const WRITER_FIFO_PRIORITY: u8 = 10;
/// Columns before the controller's signals: t_s, y_d_um, y_um, u_v, e_um.
pub const FIXED_COLUMNS: usize = 5;

/// Page size the writes are split at (see the module doc).
const PAGE: u64 = 4096;
/// Bounds of the queue, in rows.
const MIN_QUEUE_ROWS: usize = 4096;
const MAX_QUEUE_ROWS: usize = 1 << 18;

/// The two files of one recorded run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordFiles {
    /// `NAME`: unique in the folder, sortable by start time, filesystem-safe,
    /// e.g. `20261215T071530Z-r3-4242`.
    pub name: String,
    /// `DIR/NAME.csv`.
    pub csv: PathBuf,
    /// `DIR/NAME.json`.
    pub json: PathBuf,
}

/// Why recording failed. Every variant names the path concerned.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A file or folder could not be created, written, synced or renamed.
    #[error("{}: cannot {op}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done: "create", "write", "sync", "rename", …
        op: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The recorder was given something it cannot record.
    #[error("record {}: {why}", path.display())]
    Invalid {
        /// The record folder.
        path: PathBuf,
        /// What is wrong (a header without the fixed columns, a bad Ts).
        why: String,
    },
    /// The writer thread could not start or died.
    #[error("record {}: the writer thread: {why}", path.display())]
    Thread {
        /// The CSV.
        path: PathBuf,
        /// What happened.
        why: String,
    },
}

/// The end of a run, given to [`Recorder::finish`].
#[derive(Clone, Debug, Default)]
pub struct RecordEnd {
    /// The run's summary (the `run --json` object, or what the caller has).
    pub summary: Value,
    /// The real-time thread's timing, if the run was on one.
    pub timing: Option<Timing>,
    /// The trips, as the loop reports them (an array; `null` if none).
    pub trips: Value,
}

/// How a finished record went.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordReport {
    /// The files written.
    pub files: RecordFiles,
    /// Rows in the CSV.
    pub rows_written: u64,
    /// Rows that are not: the queue was full, the row had the wrong number of
    /// signals, or the disk had failed.
    pub rows_dropped: u64,
}

/// The record's state, readable while the run goes on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordHealth {
    /// Rows in the CSV so far.
    pub rows_written: u64,
    /// Rows dropped so far.
    pub rows_dropped: u64,
    /// The first error, if the writer hit one (the record is then failing).
    pub error: Option<String>,
}

/// The CSV columns for a controller with these signals: `t_s, y_d_um, y_um,
/// u_v, e_um`, then the signals; taken from core's [`piezolab_core::Trace`]
/// header, so that the two can never disagree.
pub fn csv_columns(signal_names: &[&str]) -> Vec<String> {
    piezolab_core::Trace::with_capacity(0.0, 0, signal_names)
        .csv_header()
        .split(',')
        .map(str::to_string)
        .collect()
}

/// What the writer shares with the producer and the recorder: atomics, and
/// the error text behind a lock the real-time thread never takes.
#[derive(Debug, Default)]
struct Shared {
    closing: AtomicBool,
    rows_written: AtomicU64,
    rows_dropped: AtomicU64,
    error: Mutex<Option<String>>,
}

/// The real-time thread's end of a record: pushes rows, never waits.
pub struct RowSink {
    tx: rtrb::Producer<f64>,
    width: usize,
    shared: Arc<Shared>,
}

impl RowSink {
    /// Queues row k: y_d (µm), y (µm), u (V), e (µm), then the controller's
    /// signals, which MUST number as the header's signal columns. Never
    /// allocates, locks or waits: when the queue has no room for the whole
    /// row (or the signals do not match the header) the row is dropped,
    /// counted, and false returned. A row is queued whole or not at all.
    #[inline]
    pub fn push(&mut self, k: u64, y_d: f64, y: f64, u: f64, e: f64, signals: &[f64]) -> bool {
        if signals.len() + FIXED_COLUMNS != self.width || self.tx.slots() < self.width {
            self.shared.rows_dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        match self.tx.write_chunk_uninit(self.width) {
            Ok(chunk) => {
                // k < 2^53 (14 000 years at 20 kHz) is exact as an f64, and
                // the writer's t = k·Ts is then core's `k as f64 * ts`.
                let row = [k as f64, y_d, y, u, e]
                    .into_iter()
                    .chain(signals.iter().copied());
                chunk.fill_from_iter(row);
                true
            }
            Err(_) => {
                self.shared.rows_dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Like [`RowSink::push`] but waits (yielding) while the queue is full:
    /// for an unpaced run, which produces rows faster than any disk and has
    /// no deadline to keep. Never on a paced thread. Returns false (and
    /// counts the row) only if the row does not match the header or the
    /// writer is gone.
    pub fn push_wait(&mut self, k: u64, y_d: f64, y: f64, u: f64, e: f64, signals: &[f64]) -> bool {
        if signals.len() + FIXED_COLUMNS == self.width {
            while self.tx.slots() < self.width {
                if self.tx.is_abandoned() {
                    break;
                }
                std::thread::yield_now();
            }
        }
        self.push(k, y_d, y, u, e, signals)
    }
}

/// A record being written: the files, the writer thread, the meta data.
pub struct Recorder {
    files: RecordFiles,
    shared: Arc<Shared>,
    writer: Option<JoinHandle<WriterEnd>>,
    doc: Map<String, Value>,
}

impl Recorder {
    /// Starts recording into `dir` (created if missing): picks a unique
    /// `NAME` from the UTC time, `label` (made filesystem-safe; may be empty)
    /// and the process id, creates `NAME.csv` with `header` (the
    /// [`csv_columns`]) and `NAME.json` with `{"status": "running", …meta}`
    /// (an object's keys are merged in; anything else goes under "meta"),
    /// and starts the writer. `ts` is the sample time, s (t = k·ts).
    /// Returns the recorder (for [`Recorder::finish`]) and the sink for the
    /// real-time thread.
    pub fn start(
        dir: &Path,
        label: &str,
        header: &[String],
        ts: f64,
        meta: Value,
    ) -> Result<(Recorder, RowSink), RecordError> {
        let invalid = |why: String| RecordError::Invalid {
            path: dir.to_path_buf(),
            why,
        };
        let fixed = csv_columns(&[]);
        if header.len() < FIXED_COLUMNS || header[..FIXED_COLUMNS] != fixed[..] {
            return Err(invalid(format!(
                "the header must start with {}, got {}",
                fixed.join(","),
                header.join(",")
            )));
        }
        if !(ts.is_finite() && ts > 0.0) {
            return Err(invalid(format!("the sample time must be > 0 s, got {ts}")));
        }
        std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
            path: dir.to_path_buf(),
            op: "create the folder",
            source,
        })?;
        let (files, mut csv) = create_unique(dir, label)?;
        let mut head = header.join(",");
        head.push('\n');
        if let Err(source) = csv.write_all(head.as_bytes()) {
            drop(csv);
            let _ = std::fs::remove_file(&files.csv);
            return Err(RecordError::Io {
                path: files.csv.clone(),
                op: "write",
                source,
            });
        }

        let mut doc = match meta {
            Value::Object(m) => m,
            Value::Null => Map::new(),
            other => Map::from_iter([("meta".to_string(), other)]),
        };
        doc.insert("name".into(), json!(files.name));
        doc.insert("csv".into(), json!(format!("{}.csv", files.name)));
        doc.insert("columns".into(), json!(header));
        doc.insert("ts_s".into(), json!(ts));
        doc.insert("started_utc".into(), json!(utc_stamp(SystemTime::now())));
        let mut running = doc.clone();
        running.insert("status".into(), json!("running"));
        if let Err(e) = write_json_atomically(&files.json, &Value::Object(running)) {
            // Nothing ran: no half-made record is left (a full disk fails here).
            drop(csv);
            let _ = std::fs::remove_file(&files.csv);
            return Err(e);
        }

        let (writer, sink, shared) =
            start_writer(csv, files.csv.clone(), header.len(), ts, head.len() as u64)?;
        Ok((
            Recorder {
                files,
                shared,
                writer: Some(writer),
                doc,
            },
            sink,
        ))
    }

    /// The files being written.
    pub fn files(&self) -> &RecordFiles {
        &self.files
    }

    /// Rows written and dropped so far, and the writer's error, if any.
    pub fn health(&self) -> RecordHealth {
        RecordHealth {
            rows_written: self.shared.rows_written.load(Ordering::Relaxed),
            rows_dropped: self.shared.rows_dropped.load(Ordering::Relaxed),
            error: self
                .shared
                .error
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .clone(),
        }
    }

    /// Ends the record: the writer writes every row pushed before this call
    /// (call it after the real-time thread's last push, e.g. after joining
    /// it), the CSV is fsynced, and the JSON is replaced atomically by the
    /// meta data with `status` ("finished" or "failed"), `summary`,
    /// `timing`, `trips`, `rows_written`, `rows_dropped` (and `error`).
    /// Err: the writer's error (the JSON says it too) or the JSON's own.
    pub fn finish(mut self, end: RecordEnd) -> Result<RecordReport, RecordError> {
        let outcome = self.stop_writer();
        let mut failure = None;
        match outcome {
            Ok(file) => {
                if let Err(source) = file.sync_all() {
                    failure = Some(RecordError::Io {
                        path: self.files.csv.clone(),
                        op: "sync",
                        source,
                    });
                }
            }
            Err((file, e)) => {
                if let Some(f) = file {
                    let _ = f.sync_all();
                }
                failure = Some(e);
            }
        }
        let health = self.health();
        let mut doc = std::mem::take(&mut self.doc);
        doc.insert(
            "status".into(),
            json!(if failure.is_some() {
                "failed"
            } else {
                "finished"
            }),
        );
        doc.insert("finished_utc".into(), json!(utc_stamp(SystemTime::now())));
        doc.insert("summary".into(), end.summary);
        doc.insert(
            "timing".into(),
            end.timing.map_or(Value::Null, |t| json!(t)),
        );
        doc.insert("trips".into(), end.trips);
        doc.insert("rows_written".into(), json!(health.rows_written));
        doc.insert("rows_dropped".into(), json!(health.rows_dropped));
        if let Some(e) = &failure {
            doc.insert("error".into(), json!(e.to_string()));
        }
        let doc = Value::Object(doc);
        if let Err(e) = write_json_atomically(&self.files.json, &doc) {
            // No room for a new document (a full disk, a file-size limit):
            // the "running" one is overwritten in place, within the bytes
            // it holds already, by as much of the end as fits, so that the
            // record never keeps saying "running" and says what it lost.
            let why = match &failure {
                Some(f) => format!("{f}; {e}"),
                None => e.to_string(),
            };
            let _ = overwrite_in_place(&self.files.json, &doc, &why, &health);
            return Err(match failure {
                None => e,
                Some(f) => RecordError::Invalid {
                    path: self.files.json.clone(),
                    why: format!("{f}; and {e}"),
                },
            });
        }
        match failure {
            Some(e) => Err(e),
            None => Ok(RecordReport {
                files: self.files.clone(),
                rows_written: health.rows_written,
                rows_dropped: health.rows_dropped,
            }),
        }
    }

    fn stop_writer(&mut self) -> WriterEnd {
        self.shared.closing.store(true, Ordering::Release);
        match self.writer.take() {
            Some(w) => w.join().unwrap_or_else(|_| {
                Err((
                    None,
                    RecordError::Thread {
                        path: self.files.csv.clone(),
                        why: "it panicked".into(),
                    },
                ))
            }),
            None => Err((
                None,
                RecordError::Thread {
                    path: self.files.csv.clone(),
                    why: "already stopped".into(),
                },
            )),
        }
    }
}

impl Drop for Recorder {
    /// A recorder dropped unfinished (an error path, a panic) still writes
    /// every row pushed before; its JSON keeps saying "running".
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = self.stop_writer();
        }
    }
}

type WriterEnd = Result<File, (Option<File>, RecordError)>;

/// Starts the writer thread on `file` (already holding `committed` bytes of
/// whole rows, the header) with a queue of [`QUEUE_SECONDS`] of rows.
fn start_writer(
    file: File,
    path: PathBuf,
    width: usize,
    ts: f64,
    committed: u64,
) -> Result<(JoinHandle<WriterEnd>, RowSink, Arc<Shared>), RecordError> {
    let rows = ((QUEUE_SECONDS / ts).ceil() as usize).clamp(MIN_QUEUE_ROWS, MAX_QUEUE_ROWS);
    let (mut tx, mut rx) = rtrb::RingBuffer::<f64>::new(rows * width);
    // Touch every page of the queue now, so that the real-time thread's
    // first pass through it takes no page fault.
    while tx.push(0.0).is_ok() {}
    while rx.pop().is_ok() {}
    let shared = Arc::new(Shared::default());
    let writer = Writer {
        file,
        path: path.clone(),
        rx,
        width,
        ts,
        buf: Vec::with_capacity(1 << 16),
        ends: Vec::with_capacity(1024),
        row: vec![0.0; width],
        committed,
        pending_since: None,
        policy: FlushPolicy::default(),
        shared: Arc::clone(&shared),
    };
    let handle = std::thread::Builder::new()
        .name("hw-bridge-record".into())
        .spawn(move || {
            crate::realtime::try_fifo(WRITER_FIFO_PRIORITY);
            writer.run()
        })
        .map_err(|e| RecordError::Thread {
            path,
            why: e.to_string(),
        })?;
    let sink = RowSink {
        tx,
        width,
        shared: Arc::clone(&shared),
    };
    Ok((handle, sink, shared))
}

/// When the writer hands its buffer to the kernel: once its oldest row has
/// waited `interval`, or the buffer holds `max_bytes`. Time is passed in, so
/// the policy is tested with an injected clock.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FlushPolicy {
    interval: Duration,
    max_bytes: usize,
}

impl Default for FlushPolicy {
    fn default() -> Self {
        Self {
            interval: FLUSH_INTERVAL,
            max_bytes: 1 << 16,
        }
    }
}

impl FlushPolicy {
    /// `pending_since`: when the oldest unwritten row was formatted (None:
    /// nothing pending).
    fn due(&self, now: Instant, pending_since: Option<Instant>, bytes: usize) -> bool {
        match pending_since {
            None => false,
            Some(t) => bytes >= self.max_bytes || now.saturating_duration_since(t) >= self.interval,
        }
    }
}

/// The writer thread's state.
struct Writer {
    file: File,
    path: PathBuf,
    rx: rtrb::Consumer<f64>,
    width: usize,
    ts: f64,
    /// Formatted rows not yet written; `ends` holds each row's end in it.
    buf: Vec<u8>,
    ends: Vec<usize>,
    row: Vec<f64>,
    /// Bytes in the file, every one of them part of a whole row.
    committed: u64,
    pending_since: Option<Instant>,
    policy: FlushPolicy,
    shared: Arc<Shared>,
}

impl Writer {
    fn run(mut self) -> WriterEnd {
        let mut error = None;
        loop {
            // Read `closing` before draining: every row pushed before
            // `finish` set it is visible to this drain.
            let closing = self.shared.closing.load(Ordering::Acquire);
            self.drain(error.is_some());
            let due = closing
                || self
                    .policy
                    .due(Instant::now(), self.pending_since, self.buf.len());
            if error.is_none()
                && due
                && let Err(e) = self.write_out()
            {
                error = Some(self.fail(e));
            }
            if closing {
                break;
            }
            std::thread::sleep(POLL);
        }
        match error {
            None => Ok(self.file),
            Some(e) => Err((Some(self.file), e)),
        }
    }

    /// Formats every whole row waiting in the queue into `buf` (or, once the
    /// record has failed, counts them as dropped).
    fn drain(&mut self, discard: bool) {
        let n = self.rx.slots() / self.width * self.width;
        if n == 0 {
            return;
        }
        let Ok(chunk) = self.rx.read_chunk(n) else {
            return;
        };
        let rows = n / self.width;
        if discard {
            chunk.commit_all();
            self.shared
                .rows_dropped
                .fetch_add(rows as u64, Ordering::Relaxed);
            return;
        }
        let (a, b) = chunk.as_slices();
        let mut values = a.iter().chain(b.iter()).copied();
        for _ in 0..rows {
            for (slot, v) in self.row.iter_mut().zip(values.by_ref()) {
                *slot = v;
            }
            format_row(&mut self.buf, &self.row, self.ts);
            self.ends.push(self.buf.len());
        }
        chunk.commit_all();
        self.pending_since.get_or_insert_with(Instant::now);
    }

    /// Writes `buf` out in whole rows, split at the file's page boundaries
    /// (see the module doc). Err: the error and the rows not written.
    fn write_out(&mut self) -> Result<(), (std::io::Error, u64)> {
        let mut done = 0;
        for (start, end, rows) in page_pieces(self.committed, &self.ends) {
            if let Err(e) = self.file.write_all(&self.buf[start..end]) {
                return Err((e, (self.ends.len() - done) as u64));
            }
            self.committed += (end - start) as u64;
            done += rows;
            self.shared
                .rows_written
                .fetch_add(rows as u64, Ordering::Relaxed);
        }
        self.buf.clear();
        self.ends.clear();
        self.pending_since = None;
        Ok(())
    }

    /// Records the error, cuts the file back to its last whole row, and
    /// counts the unwritten rows as dropped.
    fn fail(&mut self, (source, unwritten): (std::io::Error, u64)) -> RecordError {
        let _ = self.file.set_len(self.committed);
        self.shared
            .rows_dropped
            .fetch_add(unwritten, Ordering::Relaxed);
        self.buf.clear();
        self.ends.clear();
        self.pending_since = None;
        let e = RecordError::Io {
            path: self.path.clone(),
            op: "write",
            source,
        };
        *self
            .shared
            .error
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = Some(e.to_string());
        e
    }
}

/// Splits a buffer of rows (`ends`: each row's end in it) that goes to the
/// file at offset `committed` into writes `(start, end, rows)`: each ends at
/// a row end, and either stays within one 4 KiB page of the file or is a
/// single row (the one that crosses a page boundary).
fn page_pieces(committed: u64, ends: &[usize]) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
    let mut start = 0;
    let mut offset = committed;
    let mut row = 0;
    std::iter::from_fn(move || {
        if row == ends.len() {
            return None;
        }
        let page_end = (offset / PAGE + 1) * PAGE;
        let first = row;
        while row < ends.len() && offset + (ends[row] - start) as u64 <= page_end {
            row += 1;
        }
        if row == first {
            // This row crosses the page boundary: it goes alone.
            row += 1;
        }
        let end = ends[row - 1];
        let piece = (start, end, row - first);
        offset += (end - start) as u64;
        start = end;
        Some(piece)
    })
}

/// Appends one CSV row through core's one row format
/// ([`runner::write_csv_row`], what `Trace::write_csv` writes): `t = k as
/// f64 * ts`, then y_d, y, u, e and the signals, then `\n`. `row` is
/// [k, y_d, y, u, e, signals…].
fn format_row(buf: &mut Vec<u8>, row: &[f64], ts: f64) {
    // Writing into a Vec cannot fail.
    let _ = runner::write_csv_row(&mut Bytes(buf), row[0] * ts, row[1..].iter().copied());
    buf.push(b'\n');
}

/// A byte buffer as a [`core::fmt::Write`] (core's row writer writes text).
struct Bytes<'a>(&'a mut Vec<u8>);

impl core::fmt::Write for Bytes<'_> {
    #[inline]
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.0.extend_from_slice(s.as_bytes());
        Ok(())
    }
}

/// Creates `DIR/NAME.csv` exclusively under a fresh name; returns the files
/// and the open CSV.
fn create_unique(dir: &Path, label: &str) -> Result<(RecordFiles, File), RecordError> {
    let base = record_name(SystemTime::now(), label, std::process::id());
    for n in 1..=1000u32 {
        let name = if n == 1 {
            base.clone()
        } else {
            format!("{base}-{n:03}")
        };
        let csv = dir.join(format!("{name}.csv"));
        let json = dir.join(format!("{name}.json"));
        if json.exists() {
            continue;
        }
        match open_new(&csv) {
            Ok(f) => return Ok((RecordFiles { name, csv, json }, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(source) => {
                return Err(RecordError::Io {
                    path: csv,
                    op: "create",
                    source,
                });
            }
        }
    }
    Err(RecordError::Invalid {
        path: dir.to_path_buf(),
        why: format!("1000 records named {base} exist already"),
    })
}

/// `YYYYMMDDTHHMMSSZ-LABEL-PID` (LABEL omitted when empty): sorts by start
/// time, safe on every filesystem (ASCII letters, digits, `-`, `_`).
fn record_name(now: SystemTime, label: &str, pid: u32) -> String {
    let label: String = label
        .chars()
        .take(40)
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let stamp = utc_stamp(now);
    if label.is_empty() {
        format!("{stamp}-{pid}")
    } else {
        format!("{stamp}-{label}-{pid}")
    }
}

/// `YYYYMMDDTHHMMSSZ` (ISO 8601 basic format, UTC) of a system time.
fn utc_stamp(t: SystemTime) -> String {
    let secs = t
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Proleptic Gregorian (year, month, day) of a day count since 1970-01-01
/// (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// Replaces the JSON at `path` in place, within its present length (so
/// that a full file system, which has no block for a new file, still takes
/// it): `doc` compact if it fits, else its identity (`name`, `csv`,
/// `columns`, `ts_s`, `started_utc`) with `status`, the rows, `summary` if
/// that fits, and `error` (`why`: what could not be written); padded with
/// spaces to the old length. Not atomic (a crash mid-write tears it): only
/// for when the atomic replacement failed.
fn overwrite_in_place(
    path: &Path,
    doc: &Value,
    why: &str,
    health: &RecordHealth,
) -> Result<(), RecordError> {
    use std::os::unix::fs::{FileExt as _, OpenOptionsExt as _};
    let io = |op: &'static str| {
        let p = path.to_path_buf();
        move |source| RecordError::Io {
            path: p,
            op,
            source,
        }
    };
    let f = OpenOptions::new()
        .write(true)
        .custom_flags(nix::fcntl::OFlag::O_NOFOLLOW.bits())
        .open(path)
        .map_err(io("open"))?;
    let room = usize::try_from(f.metadata().map_err(io("stat"))?.len()).unwrap_or(0);
    let mut full = doc.clone();
    full["status"] = json!("failed");
    full["error"] = json!(format!("the record could not be completed: {why}"));
    let mut short = Map::new();
    for key in ["name", "csv", "columns", "ts_s", "started_utc"] {
        if let Some(v) = doc.get(key) {
            short.insert(key.into(), v.clone());
        }
    }
    short.insert("status".into(), json!("failed"));
    short.insert("rows_written".into(), json!(health.rows_written));
    short.insert("rows_dropped".into(), json!(health.rows_dropped));
    short.insert("error".into(), full["error"].clone());
    let mut with_summary = short.clone();
    with_summary.insert(
        "summary".into(),
        doc.get("summary").cloned().unwrap_or(Value::Null),
    );
    let minimal = json!({"status": "failed", "error": "the record could not be completed"});
    let text = [
        full,
        Value::Object(with_summary),
        Value::Object(short),
        minimal,
    ]
    .iter()
    .filter_map(|d| serde_json::to_vec(d).ok())
    .find(|t| t.len() < room)
    .ok_or_else(|| RecordError::Invalid {
        path: path.to_path_buf(),
        why: format!("not even the shortest end fits in its {room} bytes"),
    })?;
    let mut padded = text;
    padded.resize(room.saturating_sub(1), b' ');
    padded.push(b'\n');
    f.write_all_at(&padded, 0).map_err(io("overwrite"))?;
    f.sync_all().map_err(io("sync"))
}

/// Opens `path` for writing only if nothing is there yet: `O_CREAT |
/// O_EXCL` (`create_new`), which never follows a symbolic link (a link
/// planted at `path`, dangling or not, is `AlreadyExists`), plus
/// `O_NOFOLLOW` to say so twice. Every file of a record is opened this way,
/// so that nobody who can write the record folder can redirect a record's
/// bytes into another file.
fn open_new(path: &Path) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt as _;
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(nix::fcntl::OFlag::O_NOFOLLOW.bits())
        .mode(0o644)
        .open(path)
}

/// Creates the temporary file for replacing `path`: `path.tmp`, or, when
/// something is there already (a stale file, a planted link), `path.tmp-N`
/// under the first free N; never opens an existing file.
fn create_tmp(path: &Path) -> Result<(PathBuf, File), RecordError> {
    let mut last = None;
    for n in 0..100u32 {
        let mut tmp = path.as_os_str().to_owned();
        if n == 0 {
            tmp.push(".tmp");
        } else {
            tmp.push(format!(".tmp-{n}"));
        }
        let tmp = PathBuf::from(tmp);
        match open_new(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some((tmp, e)),
            Err(source) => {
                return Err(RecordError::Io {
                    path: tmp,
                    op: "create",
                    source,
                });
            }
        }
    }
    let (path, source) = last.unwrap_or_else(|| {
        (
            path.to_path_buf(),
            std::io::Error::from(std::io::ErrorKind::AlreadyExists),
        )
    });
    Err(RecordError::Io {
        path,
        op: "create (100 temporary names are taken)",
        source,
    })
}

/// Writes a new temporary file beside `path` (see [`create_tmp`]), fsyncs
/// it, renames it over `path`, fsyncs the folder: a reader sees the old
/// document or the new one, never half of one. On failure the temporary
/// file is removed and `path` is left as it was.
fn write_json_atomically(path: &Path, doc: &Value) -> Result<(), RecordError> {
    let io = |p: &Path, op: &'static str| {
        let p = p.to_path_buf();
        move |source| RecordError::Io {
            path: p,
            op,
            source,
        }
    };
    let mut text = serde_json::to_vec_pretty(doc).map_err(|e| RecordError::Invalid {
        path: path.to_path_buf(),
        why: e.to_string(),
    })?;
    text.push(b'\n');
    let (tmp, mut f) = create_tmp(path)?;
    let written = f
        .write_all(&text)
        .map_err(io(&tmp, "write"))
        .and_then(|()| f.sync_all().map_err(io(&tmp, "sync")));
    drop(f);
    if let Err(e) =
        written.and_then(|()| std::fs::rename(&tmp, path).map_err(io(path, "rename into place")))
    {
        // A half-written temporary file is no record: leave none behind.
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Some(dir) = path.parent() {
        // Best effort: the rename is durable once the folder is synced.
        if let Ok(d) = File::open(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        }) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A fresh, empty folder under the system's temp folder.
    fn tmpdir(name: &str) -> PathBuf {
        use std::sync::atomic::AtomicUsize;
        static N: AtomicUsize = AtomicUsize::new(0);
        let d = std::env::temp_dir().join(format!(
            "hw-bridge-record-{}-{}-{name}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn end() -> RecordEnd {
        RecordEnd {
            summary: json!({"samples": 0}),
            timing: None,
            trips: json!([]),
        }
    }

    /// The CSV of a known run equals core's `Trace::write_csv` of the same
    /// rows byte for byte, awkward values included (NaN, ±inf, −0, tiny,
    /// huge, 0.1 + 0.2).
    #[test]
    fn csv_equals_core_trace_byte_for_byte() {
        let ts = 5e-5;
        let names = ["p_term", "s"];
        let odd = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            1e-300,
            1.7976931348623157e308,
            0.1 + 0.2,
            -12.5,
            3.0,
        ];
        let n = 5000;
        let mut trace = piezolab_core::Trace::with_capacity(ts, n, &names);
        let dir = tmpdir("bytes");
        let header = csv_columns(&names);
        let (rec, mut sink) = Recorder::start(&dir, "bytes", &header, ts, json!({})).unwrap();
        for k in 0..n {
            let v = |i: usize| odd[(k * 7 + i) % odd.len()] * (k as f64 + 0.5);
            let (y_d, y, u, e) = (v(0), v(1), v(2), v(3));
            let sig = [v(4), v(5)];
            trace.y_d.push(y_d);
            trace.y.push(y);
            trace.u.push(u);
            trace.e.push(e);
            trace.signals[0].push(sig[0]);
            trace.signals[1].push(sig[1]);
            assert!(sink.push_wait(k as u64, y_d, y, u, e, &sig));
        }
        let report = rec.finish(end()).unwrap();
        let mut expected = String::new();
        trace.write_csv(&mut expected).unwrap();
        let got = std::fs::read_to_string(&report.files.csv).unwrap();
        assert!(got == expected, "CSV differs from Trace::write_csv");
        assert_eq!((report.rows_written, report.rows_dropped), (n as u64, 0));
    }

    /// A long stream through a queue that wraps many times arrives whole and
    /// in order: every line has every column, k = 0, 1, 2, … .
    #[test]
    fn rows_arrive_whole_and_in_order() {
        let ts = 1e-4;
        let dir = tmpdir("order");
        let header = csv_columns(&["a"]);
        let (rec, mut sink) = Recorder::start(&dir, "", &header, ts, Value::Null).unwrap();
        let n: u64 = 200_000;
        for k in 0..n {
            let x = k as f64;
            assert!(sink.push_wait(k, x, -x, x * 0.5, 1.0 / (x + 1.0), &[x * x]));
        }
        let report = rec.finish(end()).unwrap();
        assert_eq!(report.rows_written, n);
        let text = std::fs::read_to_string(&report.files.csv).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t_s,y_d_um,y_um,u_v,e_um,a"));
        let mut count = 0;
        for (k, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 6, "line {k}: {line}");
            assert_eq!(f[0], format!("{}", k as f64 * ts));
            assert_eq!(f[1], format!("{}", k as f64));
            count += 1;
        }
        assert_eq!(count, n);
        assert!(text.ends_with('\n'));
    }

    /// A push that finds the queue full drops the row and counts it; every
    /// row is either in the file (in increasing k) or counted, and the JSON
    /// says how many of each.
    #[test]
    fn full_queue_drops_and_counts() {
        let ts = 1e-3;
        let dir = tmpdir("drops");
        let header = csv_columns(&[]);
        let (rec, mut sink) = Recorder::start(&dir, "", &header, ts, json!({})).unwrap();
        let n: u64 = 300_000;
        let mut refused = 0;
        for k in 0..n {
            if !sink.push(k, 1.0, 2.0, 3.0, 4.0, &[]) {
                refused += 1;
            }
        }
        // Wrong number of signals: refused and counted too.
        assert!(!sink.push(n, 1.0, 2.0, 3.0, 4.0, &[5.0]));
        refused += 1;
        let report = rec.finish(end()).unwrap();
        assert_eq!(report.rows_dropped, refused);
        assert_eq!(report.rows_written + report.rows_dropped, n + 1);
        let text = std::fs::read_to_string(&report.files.csv).unwrap();
        let ks: Vec<f64> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().parse::<f64>().unwrap())
            .collect();
        assert_eq!(ks.len() as u64, report.rows_written);
        assert!(ks.windows(2).all(|w| w[0] < w[1]));
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(&report.files.json).unwrap()).unwrap();
        assert_eq!(doc["rows_dropped"], json!(refused));
        assert_eq!(doc["rows_written"], json!(report.rows_written));
    }

    /// The JSON says "running" with the meta data from the start, and is
    /// replaced by the summary at the end; no temporary file is left.
    #[test]
    fn json_running_then_finished() {
        let dir = tmpdir("json");
        let header = csv_columns(&["s"]);
        let meta = json!({"experiment": {"controller": "pid"}, "status": "ignored"});
        let (rec, mut sink) = Recorder::start(&dir, "r3", &header, 0.001, meta).unwrap();
        let files = rec.files().clone();
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(&files.json).unwrap()).unwrap();
        assert_eq!(doc["status"], "running");
        assert_eq!(doc["experiment"]["controller"], "pid");
        assert_eq!(doc["columns"], json!(header));
        assert_eq!(doc["csv"], json!(format!("{}.csv", files.name)));
        for k in 0..10 {
            sink.push_wait(k, 0.0, 0.0, 0.0, 0.0, &[1.0]);
        }
        let timing = Timing {
            rate_hz: 1000.0,
            samples: 10,
            ..Timing::default()
        };
        let report = rec
            .finish(RecordEnd {
                summary: json!({"controller": "pid", "samples": 10}),
                timing: Some(timing),
                trips: json!([{"sample": 3, "reason": "travel"}]),
            })
            .unwrap();
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(&files.json).unwrap()).unwrap();
        assert_eq!(doc["status"], "finished");
        assert_eq!(doc["experiment"]["controller"], "pid");
        assert_eq!(doc["summary"]["samples"], 10);
        assert_eq!(doc["timing"]["rate_hz"], 1000.0);
        assert_eq!(doc["trips"][0]["sample"], 3);
        assert_eq!(doc["rows_written"], 10);
        assert_eq!(doc["rows_dropped"], 0);
        assert_eq!(report.rows_written, 10);
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(files.name.contains("-r3-"), "{}", files.name);
    }

    /// Two records started at once in one folder get different names; the
    /// second one's sorts after the first.
    #[test]
    fn names_are_unique() {
        let dir = tmpdir("names");
        let header = csv_columns(&[]);
        let (a, _sa) = Recorder::start(&dir, "x", &header, 0.001, json!({})).unwrap();
        let (b, _sb) = Recorder::start(&dir, "x", &header, 0.001, json!({})).unwrap();
        assert_ne!(a.files().name, b.files().name);
        if a.files().name[..16] == b.files().name[..16] {
            assert!(a.files().name < b.files().name);
        }
        a.finish(end()).unwrap();
        b.finish(end()).unwrap();
    }

    /// A folder that cannot be created is an error naming it, not a panic;
    /// a header without the fixed columns is refused.
    #[test]
    fn errors_name_the_path() {
        let dir = tmpdir("err");
        let file = dir.join("plain-file");
        std::fs::write(&file, "x").unwrap();
        let header = csv_columns(&[]);
        let e = Recorder::start(&file.join("sub"), "", &header, 0.001, json!({}))
            .err()
            .unwrap();
        let msg = e.to_string();
        assert!(matches!(e, RecordError::Io { .. }), "{msg}");
        assert!(msg.contains("plain-file"), "{msg}");
        let e = Recorder::start(&dir, "", &["t_s".to_string()], 0.001, json!({}))
            .err()
            .unwrap();
        assert!(matches!(e, RecordError::Invalid { .. }), "{e}");
        let e = Recorder::start(&dir, "", &header, 0.0, json!({}))
            .err()
            .unwrap();
        assert!(e.to_string().contains("sample time"), "{e}");
    }

    /// A failing disk (here /dev/full: every write is ENOSPC) is reported,
    /// never blocks the producer, and every row is counted as dropped.
    #[test]
    fn failing_disk_is_reported_and_never_blocks() {
        let Ok(full) = OpenOptions::new().write(true).open("/dev/full") else {
            return; // not on this system
        };
        let (writer, mut sink, shared) =
            start_writer(full, PathBuf::from("/dev/full"), 5, 0.001, 0).unwrap();
        let n = 50_000u64;
        for k in 0..n {
            // Waits for room only while the writer drains; it drains (and
            // discards) after the failure too, so this never hangs.
            sink.push_wait(k, 0.0, 0.0, 0.0, 0.0, &[]);
        }
        shared.closing.store(true, Ordering::Release);
        let (_, e) = writer.join().unwrap().err().unwrap();
        assert!(e.to_string().contains("/dev/full"), "{e}");
        assert!(shared.error.lock().unwrap().is_some());
        assert_eq!(shared.rows_written.load(Ordering::Relaxed), 0);
        assert_eq!(shared.rows_dropped.load(Ordering::Relaxed), n);
    }

    /// The flush policy is driven by a deadline: nothing pending, no flush;
    /// pending rows are flushed once the oldest has waited the interval (or
    /// the buffer is full), not before.
    #[test]
    fn flush_policy_is_a_deadline() {
        let p = FlushPolicy {
            interval: Duration::from_millis(5),
            max_bytes: 1000,
        };
        let t0 = Instant::now();
        let ms = |n| t0 + Duration::from_millis(n);
        assert!(!p.due(ms(100), None, 0));
        assert!(!p.due(ms(4), Some(t0), 10));
        assert!(p.due(ms(5), Some(t0), 10));
        assert!(p.due(ms(1), Some(t0), 1000));
        // The deadline runs from the oldest pending row, not the last flush.
        assert!(!p.due(ms(12), Some(ms(8)), 10));
        assert!(p.due(ms(13), Some(ms(8)), 10));
        // The cadence promised in the module doc: poll + interval + poll ≤ 10 ms.
        assert!(POLL + FLUSH_INTERVAL + POLL <= Duration::from_millis(10));
    }

    /// Writes end at row ends, and a write either stays in one page of the
    /// file or is a single row; together they cover the buffer in order.
    #[test]
    fn writes_split_at_pages() {
        for (committed, len) in [
            (0u64, 37usize),
            (4000, 101),
            (4095, 9),
            (123, 4096),
            (8191, 1),
        ] {
            let mut ends = Vec::new();
            let mut at = 0;
            for i in 0..500 {
                at += len + i % 13;
                ends.push(at);
            }
            let mut next = 0;
            let mut rows = 0;
            for (start, end, n) in page_pieces(committed, &ends) {
                assert_eq!(start, next);
                assert!(ends.contains(&end));
                let (a, b) = (committed + start as u64, committed + end as u64);
                let in_one_page = b <= (a / PAGE + 1) * PAGE;
                assert!(
                    in_one_page || n == 1,
                    "{committed} {len}: [{a}, {b}) holds {n} rows"
                );
                next = end;
                rows += n;
            }
            assert_eq!((next, rows), (*ends.last().unwrap(), ends.len()));
        }
    }

    /// A symbolic link planted where the JSON's temporary file goes is
    /// never followed: its target keeps its bytes, the JSON is a regular
    /// file of its own, and no temporary file is left. (With `File::create`
    /// the document went into the link's target.)
    #[test]
    fn planted_link_at_the_temporary_file_is_not_followed() {
        use std::os::unix::fs::symlink;
        let dir = tmpdir("link");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, "precious\n").unwrap();
        let json = dir.join("x.json");
        symlink(&victim, dir.join("x.json.tmp")).unwrap();
        symlink(dir.join("nowhere"), dir.join("x.json.tmp-1")).unwrap();
        write_json_atomically(&json, &json!({"status": "running"})).unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
        assert!(
            !dir.join("nowhere").exists(),
            "a dangling link was followed"
        );
        let meta = std::fs::symlink_metadata(&json).unwrap();
        assert!(meta.file_type().is_file(), "{meta:?}");
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(doc["status"], "running");
        // The planted links are left as they were; nothing else is added.
        let mut names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(
            names,
            ["victim.txt", "x.json", "x.json.tmp", "x.json.tmp-1"]
        );
    }

    /// The same through a whole record: links planted at the names the
    /// record will take (this second's and the next) redirect nothing.
    #[test]
    fn planted_links_redirect_no_record_file() {
        use std::os::unix::fs::symlink;
        let dir = tmpdir("links");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, "precious\n").unwrap();
        let now = SystemTime::now();
        for s in 0..3 {
            let name = record_name(now + Duration::from_secs(s), "t", std::process::id());
            symlink(&victim, dir.join(format!("{name}.json.tmp"))).unwrap();
        }
        let header = csv_columns(&[]);
        let (rec, mut sink) = Recorder::start(&dir, "t", &header, 0.001, json!({})).unwrap();
        sink.push_wait(0, 1.0, 2.0, 3.0, 4.0, &[]);
        let files = rec.files().clone();
        rec.finish(end()).unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
        for f in [&files.csv, &files.json] {
            assert!(std::fs::symlink_metadata(f).unwrap().file_type().is_file());
        }
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(&files.json).unwrap()).unwrap();
        assert_eq!(doc["status"], "finished");
    }

    /// A record that cannot start (here its JSON cannot be created: a
    /// directory stands where its temporary files go) leaves no file.
    #[test]
    fn a_record_that_cannot_start_leaves_nothing() {
        let dir = tmpdir("nostart");
        let now = SystemTime::now();
        for s in 0..3 {
            let name = record_name(now + Duration::from_secs(s), "z", std::process::id());
            for n in 0..100 {
                let tmp = if n == 0 {
                    format!("{name}.json.tmp")
                } else {
                    format!("{name}.json.tmp-{n}")
                };
                std::fs::create_dir(dir.join(tmp)).unwrap();
            }
        }
        let header = csv_columns(&[]);
        let e = Recorder::start(&dir, "z", &header, 0.001, json!({}))
            .err()
            .unwrap();
        assert!(e.to_string().contains("temporary names"), "{e}");
        let csvs = std::fs::read_dir(&dir)
            .unwrap()
            .filter(|e| {
                let n = e.as_ref().unwrap().file_name();
                n.to_string_lossy().ends_with(".csv")
            })
            .count();
        assert_eq!(csvs, 0);
    }

    /// Names: UTC stamp, safe label, pid; the calendar is right.
    #[test]
    fn names_and_stamps() {
        let at = |s: u64| SystemTime::UNIX_EPOCH + Duration::from_secs(s);
        assert_eq!(utc_stamp(at(0)), "19700101T000000Z");
        assert_eq!(utc_stamp(at(951_782_400)), "20000229T000000Z");
        assert_eq!(utc_stamp(at(1_700_000_000)), "20231114T221320Z");
        assert_eq!(utc_stamp(at(1_797_318_930)), "20261215T071530Z");
        assert_eq!(
            record_name(at(0), "r3/../x y", 42),
            "19700101T000000Z-r3____x_y-42"
        );
        assert_eq!(record_name(at(0), "", 7), "19700101T000000Z-7");
    }
}
