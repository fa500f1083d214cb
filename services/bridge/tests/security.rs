//! What a remote bridge lets through: a peer plays the run's host over Zenoh and sends a
//! remote controller's input with every kind of defect, then one good sample. Only the good
//! one reaches the run's iceoryx2 service (which the stage reads); each bad one is refused with
//! an error naming the topic, and samples of another run are never even subscribed to.

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use wire::*;
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn envelope(incarnation: u64, kind: &str) -> Vec<u8> {
    let mut v = b"rfb1".to_vec();
    v.extend_from_slice(&incarnation.to_le_bytes());
    v.extend_from_slice(&0u64.to_le_bytes()); // send time: unknown
    v.extend_from_slice(kind.as_bytes());
    v
}

fn type_name<T: wire::iox::ZeroCopySend>() -> &'static str {
    // SAFETY: reads the static type name.
    unsafe { <T as wire::iox::ZeroCopySend>::type_name() }
}

/// A one-component mixture of `run` at tick 0 (dimension 4), as bytes on the wire.
fn mixture(run: u64, weight: f64) -> Vec<u8> {
    let mut c: Component = bytemuck::Zeroable::zeroed();
    c.weight = weight;
    c.mean[..4].copy_from_slice(&[1.0, 2.0, 0.0, 0.0]);
    for i in 0..4 {
        c.cov[i * STATE_DIM + i] = 1.0;
    }
    let h = Header::new(run, 0, 4, 1);
    let mut v = bytemuck::bytes_of(&h).to_vec();
    v.extend_from_slice(bytemuck::bytes_of(&c));
    v
}

