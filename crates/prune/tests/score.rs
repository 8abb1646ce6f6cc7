//! Pruner precision and recall on a hand-made log of labelled edges.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_prune::{EdgeRecord, PairKind, PrunerScore, Verdict, merge_scores, score_pruners};

fn verdict(pruner: &str, keep: bool) -> Verdict {
    Verdict {
        pruner: pruner.into(),
        keep,
        score: 0.0,
        threshold: 0.0,
        reason: String::new(),
    }
}

/// An edge judged by a short-circuit chain: the verdicts up to the first
/// drop.
fn record(injected: Option<PairKind>, verdicts: &[(&str, bool)]) -> EdgeRecord {
    let verdicts: Vec<Verdict> = verdicts.iter().map(|&(p, k)| verdict(p, k)).collect();
    EdgeRecord {
        current: 9,
        u: 3,
        v: 9,
        keep: verdicts.iter().all(|v| v.keep),
        verdicts,
        injected,
        depth_fit: None,
    }
}

fn log() -> Vec<EdgeRecord> {
    use PairKind::*;
    vec![
        // Garbage: caught by Chamfer.
        record(Some(Garbage), &[("confidence", true), ("chamfer", false)]),
        // Garbage: missed by all three.
        record(
            Some(Garbage),
            &[("confidence", true), ("chamfer", true), ("pose", true)],
        ),
        // Flip: caught by pose consistency.
        record(
            Some(Flip),
            &[("confidence", true), ("chamfer", true), ("pose", false)],
        ),
        // Good pairs: one lost to the confidence pruner, three kept.
        record(Some(Good), &[("confidence", false)]),
        record(
            Some(Good),
            &[("confidence", true), ("chamfer", true), ("pose", true)],
        ),
        record(
            Some(Good),
            &[("confidence", true), ("chamfer", true), ("pose", true)],
        ),
        record(
            Some(Good),
            &[("confidence", true), ("chamfer", true), ("pose", true)],
        ),
        // A real network's pair: no label, not scored.
        record(None, &[("confidence", false)]),
    ]
}

fn row<'a>(rows: &'a [PrunerScore], name: &str) -> &'a PrunerScore {
    rows.iter().find(|r| r.pruner == name).unwrap()
}

#[test]
fn each_pruner_and_the_chain_are_scored_on_what_they_judged() {
    let rows = score_pruners(&log());
    let names: Vec<&str> = rows.iter().map(|r| r.pruner.as_str()).collect();
    assert_eq!(names, ["confidence", "chamfer", "pose", "chain"]);

    let chain = row(&rows, "chain");
    assert_eq!(
        (chain.judged, chain.failures(), chain.caught()),
        (7, 3, 2),
        "{chain:?}"
    );
    assert_eq!((chain.garbage, chain.garbage_caught), (2, 1));
    assert_eq!((chain.flip, chain.flip_caught), (1, 1));
    assert_eq!((chain.good, chain.good_lost), (4, 1));
    assert_eq!(chain.recall(), Some(2.0 / 3.0));
    assert_eq!(chain.good_lost_rate(), Some(0.25));
    assert_eq!(chain.precision(), Some(2.0 / 3.0));

    // The confidence pruner judged every labelled edge and dropped one good
    // pair: no failure caught, precision 0.
    let c = row(&rows, "confidence");
    assert_eq!((c.judged, c.caught(), c.good_lost), (7, 0, 1));
    assert_eq!(c.recall(), Some(0.0));
    assert_eq!(c.precision(), Some(0.0));
    // Chamfer judged what confidence kept (6), caught one garbage pair.
    let ch = row(&rows, "chamfer");
    assert_eq!((ch.judged, ch.garbage, ch.garbage_caught), (6, 2, 1));
    assert_eq!(ch.precision(), Some(1.0));
    // Pose consistency judged 5: one garbage (missed), one flip (caught).
    let p = row(&rows, "pose");
    assert_eq!((p.judged, p.failures(), p.flip_caught), (5, 2, 1));
    assert_eq!(p.recall(), Some(0.5));
    assert_eq!(p.good_lost_rate(), Some(0.0));
}

#[test]
fn unlabelled_logs_score_nothing_and_merging_sums_the_counts() {
    assert!(score_pruners(&[record(None, &[("confidence", true)])]).is_empty());
    let one = score_pruners(&log());
    let two = merge_scores([one.as_slice(), one.as_slice()]);
    assert_eq!(two.len(), one.len());
    assert_eq!(two.last().unwrap().pruner, "chain");
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.pruner, b.pruner);
        assert_eq!(2 * a.judged, b.judged);
        assert_eq!(2 * a.caught(), b.caught());
        assert_eq!(2 * a.good_lost, b.good_lost);
        assert_eq!(a.recall(), b.recall());
    }
    // A run whose chain has another pruner first still ends with the chain.
    let other = score_pruners(&[record(Some(PairKind::Garbage), &[("new", false)])]);
    let merged = merge_scores([other.as_slice(), one.as_slice()]);
    let names: Vec<&str> = merged.iter().map(|r| r.pruner.as_str()).collect();
    assert_eq!(names, ["new", "confidence", "chamfer", "pose", "chain"]);
    assert_eq!(merged.last().unwrap().judged, 8);
}

#[test]
fn the_depth_fit_round_trips_and_older_logs_without_it_still_read() {
    let mut r = record(None, &[("confidence", true)]);
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"depth_fit\":null"), "{json}");
    assert_eq!(serde_json::from_str::<EdgeRecord>(&json).unwrap(), r);
    // A log written before the field existed.
    let older = json.replace(",\"depth_fit\":null", "");
    assert!(!older.contains("depth_fit"), "{older}");
    assert_eq!(serde_json::from_str::<EdgeRecord>(&older).unwrap(), r);
    r.depth_fit = Some(1.0625);
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"depth_fit\":1.0625"), "{json}");
    assert_eq!(serde_json::from_str::<EdgeRecord>(&json).unwrap(), r);
}
