use rfs::dynamics::double_integrator;
use rfs::stages::plant::*;

fn plant(births: Vec<Birth>, deaths: Vec<Death>, noise: bool) -> Plant {
    let model = double_integrator(0.1).unwrap();
    let noise_chol = if noise {
        (0..16)
            .map(|i| if i % 5 == 0 { 0.1 } else { 0.0 })
            .collect()
    } else {
        vec![]
    };
    let cfg = PlantConfig {
        model,
        noise_chol,
        births,
        deaths,
        seed: 9,
    };
    Plant::new(cfg, &[vec![0.0, 0.0, 1.0, 0.0], vec![5.0, 0.0, 0.0, 0.0]]).unwrap()
}

#[test]
fn applies_controls_and_schedule() {
    let b = Birth {
        k: 2,
        count: 3,
        mean: vec![1.0, 1.0, 0.0, 0.0],
        spread_chol: vec![],
    };
    let d = Death {
        k: 3,
        ids: vec![0],
        count: 1,
    };
    let mut p = plant(vec![b], vec![d], false);
    p.step(0, &[vec![0.0, 0.0], vec![1.0, 0.0]]).unwrap();
    assert!((p.agents()[0].x[0] - 0.1).abs() < 1e-15);
    assert!((p.agents()[1].x[2] - 0.1).abs() < 1e-15);
    assert!(p.step(5, &[]).is_err(), "wrong tick");
    p.step(1, &[vec![0.0, 0.0], vec![0.0, 0.0]]).unwrap();
    assert_eq!(p.agents().len(), 5);
    assert_eq!(p.agents()[4].id, 4);
    let zero = vec![vec![0.0, 0.0]; 5];
    p.step(2, &zero).unwrap();
    assert_eq!(p.agents().len(), 3);
    assert!(p.agents().iter().all(|a| a.id != 0));
}

#[test]
fn snapshot_restore_redoes_a_tick_exactly() {
    let mut p = plant(vec![], vec![], true);
    let u = vec![vec![0.5, 0.0], vec![0.0, 0.5]];
    let snap = p.snapshot();
    p.step(0, &u).unwrap();
    let once = p.agents().to_vec();
    p.restore(snap);
    p.step(0, &u).unwrap();
    assert_eq!(p.agents(), &once[..]);
}
