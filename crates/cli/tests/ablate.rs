//! `gsgtrack ablate` end to end on a two-configuration, two-sequence suite
//! at a tiny size: killed mid-sweep and started again it skips the
//! finished pairs and completes; its table's numbers are `gsgtrack eval`'s
//! on the same outputs; `--emit-jobs` prints exactly the unfinished pairs,
//! whose commands run and merge back; bad suites are refused naming the
//! configuration, sequence or key.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{bin, mustard, ok, tmpdir};

/// The tests' small schedule (as crates/cli/tests/track.rs), with a
/// checkpoint every 2 frames so an interrupted pair resumes.
const SMALL: &str = r#"
[config.set]
checkpoint_every = 2
# The CPU backend: byte-identical reruns (GPU atomics are not).
renderer = "cpu"
crop.size = [64, 64]
init = { gaussians = 1200, iterations = 150 }
mapping = { iterations = 40, insert_gaussians = 300 }
"#;

fn suite(dir: &Path) -> PathBuf {
    let m = mustard();
    let text = format!(
        r#"
title = "test suite"
[[sequence]]
name = "s0"
preset = "ho3d"
object = "{m}"
frames = 6
[[sequence]]
name = "s1"
preset = "ho3d"
object = "{m}"
seed = 1
frames = 6
[[config]]
name = "full"
label = "full method"
{SMALL}
[[config]]
name = "no_graph"
{SMALL}
graph.enabled = false
"#,
        m = m.display()
    );
    let p = dir.join("suite.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

const PAIRS: [(&str, &str); 4] = [
    ("full", "s0"),
    ("full", "s1"),
    ("no_graph", "s0"),
    ("no_graph", "s1"),
];

/// The table's row for `label`, split into cells.
fn row(table: &str, label: &str) -> Vec<String> {
    let line = table
        .lines()
        .find(|l| l.starts_with(&format!("| {label} |")))
        .unwrap_or_else(|| panic!("no row '{label}' in\n{table}"));
    line.trim_matches('|')
        .split('|')
        .map(|c| c.trim().to_string())
        .collect()
}

#[test]
fn sweep_resumes_after_a_kill_and_its_table_equals_eval() {
    let dir = tmpdir("ablate");
    let s = suite(&dir);
    let out = dir.join("out");
    // Start the sweep in its own process group and kill the whole group
    // (runner and its job) as soon as the first pair has finished.
    let mut child = bin()
        .args(["ablate", "--jobs", "1", "--suite"])
        .arg(&s)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let first = out.join("runs/full/s0/result.json");
    let t0 = Instant::now();
    while !first.is_file() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before its first pair finished"
        );
        assert!(t0.elapsed() < Duration::from_secs(300), "no pair finished");
        std::thread::sleep(Duration::from_millis(100));
    }
    let pid = child.id().to_string();
    ok(std::process::Command::new("kill")
        .args(["-s", "KILL", "--", &format!("-{pid}")])
        .output()
        .unwrap());
    let _ = child.wait();
    let finished = PAIRS
        .iter()
        .filter(|(c, q)| out.join(format!("runs/{c}/{q}/result.json")).is_file())
        .count();
    assert!(
        (1..4).contains(&finished),
        "{finished} pairs finished before the kill"
    );
    let before = std::fs::read(&first).unwrap();

    // Started again: the finished pairs are skipped, the rest run.
    let again = ok(bin()
        .args(["ablate", "--jobs", "2", "--suite"])
        .arg(&s)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains(&format!(
            "{finished} already finished, {} to run",
            4 - finished
        )),
        "{err}"
    );
    assert!(!err.contains("started full/s0"), "{err}");
    assert_eq!(
        std::fs::read(&first).unwrap(),
        before,
        "a finished pair was rerun"
    );
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert_eq!(
        String::from_utf8_lossy(&again.stdout).trim(),
        table.trim(),
        "stdout is the Markdown table"
    );
    for f in [
        "index.html",
        "adds_recall.png",
        "add_recall.png",
        "suite.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }

    // Every pair's numbers are `gsgtrack eval`'s on its outputs, and each row
    // is the mean of its pairs.
    let mut means: std::collections::BTreeMap<&str, Vec<[f64; 4]>> = Default::default();
    for (c, q) in PAIRS {
        let pair = out.join(format!("runs/{c}/{q}"));
        let r = json(&pair.join("result.json"));
        let e = ok(bin()
            .args(["eval", "--json", "--pred"])
            .arg(pair.join("track"))
            .arg("--gt")
            .arg(out.join("sequences").join(q))
            .arg("--model")
            .arg(mustard())
            .arg("--out")
            .arg(dir.join(format!("eval-{c}-{q}")))
            .output()
            .unwrap());
        let e: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
        assert_eq!(
            r["summary"], e,
            "{c}/{q}: the sweep's summary is not eval's"
        );
        let f = |k: &str| e[k].as_f64().unwrap();
        assert!(f("adds_auc") > 50.0, "{c}/{q}: ADD-S AUC {}", f("adds_auc"));
        means
            .entry(c)
            .or_default()
            .push([f("adds_auc"), f("add_auc"), f("psnr"), f("chamfer_cm")]);
        let label = if c == "full" { "full method" } else { c };
        let cells = row(&table, label);
        let i = if q == "s0" { 12 } else { 13 };
        assert_eq!(
            cells[i],
            format!("{:.2} / {:.2}", f("adds_auc"), f("add_auc")),
            "{c}/{q}"
        );
    }
    for (c, v) in &means {
        let label = if *c == "full" { "full method" } else { c };
        let cells = row(&table, label);
        assert_eq!(cells[1], "2/2");
        let m = |k: usize| (v[0][k] + v[1][k]) / 2.0;
        assert_eq!(cells[2], format!("{:.2}", m(0)), "{c} ADD-S");
        assert_eq!(cells[3], format!("{:.2}", m(1)), "{c} ADD");
        assert_eq!(cells[4], format!("{:.2}", m(2)), "{c} PSNR");
        assert_eq!(cells[6], format!("{:.2}", m(3)), "{c} Chamfer");
        // The pruner columns: the chain's scores pooled over both pairs,
        // none without the graph.
        let scores: Vec<Vec<gsgtrack_prune::PrunerScore>> = ["s0", "s1"]
            .iter()
            .map(|q| {
                serde_json::from_value(
                    json(&out.join(format!("runs/{c}/{q}/result.json")))["pruner_scores"].clone(),
                )
                .unwrap()
            })
            .collect();
        let chain = gsgtrack_prune::merge_scores(scores.iter().map(Vec::as_slice))
            .into_iter()
            .find(|s| s.pruner == "chain");
        let pct = |x: Option<f64>| x.map_or("-".into(), |x| format!("{:.1}", 100.0 * x));
        assert_eq!(*c == "full", chain.is_some(), "{c}: {chain:?}");
        assert_eq!(
            cells[10],
            pct(chain.as_ref().and_then(|s| s.recall())),
            "{c}"
        );
        assert_eq!(
            cells[11],
            pct(chain.as_ref().and_then(|s| s.good_lost_rate())),
            "{c}"
        );
    }

    // --emit-jobs: nothing left; with one result removed, exactly that pair,
    // whose command recreates it (the same numbers) and merges back.
    let emit = || -> Vec<String> {
        let o = ok(bin()
            .args(["ablate", "--emit-jobs", "--suite"])
            .arg(&s)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap());
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(str::to_string)
            .collect()
    };
    assert!(emit().is_empty(), "jobs emitted for a finished sweep");
    let gone = out.join("runs/no_graph/s1/result.json");
    let summary = json(&gone)["summary"].clone();
    std::fs::remove_file(&gone).unwrap();
    let lines = emit();
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(lines[0].ends_with("--only no_graph/s1"), "{}", lines[0]);
    let partial = ok(bin()
        .arg("ablate")
        .arg("--merge")
        .arg(&out)
        .output()
        .unwrap());
    let partial = String::from_utf8_lossy(&partial.stdout);
    assert_eq!(row(&partial, "no_graph")[1], "1/2");
    ok(std::process::Command::new("sh")
        .args(["-c", &lines[0]])
        .output()
        .unwrap());
    assert_eq!(
        json(&gone)["summary"],
        summary,
        "the rerun pair differs from the first run"
    );
    let merged = ok(bin()
        .arg("ablate")
        .arg("--merge")
        .arg(&out)
        .output()
        .unwrap());
    let merged = String::from_utf8_lossy(&merged.stdout);
    for label in ["full method", "no_graph"] {
        let (a, b) = (row(&merged, label), row(&table, label));
        // Every column but fps (a timing) is the same.
        assert_eq!(a[..9], b[..9], "{label}");
        assert_eq!(a[10..], b[10..], "{label}");
    }
}

fn refused(suite_text: &str, tag: &str) -> String {
    let dir = tmpdir(tag);
    let s = dir.join("suite.toml");
    std::fs::write(&s, suite_text).unwrap();
    let out = bin()
        .args(["ablate", "--suite"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!out.status.success(), "accepted:\n{suite_text}");
    assert!(
        !dir.join("out/runs").exists(),
        "a refused suite started runs"
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_suites_are_refused_naming_what_is_wrong() {
    let seq = r#"
[[sequence]]
name = "s"
preset = "ho3d"
object = "006_mustard_bottle_textured.gltf"
"#;
    let e = refused(
        &format!("{seq}[[config]]\nname = \"a\"\n[config.set.graph]\nenabeld = false\n"),
        "ablate-key",
    );
    assert!(e.contains("config 'a'") && e.contains("enabeld"), "{e}");
    let e = refused(
        &format!("{seq}[[config]]\nname = \"a\"\n[config.set.tracking]\nmethod = \"magic\"\n"),
        "ablate-variant",
    );
    assert!(e.contains("config 'a'") && e.contains("magic"), "{e}");
    let e = refused(
        &format!("{seq}[[config]]\nname = \"a\"\n[config.set.crop]\nsize = [4, 4]\n"),
        "ablate-range",
    );
    assert!(e.contains("crop.size"), "{e}");
    let e = refused(
        &format!("{seq}[[config]]\nname = \"a\"\n[[config]]\nname = \"a\"\n"),
        "ablate-dup",
    );
    assert!(e.contains("'a' is used twice"), "{e}");
    let e = refused(
        "[[sequence]]\nname = \"s\"\npreset = \"ho3d\"\nobject = \"no_such.gltf\"\n[[config]]\nname = \"a\"\n",
        "ablate-object",
    );
    assert!(
        e.contains("sequence 's'") && e.contains("no_such.gltf"),
        "{e}"
    );
    let e = refused(
        "[[sequence]]\nname = \"s\"\npath = \"missing-folder\"\n[[config]]\nname = \"a\"\n",
        "ablate-path",
    );
    assert!(
        e.contains("missing-folder") && e.contains("not a folder"),
        "{e}"
    );
    let e = refused(&format!("{seq}[[config]]\nname = \"a/b\"\n"), "ablate-name");
    assert!(e.contains("'a/b'"), "{e}");
    let e = refused(
        &format!("{seq}[[config]]\nname = \"a\"\nbase = \"missing.toml\"\n"),
        "ablate-base",
    );
    assert!(e.contains("missing.toml"), "{e}");
    let e = refused(seq, "ablate-empty");
    assert!(e.contains("at least one"), "{e}");
}

#[test]
fn shipped_suites_resolve() {
    // --emit-jobs resolves every configuration and sequence and starts
    // nothing.
    for name in ["paper_table3", "baselines"] {
        let dir = tmpdir(&format!("ablate-{name}"));
        let s = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../../configs/ablation/{name}.toml"));
        let out = ok(bin()
            .args(["ablate", "--emit-jobs", "--suite"])
            .arg(&s)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap());
        let n = String::from_utf8_lossy(&out.stdout).lines().count();
        let want = if name == "baselines" { 3 * 2 } else { 6 * 2 };
        assert_eq!(n, want, "{name}");
        assert!(!dir.join("out/runs").exists());
    }
}
