//! End-to-end: `snowline config` and `snowline demo`.

mod common;

use common::*;

#[test]
fn print_default_lists_every_core_parameter_and_reads_back() {
    let o = run(&["config", "--print-default"]);
    assert!(o.status.success());
    let t = String::from_utf8(o.stdout).unwrap();
    for (section, fields) in snowline_core::Params::SECTIONS {
        assert!(t.contains(&format!("[{section}]")), "{section}");
        for f in *fields {
            assert!(
                t.contains(&format!("# {}", f.doc)),
                "comment for {}",
                f.name
            );
            assert!(
                t.contains(&format!("\n{} = ", f.name)),
                "{section}.{}",
                f.name
            );
        }
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("c.toml");
    std::fs::write(&p, &t).unwrap();
    let o = run(&["config", "--check", p.to_str().unwrap(), "--set", "seed=5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let back = String::from_utf8(o.stdout).unwrap();
    assert!(back.contains("seed = 5"));
    // a file that is the defaults with one change runs
    let fx = Fixture::new(3);
    std::fs::write(&p, t.replace("gamma_track = 0.4", "gamma_track = 0.6")).unwrap();
    let out = fx.path("out");
    let o = run(&[
        "run",
        &fx.s("frames"),
        "--out",
        out.to_str().unwrap(),
        "--config",
        p.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&out)["config"]["track"]["gamma_track"], 0.6);
}

#[test]
fn config_without_an_action_says_what_to_do() {
    let o = run(&["config"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--print-default"));
}

#[test]
fn demo_runs_a_clip_and_says_where_everything_went() {
    let fx = Fixture::new(12);
    // the bar's top and bottom edges on the annotated frames 0 and 10
    std::fs::write(
        fx.path("truth.csv"),
        "frame,x1,y1,x2,y2\n0,8,23.5,55,23.5\n0,55,35.5,8,35.5\n10,18,23.5,65,23.5\n10,65,35.5,18,35.5\n",
    )
    .unwrap();
    let out = fx.path("demo-out");
    let o = snowline()
        .args([
            "demo",
            "--clip",
            fx.dir.path().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout} {}", stderr(&o));
    assert!(stdout.contains("12 frames"), "{stdout}");
    assert!(stdout.contains(out.to_str().unwrap()), "{stdout}");
    assert!(stdout.contains("overlay"), "{stdout}");
    assert!(stdout.contains("of 4 truth lines"), "{stdout}");
    assert!(stdout.contains("\"fp_rate\""), "{stdout}");
    check_outputs(&out, 12, 96.0, 72.0);
    assert_eq!(summary(&out)["background_frames"], 6);
}

#[test]
fn demo_without_its_clip_says_where_it_looked() {
    let d = tempfile::tempdir().unwrap();
    let o = snowline()
        .current_dir(d.path())
        .args(["demo", "--clip", "missing-clip"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("demo clip is missing") && e.contains("missing-clip/frames"),
        "{e}"
    );
}

#[test]
fn bundled_demo_runs_when_the_fixture_is_present() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    if !root.join("fixtures/demo/frames").is_dir() {
        eprintln!("note: bundled_demo_runs_when_the_fixture_is_present skipped: fixtures/demo not there yet");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let o = snowline()
        .current_dir(&root)
        .args([
            "demo",
            "-q",
            "--out",
            d.path().join("demo").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}
