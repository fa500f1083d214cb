//! Soak: thousands of ticks with births, deaths and three stage kills lose or repeat no tick and
//! end with the in-process digest. The long soak (opt-in: `RFS_SOAK_TICKS=100000 cargo test
//! --workspace --release --test pipeline -- --ignored soak::`) checks resident memory and /dev/shm
//! for growth.

use std::time::Duration;

use rfs_tests::{PipelineRun, config, run_files, run_in_process, run_pipeline, ticks_column};

#[test]
fn short_soak_loses_and_repeats_no_tick() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("in_process"), tmp.path().join("pipeline"));
    let sa = run_in_process(&config("soak_small.toml"), &a, &[]);
    let kills = [
        "--kill-at",
        "plant:700",
        "--kill-at",
        "filter:1500",
        "--kill-at",
        "controller:2200",
    ];
    let sb = run_pipeline(&config("soak_small.toml"), &b, &kills);
    let ticks = ticks_column(&b);
    assert_eq!(
        ticks,
        (0..=3000).collect::<Vec<u64>>(),
        "every tick exactly once"
    );
    assert_eq!(sa["digest"], sb["digest"]);
    for st in ["plant", "filter", "controller"] {
        assert_eq!(sb["pipeline"]["restarts"][st], 1, "{st}");
    }
}

fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Resident memory (KiB) of the supervisor and of the run's stage processes (summed).
fn run_rss(sup: u32, id: &str) -> (u64, u64) {
    let mut stages = 0;
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let c = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
        if args
            .windows(2)
            .any(|w| w[0] == b"--run" && w[1] == id.as_bytes())
            && let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>()
        {
            stages += rss_kib(pid).unwrap_or(0);
        }
    }
    (rss_kib(sup).unwrap_or(0), stages)
}

fn shm_bytes(id: &str) -> u64 {
    run_files(id)
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| {
            use std::os::unix::fs::MetadataExt;
            m.blocks() * 512
        })
        .sum()
}

#[test]
#[ignore = "long soak: RFS_SOAK_TICKS=100000 (at least 10^5) and --ignored"]
fn long_soak_does_not_grow() {
    let ticks: u64 = std::env::var("RFS_SOAK_TICKS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let steps = format!("steps={ticks}");
    let run = PipelineRun::spawn(&config("soak_small.toml"), &out, &["--set", &steps]);
    let id = run.id.clone();
    let mut samples = Vec::new();
    loop {
        std::thread::sleep(Duration::from_millis(500));
        let o = rfs_tests::monitor(&["--once", "--json", "--run", &id, "--wait", "2"]);
        let Ok(v) = serde_json::from_slice::<serde_json::Value>(&o.stdout) else {
            break;
        };
        let k = v["tick"].as_u64().unwrap_or(0);
        samples.push((k, run_rss(run.pid(), &id), shm_bytes(&id)));
        let l = samples.last().unwrap();
        eprintln!(
            "tick {k}: rss supervisor {} KiB, stages {} KiB, shm {} KiB",
            l.1.0,
            l.1.1,
            l.2 / 1024
        );
        if k + 2000 >= ticks {
            break;
        }
    }
    // About 10^4 ticks a second here; allow 100 us a tick on top of the usual limit.
    let o = run.wait_for(rfs_tests::run_timeout() + Duration::from_micros(100 * ticks));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(ticks_column(&out).len() as u64, ticks + 1);
    assert!(samples.len() >= 3, "{samples:?}");
    // Compare the second sample (warmed up) with the last. The stages hold only per-tick state:
    // flat. The supervisor's run recorder (rfs::run::closed_loop::RunRecorder) keeps every
    // agent's position history and per-tick timings for the end-of-run summary: it grows by a
    // few hundred bytes per tick by design; allow 1 KiB per tick for it, and nothing else.
    let (first, last) = (&samples[1], samples.last().unwrap());
    let ticks_between = last.0 - first.0;
    assert!(
        last.1.1 <= first.1.1 + 4 * 1024,
        "stage memory grew: {first:?} -> {last:?}"
    );
    assert!(
        last.1.0 <= first.1.0 + ticks_between + 4 * 1024,
        "supervisor memory grew more than its recorder: {first:?} -> {last:?}"
    );
    assert!(
        last.2 <= first.2 + 64 * 1024,
        "/dev/shm grew: {first:?} -> {last:?}"
    );
}
