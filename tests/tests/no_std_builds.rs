//! The core is `no_std` without `alloc`, and links for two bare-metal targets.
//!
//! The target builds need `rustup target add thumbv7em-none-eabihf aarch64-unknown-none`
//! (`.ci/run` does it); where a target is not installed the test says so and fails
//! only under CI (`CI=true`), so a developer without the targets is told, not blocked.

use std::process::Command;

fn core_sources() -> Vec<(String, String)> {
    let dir = snowline_tests::repo_root().join("core").join("src");
    let mut out = Vec::new();
    let mut stack = vec![dir];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push((
                    p.display().to_string(),
                    std::fs::read_to_string(&p).unwrap(),
                ));
            }
        }
    }
    out
}

#[test]
fn core_declares_no_std_and_never_names_alloc_or_std() {
    let lib = std::fs::read_to_string(snowline_tests::repo_root().join("core/src/lib.rs")).unwrap();
    assert!(
        lib.starts_with("#![no_std]"),
        "core/src/lib.rs must start with #![no_std]"
    );
    for (path, text) in core_sources() {
        for (i, line) in text.lines().enumerate() {
            let l = line.trim_start();
            // the unit tests too: they use `crate::test_buf`, not std's Vec
            if l.starts_with("//") {
                continue;
            }
            for bad in [
                "extern crate alloc",
                "extern crate std",
                "use alloc::",
                "use std::",
                "alloc::vec",
                "std::vec",
            ] {
                assert!(!l.contains(bad), "{path}:{}: `{bad}` in the core", i + 1);
            }
        }
    }
}

fn build_for(target: &str) {
    let installed = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .any(|l| l.trim() == target)
        })
        .unwrap_or(false);
    if !installed {
        let msg = format!("target {target} not installed: rustup target add {target}");
        assert!(std::env::var("CI").is_err(), "{msg}");
        eprintln!("skipping: {msg}");
        return;
    }
    let root = snowline_tests::repo_root();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(&root)
        .args([
            "build",
            "--release",
            "-p",
            "snowline-core",
            "--target",
            target,
        ])
        .env("CARGO_TARGET_DIR", root.join("target").join("bare-metal"))
        .output()
        .expect("run cargo");
    assert!(
        out.status.success(),
        "core does not build for {target}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn core_builds_for_cortex_m7() {
    build_for("thumbv7em-none-eabihf");
}

#[test]
fn core_builds_for_aarch64_bare_metal() {
    build_for("aarch64-unknown-none");
}
