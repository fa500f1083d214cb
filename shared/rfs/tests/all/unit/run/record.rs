use rfs::run::record::*;

#[test]
fn digest_sees_every_bit_but_not_timings() {
    let r = TickRecord {
        k: 3,
        t: 0.1,
        agents: vec![AgentRecord {
            id: 1,
            x: vec![1.0, 2.0],
            u: vec![0.5],
        }],
        ..Default::default()
    };
    let hex = |r: &TickRecord| {
        let mut d = RunDigest::default();
        d.update(r);
        d.hex()
    };
    let base = hex(&r);
    let mut t = r.clone();
    t.control_ms = 99.0;
    assert_eq!(hex(&t), base);
    let mut t = r.clone();
    t.agents[0].x[1] = f64::from_bits(2.0f64.to_bits() + 1);
    assert_ne!(hex(&t), base);
    let mut t = r;
    t.agents[0].id = 2;
    assert_ne!(hex(&t), base);
}
