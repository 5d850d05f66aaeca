//! An in-process fuzz target of `hw-bridge` (issue 13), an ordinary crate
//! on stable Rust: no libFuzzer. Each case is an input generated from the
//! experiment schema and the laws' `ParamSpec`s ([`generate`]) or a byte mutation
//! ([`mutate`]) of a seed (the repository's `examples/`, generated files), run through
//! the library functions of one subcommand ([`targets`]) and checked
//! against the contract ([`contract`]): no panic, one-line refusals naming a
//! key or a line, finite numbers wherever the output promises one, and at
//! most [`Target::time_bound_s`] and [`targets::MEMORY_BOUND`] per case.
//!
//! Cases are deterministic: case `i` of seed `s` is the same input on every
//! machine, so `piezolab-fuzz --seed s --from i --cases 1` replays it.
//! With `PIEZOLAB_FUZZ_SHOW` set in the environment, every refusal's line
//! is printed on stderr (to see what the generator gets wrong).

pub mod alloc;
pub mod contract;
pub mod generate;
pub mod mutate;
pub mod rng;
pub mod targets;

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use contract::Outcome;
use rng::Rng;
pub use targets::Target;

/// What to run.
#[derive(Clone, Debug)]
pub struct Config {
    /// The seed of every case.
    pub seed: u64,
    /// The first case's index.
    pub from: u64,
    /// How many cases at most.
    pub cases: u64,
    /// Stop after this long, s (the test command's slice).
    pub seconds: Option<f64>,
    /// The targets, each with its share of the cases.
    pub targets: Vec<(Target, u32)>,
    /// Seed texts for the mutator (the repository's `examples/`).
    pub seeds: Vec<String>,
}

/// The default mix: `run` most (it is the fastest and the widest), the
/// tuning targets least (each case is many runs).
pub const MIX: [(Target, u32); 5] = [
    (Target::Run, 800),
    (Target::Analyze, 100),
    (Target::Identify, 80),
    (Target::Tune, 12),
    (Target::Autotune, 8),
];

/// The figures of one target.
#[derive(Clone, Debug, Default)]
pub struct TargetStats {
    /// Cases run.
    pub cases: u64,
    /// Cases that printed an output.
    pub outputs: u64,
    /// Cases refused (exit status 2).
    pub refused: u64,
    /// Cases that failed otherwise (exit status 1).
    pub failed: u64,
    /// Time spent, s.
    pub seconds: f64,
    /// The slowest case, s.
    pub slowest_s: f64,
    /// The largest peak of memory held by a case, bytes.
    pub peak_bytes: usize,
    /// Refusals by the key (or `toml`/`json` line) they name.
    pub refused_by: std::collections::BTreeMap<String, u64>,
}

/// The figures of every target, in the order of [`Config::targets`].
pub type Stats = Vec<(Target, TargetStats)>;

/// A case that broke the contract.
#[derive(Clone, Debug)]
pub struct Failure {
    /// The subcommand.
    pub target: Target,
    /// The case's index (replay with `--from`).
    pub index: u64,
    /// The input.
    pub input: String,
    /// What broke.
    pub what: String,
}

/// The repository's `examples/` folder: the experiment format's examples,
/// the mutator's seeds.
pub fn examples_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("examples")
}

/// The text of every `.toml` and `.json` file in `dir`, by name; an error
/// naming the folder or file that cannot be read (the folder is part of the
/// repository: a fuzz run without its seeds would test less than it says).
pub fn read_seeds(dir: &std::path::Path) -> Result<Vec<String>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut paths: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml" || x == "json"))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display())))
        .collect()
}

static PANIC: Mutex<String> = Mutex::new(String::new());

/// Keeps a panic's message for the report instead of printing it.
fn quiet_panics() {
    std::panic::set_hook(Box::new(|info| {
        let msg = match info.payload().downcast_ref::<&str>() {
            Some(s) => (*s).to_string(),
            None => info
                .payload()
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_default(),
        };
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        if let Ok(mut p) = PANIC.lock() {
            *p = format!("{msg}{at}");
        }
    }));
}

/// One case's input: generated, or a mutated seed.
fn input(r: &mut Rng, target: Target, seeds: &[String]) -> String {
    if target == Target::Identify {
        let mut csv = generate::identify_csv(r);
        if r.chance(0.3) {
            let mut b = csv.into_bytes();
            mutate::mutate(r, &mut b, b"t_s,u_v,y_um\n0,1,2\n");
            csv = String::from_utf8_lossy(&b).into_owned();
        }
        return csv;
    }
    if seeds.is_empty() || r.chance(0.5) {
        let text = generate::experiment_text(r);
        if r.chance(0.15) {
            let mut b = text.into_bytes();
            let other = generate::experiment_text(r);
            mutate::mutate(r, &mut b, other.as_bytes());
            return String::from_utf8_lossy(&b).into_owned();
        }
        return text;
    }
    let mut b = r.pick(seeds).clone().into_bytes();
    let other = r.pick(seeds).clone();
    mutate::mutate(r, &mut b, other.as_bytes());
    String::from_utf8_lossy(&b).into_owned()
}

