//! `piezolab-fuzz [--cases N] [--seconds S] [--target NAME] [--seed S] [--from I]`:
//! runs the in-process fuzz target (the crate's doc) and reports cases per
//! second for each target; exit status 1 at the first case that breaks the
//! contract, with its input and how to replay it.
//!
//! `cargo xtask fuzz` runs 10⁶ cases; `cargo xtask test` a slice of about a
//! minute (`--seconds 60`).

use std::process::ExitCode;

use piezolab_fuzz::{
    Config, MIX, Target, TargetStats, alloc::Counting, examples_dir, fuzz, read_seeds,
};

#[global_allocator]
static ALLOC: Counting = Counting;

fn usage() -> ExitCode {
    eprintln!(
        "usage: piezolab-fuzz [--cases N] [--seconds S] [--target run|identify|tune|analyze|autotune] [--seed S] [--from I]"
    );
    ExitCode::from(2)
}

fn table(cases: u64, secs: f64, stats: &[(Target, TargetStats)]) {
    println!(
        "piezolab-fuzz: {cases} cases in {secs:.1} s ({:.0} cases/s)",
        cases as f64 / secs.max(1e-9)
    );
    for (t, s) in stats {
        println!(
            "  {:<9} {:>8} cases {:>9.0}/s  output {:>7} refused {:>7} failed {:>5}  slowest {:>8.2} ms  peak {:>7.2} MiB",
            t.name(),
            s.cases,
            s.cases as f64 / s.seconds.max(1e-9),
            s.outputs,
            s.refused,
            s.failed,
            s.slowest_s * 1e3,
            s.peak_bytes as f64 / (1 << 20) as f64,
        );
        let mut top: Vec<(&String, &u64)> = s.refused_by.iter().collect();
        top.sort_by(|a, b| b.1.cmp(a.1));
        let top: Vec<String> = top
            .iter()
            .take(6)
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        if !top.is_empty() {
            println!("            refused most over: {}", top.join(", "));
        }
    }
}

fn main() -> ExitCode {
    let seeds = match read_seeds(&examples_dir()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("piezolab-fuzz: the examples (mutation seeds): {e}");
            return ExitCode::from(2);
        }
    };
    let mut cfg = Config {
        seed: 1,
        from: 0,
        cases: 1_000_000,
        seconds: None,
        targets: MIX.to_vec(),
        seeds,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let Some(v) = it.next() else {
            return usage();
        };
        let ok = match a.as_str() {
            "--cases" => v.parse().map(|n| cfg.cases = n).is_ok(),
            "--seconds" => v.parse().map(|s| cfg.seconds = Some(s)).is_ok(),
            "--seed" => v.parse().map(|s| cfg.seed = s).is_ok(),
            "--from" => v.parse().map(|s| cfg.from = s).is_ok(),
            "--target" => match Target::parse(v) {
                Some(t) => {
                    cfg.targets = vec![(t, 1)];
                    true
                }
                None => false,
            },
            _ => false,
        };
        if !ok {
            return usage();
        }
    }
    println!(
        "piezolab-fuzz: seed {}, cases {}..{}, {} examples as mutation seeds",
        cfg.seed,
        cfg.from,
        cfg.from.saturating_add(cfg.cases),
        cfg.seeds.len()
    );
    let start = std::time::Instant::now();
    let result = fuzz(&cfg, &mut |n, secs, stats| table(n, secs, stats));
    let secs = start.elapsed().as_secs_f64();
    match result {
        Ok(stats) => {
            let n = stats.iter().map(|s| s.1.cases).sum();
            table(n, secs, &stats);
            ExitCode::SUCCESS
        }
        Err(f) => {
            let shown = piezolab_core::error::escape_controls(&f.input);
            let shown: String = shown.chars().take(4000).collect();
            eprintln!(
                "piezolab-fuzz: case {} ({}) broke the contract: {}\n--- input ---\n{shown}\n--- replay: piezolab-fuzz --seed {} --from {} --cases 1",
                f.index,
                f.target.name(),
                f.what,
                cfg.seed,
                f.index
            );
            ExitCode::FAILURE
        }
    }
}