#[test]
fn only_valid_payloads_of_the_run_reach_a_remote_stage() {
    let run = RunId::unique();
    let id = run.env_value();
    let inc: u64 = 0x00c0_ffee;
    let port = free_port();
    let scenario = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/case1_l2_near_qn.toml"
    ))
    .unwrap();
    // Declared first, dropped last: removes the run's files.
    let guard = RunGuard::new(run).unwrap();

    // The peer playing the run's host: an offer and an incarnation token, as `bridge export`.
    let mut cfg = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
        ("connect/endpoints", "[]".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
    ] {
        cfg.insert_json5(k, &v).unwrap();
    }
    let host = zenoh::open(cfg).wait().unwrap();
    let offer_key = format!("rfs/{id}/bridge/offer");
    let offer = serde_json::json!({
        "run": id, "name": "case1_l2_near_qn", "scenario": scenario,
        "stage": "controller", "monitor": false,
    })
    .to_string();
    let k = offer_key.clone();
    let _q = host
        .declare_queryable(offer_key.clone())
        .callback(move |q| {
            let _ = q.reply(k.clone(), offer.clone()).wait();
        })
        .wait()
        .unwrap();
    let _token = host
        .liveliness()
        .declare_token(format!("rfs/{id}/bridge/host/{inc:016x}"))
        .wait()
        .unwrap();

    let mut child = Command::new(env!("CARGO_BIN_EXE_bridge"))
        .args(["serve", "--connect", &format!("tcp/127.0.0.1:{port}")])
        .args(["--run", &id, "--stage", "controller"])
        .env_remove(DOMAIN_ENV)
        .env("IOX2_LOG_LEVEL", "Error")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let err = child.stderr.take().unwrap();
    let l = lines.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(err).lines().map_while(|x| x.ok()) {
            l.lock().unwrap().push(line);
        }
    });
    let text = || lines.lock().unwrap().join("\n");
    let start = Instant::now();
    while !text().contains("started the controller stage") {
        assert!(start.elapsed() < Duration::from_secs(60), "{}", text());
        std::thread::sleep(Duration::from_millis(20));
    }
    // The remote bridge's subscriptions are in place once its token is visible.
    let start = Instant::now();
    loop {
        let replies = host
            .liveliness()
            .get(format!("rfs/{id}/bridge/remote/controller/*"))
            .wait()
            .unwrap();
        if replies.recv().is_ok() {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "{}", text());
    }

    // What the stage would read: the run's mixture and step services on this host.
    let node = create_node(guard.config(), "probe").unwrap();
    let mix = open_mixture(&node, run, OpenMode::OpenOnly)
        .unwrap()
        .reader(ReaderKind::Pipeline)
        .unwrap();
    let steps = open_step(&node, run, OpenMode::OpenOnly)
        .unwrap()
        .reader(ReaderKind::Pipeline)
        .unwrap();

    let put = |key: String, payload: Vec<u8>, att: Option<Vec<u8>>| {
        let p = host
            .declare_publisher(key)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .unwrap();
        match att {
            Some(a) => p.put(payload).attachment(a).wait().unwrap(),
            None => p.put(payload).wait().unwrap(),
        }
    };
    let mix_key = format!("rfs/{id}/mixture");
    let comp = type_name::<Component>();
    // Payload, attachment, what the rejection says.
    type Case = (Vec<u8>, Option<Vec<u8>>, &'static str);
    let bad: Vec<Case> = vec![
        (mixture(run.0 ^ 1, 1.0), Some(envelope(inc, comp)), "run id"),
        (
            mixture(run.0, 1.0),
            Some(envelope(inc, type_name::<Control>())),
            "the topic carries",
        ),
        (
            mixture(run.0, 1.0)[..100].to_vec(),
            Some(envelope(inc, comp)),
            "the body has",
        ),
        (
            mixture(run.0, f64::NAN),
            Some(envelope(inc, comp)),
            "not finite",
        ),
        (mixture(run.0, 1.0), None, "without the bridge's envelope"),
        (
            mixture(run.0, 1.0),
            Some(b"garbage!!!!!!!!!!!!!!!!".to_vec()),
            "not an rfs bridge envelope",
        ),
    ];
    for (payload, att, _) in &bad {
        put(mix_key.clone(), payload.clone(), att.clone());
    }
    // A step command of another run, and of an unknown kind.
    let mut cmd = StepCommand::new(run.0 ^ 7, 0, StepKind::Step);
    put(
        format!("rfs/{id}/step"),
        bytemuck::bytes_of(&cmd).to_vec(),
        Some(envelope(inc, type_name::<StepCommand>())),
    );
    cmd.run_id = run.0;
    cmd.kind = 99;
    put(
        format!("rfs/{id}/step"),
        bytemuck::bytes_of(&cmd).to_vec(),
        Some(envelope(inc, type_name::<StepCommand>())),
    );
    // From an incarnation the remote bridge does not serve, and on another run's key: dropped.
    put(
        mix_key.clone(),
        mixture(run.0, 2.0),
        Some(envelope(inc + 1, comp)),
    );
    let other = RunId(run.0 ^ 1).env_value();
    put(
        format!("rfs/{other}/mixture"),
        mixture(run.0 ^ 1, 3.0),
        Some(envelope(inc, comp)),
    );
    // The one good sample.
    put(
        mix_key.clone(),
        mixture(run.0, 0.5),
        Some(envelope(inc, comp)),
    );

    let start = Instant::now();
    let got = loop {
        if let Some(s) = mix.try_recv(&Expect::any_tick(run.0)).unwrap() {
            break (s.user_header().run_id, s.payload()[0].weight);
        }
        assert!(start.elapsed() < Duration::from_secs(30), "{}", text());
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(got, (run.0, 0.5), "only the good sample arrives");
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        mix.try_recv_raw().unwrap().is_none(),
        "nothing else reached the mixture"
    );
    assert!(
        steps.try_recv().unwrap().is_none(),
        "no bad command reached the step topic"
    );
    let t = text();
    for (_, _, why) in &bad {
        assert!(
            t.lines()
                .any(|l| l.contains("rejected") && l.contains(&mix_key) && l.contains(why)),
            "a rejection naming {mix_key} and {why:?} in:\n{t}"
        );
    }
    assert!(
        t.contains(&format!("rejected: rfs/{id}/step: run id")),
        "{t}"
    );
    assert!(t.contains("unknown step kind 99"), "{t}");

    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let st = child.wait().unwrap();
    assert!(st.success(), "{}", text());
    drop(steps);
    drop(mix);
    drop(node);
}