/// Runs one case of `target` on `text`; the contract's verdict.
fn one(target: Target, text: &str, r: &mut Rng, files: &targets::Files) -> Result<Outcome, String> {
    let base = files.dir.as_path();
    let out = match target {
        Target::Run => targets::run_case(text, base),
        Target::Identify => {
            let n = *r.pick(&[2, 2, 1, 3, 8, 0, 9]);
            let m = *r.pick(&[2, 1, 2, 3, 0]);
            targets::identify_case(text, n, m)
        }
        Target::Tune => targets::tune_case(text, base, r)?,
        Target::Analyze => targets::analyze_case(text, base, r),
        Target::Autotune => targets::autotune_case(text, base, r),
    };
    match out {
        Ok(json) => contract::check_output(&json),
        Err(e) => {
            if std::env::var_os("PIEZOLAB_FUZZ_SHOW").is_some() {
                eprintln!("{}: {}", target.name(), e.one_line());
            }
            contract::check_error(&e)
        }
    }
}

/// Runs the cases of `cfg`, calling `progress` now and then with the
/// figures so far; stops at the first case that breaks the contract.
pub fn fuzz(cfg: &Config, progress: &mut dyn FnMut(u64, f64, &Stats)) -> Result<Stats, Failure> {
    quiet_panics();
    let files = targets::Files::new().map_err(|e| Failure {
        target: Target::Run,
        index: cfg.from,
        input: String::new(),
        what: format!("cannot lay out the reference files: {e}"),
    })?;
    let mut stats: Stats = cfg
        .targets
        .iter()
        .map(|(t, _)| (*t, TargetStats::default()))
        .collect();
    let total: u32 = cfg.targets.iter().map(|t| t.1).sum::<u32>().max(1);
    let start = Instant::now();
    let mut last_report = 0.0;
    for i in cfg.from..cfg.from.saturating_add(cfg.cases) {
        let elapsed = start.elapsed().as_secs_f64();
        if cfg.seconds.is_some_and(|s| elapsed >= s) {
            break;
        }
        if elapsed - last_report >= 10.0 {
            last_report = elapsed;
            progress(i - cfg.from, elapsed, &stats);
        }
        let mut r = Rng::new(cfg.seed.wrapping_mul(0x100_0000_01B3) ^ i);
        let mut w = r.below(total as usize) as u32;
        let slot = cfg
            .targets
            .iter()
            .position(|(_, weight)| {
                if w < *weight {
                    true
                } else {
                    w -= weight;
                    false
                }
            })
            .unwrap_or(0);
        let target = cfg.targets[slot].0;
        let text = input(&mut r, target, &cfg.seeds);
        let fail = |what: String| Failure {
            target,
            index: i,
            input: text.clone(),
            what,
        };
        let base = alloc::current();
        alloc::reset_peak();
        let t0 = Instant::now();
        let verdict =
            std::panic::catch_unwind(AssertUnwindSafe(|| one(target, &text, &mut r, &files)));
        let dt = t0.elapsed().as_secs_f64();
        let peak = alloc::peak().saturating_sub(base);
        let outcome = match verdict {
            Ok(Ok(o)) => o,
            Ok(Err(what)) => return Err(fail(what)),
            Err(_) => {
                let msg = PANIC.lock().map(|p| p.clone()).unwrap_or_default();
                return Err(fail(format!("panic: {msg}")));
            }
        };
        if dt > target.time_bound_s() {
            return Err(fail(format!(
                "took {dt:.2} s, more than the {} s bound",
                target.time_bound_s()
            )));
        }
        if peak > targets::MEMORY_BOUND {
            return Err(fail(format!(
                "held {} MiB at its peak, more than the {} MiB bound",
                peak >> 20,
                targets::MEMORY_BOUND >> 20
            )));
        }
        let s = &mut stats[slot].1;
        s.cases += 1;
        s.seconds += dt;
        s.slowest_s = s.slowest_s.max(dt);
        s.peak_bytes = s.peak_bytes.max(peak);
        match outcome {
            Outcome::Output => s.outputs += 1,
            Outcome::Refused(key) => {
                s.refused += 1;
                *s.refused_by.entry(key).or_default() += 1;
            }
            Outcome::Failed => s.failed += 1,
        }
    }
    Ok(stats)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The seeds are the repository's examples, every `.toml` of them (the
    /// folder is part of the repository, so there is always at least one).
    #[test]
    fn seeds_are_the_repository_examples() {
        let dir = examples_dir();
        let seeds = read_seeds(&dir).unwrap();
        let tomls = std::fs::read_dir(&dir)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .path()
                    .extension()
                    .is_some_and(|x| x == "toml")
            })
            .count();
        assert!(tomls >= 9, "{tomls} examples in {}", dir.display());
        assert_eq!(seeds.len(), tomls);
        assert!(seeds.iter().any(|s| s.contains("kind = \"pid\"")));
    }

    /// A folder that is not there is an error naming it, not zero seeds.
    #[test]
    fn a_missing_folder_is_an_error() {
        let e = read_seeds(std::path::Path::new("no-such-folder-here")).unwrap_err();
        assert!(e.starts_with("no-such-folder-here: "), "{e}");
    }
}
