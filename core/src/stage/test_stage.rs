//! A scripted stage for tests: it returns given readings and records the
//! inputs written to it, so a controller or the runner can be tested without
//! any plant model (the "test stage beside the simulated one" of the
//! [`Stage`] contract).

use alloc::vec::Vec;

use super::{Stage, StageError, StageInfo, StageLimits};

/// Returns `readings[k]` at sample k (the last one held past the end),
/// records every written u, and can be told to fail at a given sample.
#[derive(Clone, Debug, PartialEq)]
pub struct TestStage {
    readings: Vec<f64>,
    /// Every u written, in order, V.
    pub written: Vec<f64>,
    /// Every hit asked for: (sample, amplitude µm, duration s).
    pub hits: Vec<(usize, f64, f64)>,
    k: usize,
    info: StageInfo,
    fail: Option<(usize, StageError)>,
}

impl TestStage {
    /// A stage that reads `readings` in order, with actuator range
    /// `[u_min_v, u_max_v]`. Room for `readings.len()` writes is reserved, so
    /// a run of that length does not allocate.
    pub fn new(readings: Vec<f64>, u_min_v: f64, u_max_v: f64) -> Self {
        let n = readings.len();
        Self {
            readings,
            written: Vec::with_capacity(n),
            hits: Vec::new(),
            k: 0,
            info: StageInfo {
                name: "test",
                limits: StageLimits {
                    u_min_v,
                    u_max_v,
                    u_safe_v: u_min_v.max(0.0).min(u_max_v),
                    slew_v_per_s: f64::INFINITY,
                    y_min_um: f64::NEG_INFINITY,
                    y_max_um: f64::INFINITY,
                },
                timing: super::StageTiming::Simulated,
            },
            fail: None,
        }
    }

    /// Makes [`Stage::read`] at sample `k` (and after) return `err`.
    pub fn fail_at(mut self, k: usize, err: StageError) -> Self {
        self.fail = Some((k, err));
        self
    }

    /// The sample index of the next read.
    pub fn k(&self) -> usize {
        self.k
    }
}

impl Stage for TestStage {
    fn info(&self) -> StageInfo {
        self.info
    }

    fn read(&mut self) -> Result<f64, StageError> {
        if let Some((k, e)) = &self.fail
            && self.k >= *k
        {
            return Err(e.clone());
        }
        let y = match self.readings.get(self.k) {
            Some(y) => *y,
            None => self.readings.last().copied().unwrap_or(0.0),
        };
        Ok(y)
    }

    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        self.written.push(u_v);
        self.k += 1;
        Ok(())
    }

    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        self.hits.push((self.k, amplitude_um, duration_s));
        true
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Readings come back in order, the last one held; writes are recorded.
    #[test]
    fn scripted_readings_and_recorded_writes() {
        let mut s = TestStage::new(alloc::vec![1.0, 2.0], -1.0, 1.0);
        assert_eq!(s.read().unwrap(), 1.0);
        s.write(0.5).unwrap();
        assert_eq!(s.read().unwrap(), 2.0);
        s.write(-0.5).unwrap();
        assert_eq!(s.read().unwrap(), 2.0);
        assert_eq!(s.written, [0.5, -0.5]);
        assert_eq!(s.info().limits.u_max_v, 1.0);
    }

    /// A scripted failure is returned from its sample on.
    #[test]
    fn scripted_failure() {
        let mut s = TestStage::new(alloc::vec![0.0; 4], 0.0, 1.0).fail_at(1, StageError::Overrun);
        assert!(s.read().is_ok());
        s.write(0.0).unwrap();
        assert_eq!(s.read(), Err(StageError::Overrun));
    }
}
