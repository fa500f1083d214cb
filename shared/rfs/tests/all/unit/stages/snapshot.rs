use rfs::control::{Diagnostics, Dims, FeedbackGains, Solution, StopReason};
use rfs::lmb::{Label, LmbState};
use rfs::mixture::Mixture;
use rfs::phd::PhdState;
use rfs::stages::controller::ControllerState;
use rfs::stages::estimator::EstimatorState;
use rfs::stages::plant::{Agent, PlantState};
use rfs::stages::snapshot::*;

fn weird() -> Vec<f64> {
    vec![
        0.1,
        -0.0,
        f64::NAN,
        f64::from_bits(0x7ff8_dead_beef_0001),
        f64::MIN_POSITIVE / 3.0,
        1e300,
        f64::INFINITY,
    ]
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn plant_round_trip_is_bit_exact() {
    let s = PlantState {
        k: 17,
        agents: vec![Agent { id: 3, x: weird() }, Agent { id: 9, x: vec![] }],
        next_id: 12,
    };
    let b = encode_plant(&s);
    let back = decode_plant(&b).unwrap();
    assert_eq!(back.k, 17);
    assert_eq!(back.next_id, 12);
    assert_eq!(bits(&back.agents[0].x), bits(&s.agents[0].x));
    assert_eq!(back.agents[1], s.agents[1]);
    // Truncated and foreign blobs are refused.
    assert!(decode_plant(&b[..b.len() - 1]).is_err());
    assert!(
        decode_estimator(&b)
            .unwrap_err()
            .to_string()
            .contains("tag")
    );
    let mut long = b.clone();
    long.push(0);
    assert!(
        decode_plant(&long)
            .unwrap_err()
            .to_string()
            .contains("trailing")
    );
}

#[test]
fn estimator_round_trip_is_bit_exact() {
    assert_eq!(
        decode_estimator(&encode_estimator(&EstimatorState::Perfect)).unwrap(),
        EstimatorState::Perfect
    );
    let mut m = Mixture::new(2).unwrap();
    m.push_unchecked(
        0.3,
        &[1.0, f64::from_bits(0x3ff0_0000_0000_0001)],
        &[2.0, 0.1, 0.1, 3.0],
    );
    m.push_unchecked(1e-300, &[-0.0, 5.0], &[1.0, 0.0, 0.0, 1.0]);
    let s = EstimatorState::Phd(PhdState {
        steps: 40,
        posterior: m.clone(),
    });
    let back = decode_estimator(&encode_estimator(&s)).unwrap();
    let EstimatorState::Phd(p) = back else {
        panic!("kind")
    };
    assert_eq!(p.steps, 40);
    assert_eq!(bits(p.posterior.means()), bits(m.means()));
    assert_eq!(bits(p.posterior.weights()), bits(m.weights()));
    assert_eq!(bits(p.posterior.covs()), bits(m.covs()));
}

#[test]
fn labeled_tracks_round_trip_and_a_broken_layout_is_refused() {
    let mut density = Mixture::new(2).unwrap();
    density.push_unchecked(0.25, &[1.0, 2.0], &[2.0, 0.1, 0.1, 3.0]);
    density.push_unchecked(0.75, &[1.5, 2.0], &[2.0, 0.0, 0.0, 3.0]);
    density.push_unchecked(1.0, &[-4.0, 0.1], &[1.0, 0.0, 0.0, 1.0]);
    let st = LmbState {
        steps: 9,
        labels: vec![
            Label { birth: 0, index: 3 },
            Label {
                birth: 7,
                index: 12,
            },
        ],
        existence: vec![0.999, 0.3],
        offsets: vec![0, 2, 3],
        density,
    };
    let s = EstimatorState::Lmb(st.clone());
    assert_eq!(decode_estimator(&encode_estimator(&s)).unwrap(), s);
    let mut bad = st;
    bad.offsets = vec![0, 3, 2];
    let e = decode_estimator(&encode_estimator(&EstimatorState::Lmb(bad)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("labeled tracks"), "{e}");
}

#[test]
fn controller_round_trip_is_bit_exact() {
    assert_eq!(
        decode_controller(&encode_controller(&ControllerState::default())).unwrap(),
        ControllerState::default()
    );
    let dims = Dims {
        n: 1,
        nx: 2,
        nu: 1,
        d: 1,
        t: 2,
    };
    let sol = Solution {
        dims,
        plan: vec![0.5, f64::NAN],
        states: vec![1.0, 2.0, 3.0, 4.0, 5.0, -0.0],
        gains: Some(FeedbackGains {
            dims,
            group: 1,
            k: vec![0.25, 0.5, 0.75, 1.0],
        }),
        cost: 12.5,
        diagnostics: Diagnostics {
            iterations: 4,
            evaluations: 9,
            cost_history: weird(),
            converged: true,
            grad_norm: 1e-9,
            mu: Some(1e4),
            cholesky_restarts: 1,
            reason: StopReason::ExpectedReduction,
        },
    };
    let s = ControllerState {
        plan: Some((7, sol.clone())),
        pairing: Some(rfs::metrics::PairingState {
            d: 2,
            holders: vec![1.0, f64::NAN, -0.0, 2.5],
            spacing: 1.25,
        }),
    };
    let b = encode_controller(&s);
    let back = decode_controller(&b).unwrap();
    let (k0, got) = back.plan.unwrap();
    assert_eq!(k0, 7);
    assert_eq!(bits(&got.plan), bits(&sol.plan));
    assert_eq!(
        bits(&got.diagnostics.cost_history),
        bits(&sol.diagnostics.cost_history)
    );
    assert_eq!(got.gains, sol.gains);
    assert_eq!(got.diagnostics.reason, StopReason::ExpectedReduction);
    assert_eq!(got.dims, dims);
    // A corrupted length is refused without allocating.
    let mut bad = b.clone();
    bad[9 + 8 + 40..9 + 8 + 48].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(decode_controller(&bad).is_err());
}
