//! The core on an emulated Cortex-M7: the firmware crate
//! `hw-bridge/firmware-qemu` (outside the workspace: its own target,
//! rustflags and lock file) built in release and run under QEMU's
//! `mps2-an500` with semihosting.
//!
//! - [`golden`]: its `golden` binary runs `tests/golden/experiment.toml`
//!   (built in code) and prints its digest, which must be
//!   `tests/golden/digest.txt`: the same bits as natively and in wasm.
//! - [`laws`]: its `steps` binary runs every law's default experiment and
//!   prints the instructions per control step (QEMU `-icount`) with each
//!   run's digest, which must be `hw-bridge run`'s of the same experiment.
//! - [`stm32`]: the board firmware `hw-bridge/firmware-stm32` (its own
//!   workspace too) built in release for the NUCLEO-H743ZI2, with its
//!   flash and RAM read from the ELF's section headers. Not run: it needs
//!   the board.
//!
//! Both crates build `--locked`: their committed `Cargo.lock` is what a
//! clean clone builds, so a lock gone stale (a dependency core dropped or
//! added) fails here instead of being rewritten.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long one emulated run may take (it takes a few seconds).
const RUN_TIMEOUT: Duration = Duration::from_secs(120);

/// The QEMU firmware's folder under `hw-bridge/`.
const QEMU: &str = "firmware-qemu";
/// The NUCLEO-H743ZI2 firmware's folder under `hw-bridge/`.
const STM32: &str = "firmware-stm32";

/// A firmware crate's folder, `hw-bridge/<name>`.
fn crate_dir(name: &str) -> PathBuf {
    crate::root().join("hw-bridge").join(name)
}

/// `cargo` in the firmware crate `name`'s folder, so that its
/// `.cargo/config.toml` (target, rustflags, runner) applies.
fn cargo(name: &str, args: &[&str]) -> Command {
    let mut c = crate::cargo(args);
    c.current_dir(crate_dir(name));
    c
}

/// Debian's `qemu-system-arm`, installed if missing.
fn ensure_qemu() -> Result<(), String> {
    if let Some(v) = crate::output("qemu-system-arm", &["--version"]) {
        eprintln!("installed: {}", v.lines().next().unwrap_or_default());
        return Ok(());
    }
    crate::apt_get(&["update"])?;
    crate::apt_get(&["install", "-y", "qemu-system-arm"])
}

/// Installs QEMU, builds the firmware (release) and runs `bin` under QEMU
/// (`cargo run`: the crate's runner), echoing and returning its stdout.
/// Fails on a non-zero exit or after [`RUN_TIMEOUT`].
fn build_and_run(bin: &str) -> Result<String, String> {
    ensure_qemu()?;
    // Not a workspace member: the rustfmt step's `cargo fmt --all` does not see it.
    crate::run(cargo(QEMU, &["fmt", "--", "--check"]))?;
    crate::run(cargo(QEMU, &["build", "--release", "--locked"]))?;
    let mut cmd = cargo(
        QEMU,
        &["run", "--release", "--locked", "--quiet", "--bin", bin],
    );
    let shown = crate::shown(&cmd);
    eprintln!("$ {shown}");
    // cargo execs the runner, so the child is QEMU itself: killing it on
    // a timeout leaves nothing behind.
    // No stdin: `-nographic` would otherwise put a terminal into raw mode.
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("could not start {shown}: {e}"))?;
    let mut stdout = child.stdout.take().ok_or("no stdout pipe")?;
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        stdout.read_to_string(&mut s).map(|_| s)
    });
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if start.elapsed() > RUN_TIMEOUT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!(
                    "{shown} did not finish in {} s (killed)",
                    RUN_TIMEOUT.as_secs()
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(format!("{shown}: {e}")),
        }
    };
    let out = reader
        .join()
        .map_err(|_| "the stdout reader panicked".to_string())?
        .map_err(|e| format!("reading the output of {shown}: {e}"))?;
    eprint!("{out}");
    if !status.success() {
        return Err(format!("{shown} exited with {status}"));
    }
    eprintln!("({bin} ran in {:.1} s)", start.elapsed().as_secs_f64());
    Ok(out)
}

/// The golden digest: the first word of the first line of
/// `tests/golden/digest.txt` that is not a comment.
fn golden_digest() -> Result<String, String> {
    let path = crate::root()
        .join("tests")
        .join("golden")
        .join("digest.txt");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .and_then(|l| l.split_whitespace().next())
        .map(str::to_string)
        .ok_or_else(|| format!("{}: no digest in it", path.display()))
}

/// The step "core on Cortex-M7 under QEMU (golden digest)".
pub fn golden() -> Result<(), String> {
    let out = build_and_run("golden")?;
    let got = out
        .lines()
        .find_map(|l| l.trim().strip_prefix("digest: "))
        .map(str::trim)
        .ok_or("the firmware printed no \"digest: \" line")?;
    let want = golden_digest()?;
    if got != want {
        return Err(format!(
            "the golden experiment's digest on the emulated Cortex-M7 is {got}, \
             tests/golden/digest.txt says {want}"
        ));
    }
    eprintln!("digest {got} = tests/golden/digest.txt");
    Ok(())
}

