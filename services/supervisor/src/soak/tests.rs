//! Unit tests of the soak's parsing, verdicts and log reading.

use super::*;

#[test]
fn durations_parse() {
    let d = |s| parse_duration(s).unwrap();
    assert_eq!(d("8s"), Duration::from_secs(8));
    assert_eq!(d("10m"), Duration::from_secs(600));
    assert_eq!(d("24h"), Duration::from_secs(86400));
    assert_eq!(d("1h30m"), Duration::from_secs(5400));
    assert_eq!(d("1.5h"), Duration::from_secs(5400));
    assert_eq!(d("250ms"), Duration::from_millis(250));
    assert_eq!(d(" 2 d "), Duration::from_secs(172800));
    for bad in ["", "10", "10 parsecs", "h", "1..2s", "1e999d"] {
        assert!(parse_duration(bad).is_err(), "{bad}");
    }
    assert!(
        parse_duration("10 parsecs")
            .unwrap_err()
            .contains("parsecs")
    );
    assert!(parse_positive_duration("0s").is_err());
    assert_eq!(human(Duration::from_secs(5400)), "1h30m");
    assert_eq!(human(Duration::from_millis(250)), "250ms");
    assert_eq!(human(Duration::from_secs(8)), "8s");
}

#[test]
fn verdicts() {
    let t: Vec<f64> = (0..100).map(f64::from).collect();
    let flat: Vec<f64> = t.iter().map(|i| 1000.0 + (i % 3.0)).collect();
    assert_eq!(trend(&t, &flat, 0.9, 3, 0.1, 10.0, true).verdict, "flat");
    let grow: Vec<f64> = t.iter().map(|i| 1000.0 + 10.0 * i).collect();
    let g = trend(&t, &grow, 0.9, 3, 0.1, 10.0, true);
    assert_eq!(g.verdict, "growing");
    assert!((g.slope - 10.0).abs() < 1e-9, "{g:?}");
    let steep: Vec<f64> = t.iter().map(|i| 1000.0 + 100.0 * i).collect();
    let fall: Vec<f64> = t.iter().map(|i| 1000.0 - 5.0 * i).collect();
    assert_eq!(trend(&t, &fall, 0.9, 3, 0.1, 0.0, false).verdict, "falling");
    assert_eq!(
        trend(&t[..5], &flat[..5], 0.9, 3, 0.1, 0.0, true).verdict,
        "too short"
    );
    let gaps: Vec<f64> = flat
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 2 == 0 { f64::NAN } else { *v })
        .collect();
    assert_eq!(trend(&t, &gaps, 0.9, 3, 0.1, 10.0, true).verdict, "flat");
    assert_eq!(
        trend(&t[..8], &steep[..8], 0.5, 2, 0.1, 10.0, true).verdict,
        "growing"
    );
}

#[test]
fn progress_lines() {
    let l = "2026-12-16T14:57:44.606247Z  INFO tick 17/81 (8.0 ticks/s)";
    assert_eq!(progress_tick(l), Some(17));
    let slow = "2026-12-18T14:13:01.732658Z  INFO tick 43/81 (4.2 s/tick, 3 min left)";
    assert_eq!(progress_tick(slow), Some(43));
    assert_eq!(progress_tick("2026-12-16T14:57:44Z  INFO running x"), None);
    assert_eq!(
        strip_log_prefix("2026Z  WARN tick 3: the plant stage exited"),
        "tick 3: the plant stage exited"
    );
}
