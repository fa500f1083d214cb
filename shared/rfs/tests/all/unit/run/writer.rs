use rfs::error::Result;
use rfs::run::record::AgentRecord;
use rfs::run::record::TickRecord;
use rfs::run::tables::ColumnKind;
use rfs::run::tables::{
    AGENTS, Cell, Columns, Csv, TARGETS, TICKS, TIMING, TableFormat, run_tables,
};
use rfs::run::writer::*;
use std::fs;

/// The message of an error `r` must be.
pub(crate) fn err_of<T>(r: Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

pub(crate) fn cols() -> Columns {
    Columns::of(&rfs::dynamics::double_integrator(1.0).unwrap())
}

#[test]
fn columns_are_named_after_the_model() {
    let di = cols();
    assert_eq!(di.state, ["x", "y", "vx", "vy"]);
    assert_eq!(di.control, ["ax", "ay"]);
    assert_eq!(di.position, ["x", "y"]);
    let cw = Columns::of(&rfs::dynamics::clohessy_wiltshire(0.001, 30.0).unwrap());
    assert_eq!(cw.state, ["x", "y", "z", "vx", "vy", "vz"]);
    assert_eq!(cw.control, ["ax", "ay", "az"]);
    let cv = Columns::of(&rfs::dynamics::constant_velocity(1.0).unwrap());
    assert_eq!(cv.state, ["x", "vx", "y", "vy"]);
    assert_eq!(cv.position, ["x", "y"]);
}

#[test]
fn every_format_gets_the_same_tables() {
    let t = run_tables(&cols());
    let names: Vec<&str> = t.iter().map(|s| s.name).collect();
    assert_eq!(names, ["ticks", "agents", "estimates", "targets", "timing"]);
    assert_eq!(
        t[AGENTS].column_names(),
        ["k", "t", "id", "alive", "x", "y", "vx", "vy", "ax", "ay"]
    );
    let kinds: String = t[TICKS]
        .columns
        .iter()
        .map(|(_, k)| if *k == ColumnKind::Int { 'i' } else { 'f' })
        .collect();
    assert_eq!(kinds, "iffffifififf");
    assert_eq!(t[TARGETS].column_names(), ["k", "t", "index", "x", "y"]);
    assert_eq!(t[TIMING].index("filter_ms"), Some(2));
}

#[test]
fn csv_reads_back_what_it_wrote_and_names_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("agents.csv");
    let spec = &run_tables(&cols())[AGENTS];
    let mut sink = Csv.create(&p, spec).unwrap();
    let f = Cell::Float;
    let row = [
        Cell::Int(3),
        f(0.1 + 0.2),
        Cell::Int(u64::MAX),
        Cell::Int(1),
        f(f64::NAN),
        f(f64::NEG_INFINITY),
        f(-0.0),
        f(2.5e-7),
        f(2.5),
        Cell::Missing,
    ];
    sink.write_row(&row).unwrap();
    sink.close().unwrap();
    let text = fs::read_to_string(&p).unwrap();
    assert_eq!(
        text.lines().nth(1),
        Some("3,0.30000000000000004,18446744073709551615,1,NaN,-inf,-0,0.00000025,2.5,")
    );
    let mut back = Vec::new();
    Csv.read(&p, spec, &spec.column_names(), &mut |c| {
        back.push(c.to_vec());
        Ok(())
    })
    .unwrap();
    assert_eq!(back.len(), 1);
    let bits = |c: &Cell| match c {
        Cell::Float(v) => Some(v.to_bits()),
        _ => None,
    };
    assert!(back[0].iter().zip(&row).all(|(a, b)| match (a, b) {
        (Cell::Float(_), Cell::Float(_)) => bits(a) == bits(b),
        _ => a == b,
    }));
    let e = err_of(Csv.read(&p, spec, &["k", "nope"], &mut |_| Ok(())));
    assert!(
        e.contains("no column `nope`") && e.contains("agents.csv"),
        "{e}"
    );
    fs::write(&p, format!("{}\n1,2\n", spec.column_names().join(","))).unwrap();
    let e = err_of(Csv.read(&p, spec, &["k"], &mut |_| Ok(())));
    assert!(e.contains("line 2: 2 cells"), "{e}");
}

#[test]
fn no_tick_follows_the_histories() {
    let dir = tempfile::tempdir().unwrap();
    let rec = |k: u64| TickRecord {
        k,
        t: k as f64,
        agents: vec![AgentRecord {
            id: 5,
            x: vec![1.0 + k as f64, 2.0, 3.0, 4.0],
            u: vec![0.5],
        }],
        ..Default::default()
    };
    let mut w = RunWriter::create(&dir.path().join("run"), &cols(), "").unwrap();
    w.write_tick(&rec(0)).unwrap();
    w.write_tick(&rec(1)).unwrap();
    let h = w.agent_histories(&[0, 1]).unwrap();
    assert_eq!(
        h[&5],
        (vec![0.0, 1.0], vec![vec![1.0, 2.0], vec![2.0, 2.0]])
    );
    let e = err_of(w.write_tick(&rec(2)));
    assert!(e.contains("tick 2") && e.contains("closed"), "{e}");
    assert!(err_of(w.agent_histories(&[4])).contains("position index"));
    w.finish(&serde_json::json!({})).unwrap();
    // The missing control is an empty cell.
    let agents = fs::read_to_string(dir.path().join("run/agents.csv")).unwrap();
    assert!(
        agents.lines().nth(1).unwrap().ends_with(",0.5,"),
        "{agents}"
    );
}

#[test]
fn publishes_atomically_and_cleans_up_on_failure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let rec = TickRecord {
        k: 0,
        agents: vec![AgentRecord {
            id: 0,
            x: vec![1.0, 2.0, 3.0, 4.0],
            u: vec![0.0, 0.0],
        }],
        ..Default::default()
    };
    {
        let mut w = RunWriter::create(&out, &cols(), "dt = 1").unwrap();
        w.write_tick(&rec).unwrap();
        // Dropped without finish: nothing is published, nothing is left behind.
    }
    assert!(!out.exists());
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    let mut w = RunWriter::create(&out, &cols(), "dt = 1").unwrap();
    w.write_tick(&rec).unwrap();
    w.finish(&serde_json::json!({"ok": true})).unwrap();
    // ticks.csv: per-tick scalars only, whatever the swarm; the agent is in agents.csv.
    let ticks = fs::read_to_string(out.join("ticks.csv")).unwrap();
    assert!(ticks.lines().all(|l| l.split(',').count() == 12), "{ticks}");
    let agents = fs::read_to_string(out.join("agents.csv")).unwrap();
    let lines: Vec<&str> = agents.lines().collect();
    assert_eq!(lines[0], "k,t,id,alive,x,y,vx,vy,ax,ay");
    assert!(lines[1].ends_with(",1,1,2,3,4,0,0"), "{agents}");
    // A second run replaces the first; a foreign directory is refused.
    let w = RunWriter::create(&out, &cols(), "").unwrap();
    w.finish(&serde_json::json!({"ok": 2})).unwrap();
    assert!(
        fs::read_to_string(out.join("summary.json"))
            .unwrap()
            .contains('2')
    );
    let foreign = dir.path().join("data");
    fs::create_dir(&foreign).unwrap();
    fs::write(foreign.join("precious.txt"), "x").unwrap();
    assert!(RunWriter::create(&foreign, &cols(), "").is_err());
    assert!(foreign.join("precious.txt").exists());
}