/// One row of the `steps` table: the law, its memory N if set, the digest.
struct Row {
    kind: String,
    memory: Option<String>,
    digest: String,
}

/// The table rows of the `steps` output: `law [N=n] numbers… digest`.
fn rows(out: &str) -> Vec<Row> {
    let is_digest = |t: &str| t.len() == 16 && t.bytes().all(|b| b.is_ascii_hexdigit());
    out.lines()
        .filter_map(|l| {
            let toks: Vec<&str> = l.split_whitespace().collect();
            let digest = toks.iter().skip(1).find(|t| is_digest(t))?;
            let memory = toks
                .get(1)
                .and_then(|t| t.strip_prefix("N="))
                .map(str::to_string);
            Some(Row {
                kind: toks.first()?.to_string(),
                memory,
                digest: digest.to_string(),
            })
        })
        .collect()
}

/// `hw-bridge run FILE --json`'s digest for `[controller] kind = …`
/// (and `memory = N`), every other key at its default.
fn native_digest(bridge: &Path, dir: &Path, row: &Row) -> Result<String, String> {
    let name = match &row.memory {
        Some(n) => format!("{}-{n}.toml", row.kind),
        None => format!("{}.toml", row.kind),
    };
    let file = dir.join(name);
    let mut text = format!("[controller]\nkind = \"{}\"\n", row.kind);
    if let Some(n) = &row.memory {
        text.push_str(&format!("memory = {n}\n"));
    }
    std::fs::write(&file, text).map_err(|e| format!("{}: {e}", file.display()))?;
    let o = Command::new(bridge)
        .arg("run")
        .arg(&file)
        .arg("--json")
        .output()
        .map_err(|e| format!("could not start {}: {e}", bridge.display()))?;
    let json = String::from_utf8_lossy(&o.stdout);
    // The summary is one JSON object whose only "digest" key is the run's.
    json.split("\"digest\"")
        .nth(1)
        .and_then(|rest| rest.split('"').nth(1))
        .map(str::to_string)
        .ok_or_else(|| {
            format!(
                "hw-bridge run {} --json printed no digest (exit {}): {}",
                file.display(),
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            )
        })
}

