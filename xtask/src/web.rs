//! The wasm build and the browser tests.
//!
//! [`build`]: the core in WebAssembly for the lab (`www/pkg/`: the first
//! module the page loads, and the full one it loads on a tool's first
//! use), the plotting library from npm (`www/vendor/`), wasm-opt when npm's
//! binaryen is present.
//! [`test`]: the wasm-bindgen tests in headless Chromium, then the end-to-end
//! tests of the lab and of the lab on a stage through `hw-bridge serve`
//! (playwright-core driving the system Chromium).

use std::path::Path;
use std::process::Command;

use crate::{cargo, ensure_chromium, ensure_npm, ensure_wasm_bindgen, root, run, target_dir};

/// `npm ci` (or `npm install` without a lock file) in `dir` when its
/// node_modules lacks `probe`.
fn ensure_node_modules(dir: &Path, probe: &str) -> Result<(), String> {
    ensure_npm()?;
    if dir.join("node_modules").join(probe).exists() {
        return Ok(());
    }
    let verb = if dir.join("package-lock.json").exists() {
        "ci"
    } else {
        "install"
    };
    run(Command::new("npm")
        .arg(verb)
        .arg("--no-audit")
        .arg("--no-fund")
        .current_dir(dir))
}

/// The cargo profile of the lab's release wasm (root Cargo.toml): the
/// release profile optimised for size, see there why.
const WASM_PROFILE: &str = "wasm-release";

/// The lab's two modules, from the one crate `piezolab-web`
/// (docs/wasm-size.md): what `www/pkg/` gets (wasm-bindgen's `--out-name`)
/// and the cargo features it is built with. The first is what the page and
/// its worker load at start; the second, every binding, on the first tool.
const MODULES: [(&str, &[&str]); 2] = [
    ("piezolab_run", &["--no-default-features"]),
    ("piezolab_web", &[]),
];

/// Builds the lab's wasm into `www/pkg/` and its plotting library into
/// `www/vendor/`: for each of [`MODULES`], cargo for wasm32 (profile
/// [`WASM_PROFILE`] in release), wasm-bindgen `--target web`, wasm-opt when
/// npm's binaryen is installed (Debian's is too old: its output does not
/// load in Chromium). Prints each `.wasm`'s size, raw and gzipped.
pub fn build(release: bool) -> Result<(), String> {
    let root = root();
    let www = root.join("www");
    ensure_node_modules(&www, "uplot")?;
    ensure_wasm_bindgen()?;
    let pkg = www.join("pkg");
    let profile = if release { WASM_PROFILE } else { "debug" };
    for (name, features) in MODULES {
        let mut c = cargo(&[
            "build",
            "-p",
            "piezolab-web",
            "--target",
            "wasm32-unknown-unknown",
        ]);
        c.args(features);
        if release {
            c.args(["--profile", WASM_PROFILE]);
        }
        run(c)?;
        // cargo keeps each feature set's build apart (target/…/deps) and
        // copies the last one built here: bind it before the next build.
        let wasm = target_dir()
            .join("wasm32-unknown-unknown")
            .join(profile)
            .join("piezolab_web.wasm");
        run(Command::new("wasm-bindgen")
            .args([
                "--target",
                "web",
                "--no-typescript",
                "--out-name",
                name,
                "--out-dir",
            ])
            .arg(&pkg)
            .arg(&wasm))?;
        let out = pkg.join(format!("{name}_bg.wasm"));
        let opt = www.join("node_modules").join(".bin").join("wasm-opt");
        if release && opt.exists() {
            let tmp = pkg.join(format!("{name}_bg.opt.wasm"));
            run(Command::new(&opt).arg("-O3").arg(&out).arg("-o").arg(&tmp))?;
            std::fs::rename(&tmp, &out).map_err(|e| format!("{}: {e}", out.display()))?;
        }
        let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
        // What a browser downloads from a server that gzips (`hw-bridge
        // serve` does): `gzip -9`'s output length, when gzip is installed.
        let gz = Command::new("gzip")
            .args(["-9", "-c"])
            .arg(&out)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| format!(", {:.0} KB gzipped", o.stdout.len() as f64 / 1024.0))
            .unwrap_or_default();
        eprintln!(
            "xtask: {} is {} bytes ({:.0} KB{gz})",
            out.display(),
            size,
            size as f64 / 1024.0
        );
    }
    let vendor = www.join("vendor");
    std::fs::create_dir_all(&vendor).map_err(|e| format!("{}: {e}", vendor.display()))?;
    for f in ["uPlot.esm.js", "uPlot.min.css"] {
        let from = www.join("node_modules/uplot/dist").join(f);
        std::fs::copy(&from, vendor.join(f)).map_err(|e| format!("{}: {e}", from.display()))?;
    }
    Ok(())
}

/// The browser tests: wasm-bindgen-test in headless Chromium (bindings,
/// stepping protocol, determinism digest; the reader and digests of the
/// first module's build too), then the end-to-end test of the
/// lab against `hw-bridge run`, then the lab on a stage through `hw-bridge
/// serve` (`tests/e2e/bridge.mjs`), the board over WebUSB (`usb.mjs`) and
/// the lab as a class uses it, with axe-core on every tab
/// (`classroom.mjs`). Expects [`build`] to have run.
pub fn test() -> Result<(), String> {
    let root = root();
    ensure_chromium()?;
    ensure_wasm_bindgen()?;
    let web_tests = [
        "test",
        "-p",
        "piezolab-web",
        "--target",
        "wasm32-unknown-unknown",
    ];
    run(cargo(&web_tests))?;
    // The first module's own build (no default features): its reader and
    // runs give the same files and digests (the tests that need no tool).
    let first_module = [
        "--no-default-features",
        "--test",
        "digest",
        "--test",
        "golden",
        "--test",
        "parse",
    ];
    run(cargo(&[&web_tests[..], &first_module[..]].concat()))?;
    run(cargo(&["build", "-p", "piezolab-hw-bridge"]))?;
    let e2e = root.join("tests").join("e2e");
    // Probed by the package added last, so a checkout that has only the
    // first installs the rest.
    ensure_node_modules(&e2e, "axe-core")?;
    for test in ["lab.mjs", "bridge.mjs", "usb.mjs", "classroom.mjs"] {
        run(Command::new("node").arg(e2e.join(test)).current_dir(&root))?;
    }
    Ok(())
}