/// The step "every law on Cortex-M7 under QEMU (digests, instructions per
/// step)": the `steps` table, and each run's digest against `hw-bridge
/// run` of the same experiment on this machine.
pub fn laws() -> Result<(), String> {
    let out = build_and_run("steps")?;
    let rows = rows(&out);
    let runs: usize = out
        .lines()
        .find_map(|l| l.trim().strip_prefix("runs: "))
        .and_then(|n| n.trim().parse().ok())
        .ok_or("the firmware printed no \"runs: \" line")?;
    if rows.is_empty() || rows.len() != runs {
        return Err(format!(
            "the firmware ran {runs} experiments but printed {} table rows",
            rows.len()
        ));
    }
    crate::run(crate::cargo(&["build", "-p", "piezolab-hw-bridge"]))?;
    let bridge = crate::target_dir().join("debug").join("hw-bridge");
    let dir = std::env::temp_dir().join(format!("piezolab-firmware-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut bad = Vec::new();
    for row in &rows {
        let native = native_digest(&bridge, &dir, row);
        let label = match &row.memory {
            Some(n) => format!("{} memory={n}", row.kind),
            None => row.kind.clone(),
        };
        match native {
            Ok(n) if n == row.digest => eprintln!("{label:<18} {n} = native"),
            Ok(n) => bad.push(format!("{label}: Cortex-M7 {}, native {n}", row.digest)),
            Err(e) => bad.push(e),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    if bad.is_empty() {
        eprintln!(
            "{} runs: the same digest on the emulated Cortex-M7 and natively",
            rows.len()
        );
        Ok(())
    } else {
        Err(format!("digests differ: {}", bad.join("; ")))
    }
}

/// The step "firmware for the NUCLEO-H743ZI2 builds": rustfmt's check and
/// a release build of `hw-bridge/firmware-stm32`, then its flash and RAM
/// from the ELF (no binutils needed).
pub fn stm32() -> Result<(), String> {
    // Not a workspace member: the rustfmt step's `cargo fmt --all` does not see it.
    crate::run(cargo(STM32, &["fmt", "--", "--check"]))?;
    crate::run(cargo(STM32, &["build", "--release", "--locked"]))?;
    // The crate's config puts its output in target/firmware-stm32; a
    // CARGO_TARGET_DIR from the environment overrides that, as for cargo.
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::root().join("target").join(STM32));
    let elf = target
        .join("thumbv7em-none-eabihf")
        .join("release")
        .join("piezolab-firmware-stm32");
    let bytes = std::fs::read(&elf).map_err(|e| {
        format!(
            "{}: {e} (the build succeeded, so the ELF should be there)",
            elf.display()
        )
    })?;
    let sections = elf_sections(&bytes).map_err(|e| format!("{}: {e}", elf.display()))?;
    let size = |names: &[&str]| -> u64 {
        sections
            .iter()
            .filter(|s| names.contains(&s.name.as_str()))
            .map(|s| s.size)
            .sum()
    };
    for s in sections.iter().filter(|s| s.alloc() && s.size > 0) {
        eprintln!("  {:<16} {:>8} B  at {:#010x}", s.name, s.size, s.addr);
    }
    // Flash holds everything loaded (.data's initial values too); RAM is
    // every writable section (the TLSF heap is a static, in .bss).
    let flash: u64 = sections
        .iter()
        .filter(|s| s.in_flash())
        .map(|s| s.size)
        .sum();
    let ram: u64 = sections
        .iter()
        .filter(|s| s.alloc() && s.writable())
        .map(|s| s.size)
        .sum();
    eprintln!(
        "flash {flash} B (.vector_table + .text + .rodata {} B, .data's image {} B) of {} KiB",
        size(&[".vector_table", ".text", ".rodata"]),
        size(&[".data"]),
        STM32_FLASH_BYTES / 1024
    );
    eprintln!(
        "RAM {ram} B of {} KiB (.data {} B, .bss {} B with the heap, .uninit {} B); \
         the stack has the remaining {} B",
        STM32_RAM_BYTES / 1024,
        size(&[".data"]),
        size(&[".bss"]),
        size(&[".uninit"]),
        STM32_RAM_BYTES.saturating_sub(ram)
    );
    if flash == 0 || flash > STM32_FLASH_BYTES || ram > STM32_RAM_BYTES {
        return Err(format!(
            "the image does not fit the STM32H743ZI: flash {flash} B of {STM32_FLASH_BYTES}, \
             RAM {ram} B of {STM32_RAM_BYTES}"
        ));
    }
    Ok(())
}

/// The STM32H743ZI's flash (both banks) and the RAM its firmware links
/// into (the 512 KiB AXI SRAM), as embassy-stm32's generated memory.x says.
const STM32_FLASH_BYTES: u64 = 2048 * 1024;
const STM32_RAM_BYTES: u64 = 512 * 1024;

/// One section header of an ELF file.
struct Section {
    name: String,
    kind: u32,
    flags: u64,
    addr: u64,
    size: u64,
}

impl Section {
    /// SHF_ALLOC: occupies memory on the target.
    fn alloc(&self) -> bool {
        self.flags & 0x2 != 0
    }
    /// SHF_WRITE: in RAM.
    fn writable(&self) -> bool {
        self.flags & 0x1 != 0
    }
    /// Loaded and with contents (not SHT_NOBITS): in the flash image.
    fn in_flash(&self) -> bool {
        self.alloc() && self.kind != 8
    }
}

/// The section headers of a 32-bit little-endian ELF file (an ARM
/// firmware), with their names.
fn elf_sections(b: &[u8]) -> Result<Vec<Section>, String> {
    let u16_at = |o: usize| -> Result<u64, String> {
        b.get(o..o + 2)
            .map(|s| u64::from(u16::from_le_bytes([s[0], s[1]])))
            .ok_or_else(|| format!("truncated ELF (offset {o})"))
    };
    let u32_at = |o: usize| -> Result<u64, String> {
        b.get(o..o + 4)
            .map(|s| u64::from(u32::from_le_bytes([s[0], s[1], s[2], s[3]])))
            .ok_or_else(|| format!("truncated ELF (offset {o})"))
    };
    if b.get(..4) != Some(b"\x7fELF".as_slice()) {
        return Err("not an ELF file".into());
    }
    // EI_CLASS 1: 32 bit; EI_DATA 1: little-endian.
    if b.get(4) != Some(&1) || b.get(5) != Some(&1) {
        return Err("not a 32-bit little-endian ELF file".into());
    }
    let shoff = u32_at(0x20)? as usize;
    let shentsize = u16_at(0x2E)? as usize;
    let shnum = u16_at(0x30)? as usize;
    let shstrndx = u16_at(0x32)? as usize;
    if shentsize < 40 || shstrndx >= shnum {
        return Err(format!(
            "bad section header table (entry size {shentsize}, {shnum} entries, names in {shstrndx})"
        ));
    }
    let header = |i: usize| shoff + i * shentsize;
    let names_at = u32_at(header(shstrndx) + 16)? as usize;
    let mut out = Vec::with_capacity(shnum);
    for i in 0..shnum {
        let h = header(i);
        let name_off = names_at + u32_at(h)? as usize;
        let name = b
            .get(name_off..)
            .and_then(|s| s.split(|&c| c == 0).next())
            .map(|s| String::from_utf8_lossy(s).into_owned())
            .ok_or_else(|| format!("section {i}: name outside the file"))?;
        out.push(Section {
            name,
            kind: u32_at(h + 4)? as u32,
            flags: u32_at(h + 8)?,
            addr: u32_at(h + 12)?,
            size: u32_at(h + 20)?,
        });
    }
    Ok(out)
}
