//! Conversions between `rfs` types and payload records, and validation of received payloads.
//!
//! Writing happens in place: [`component_of`] produces one 344-byte component at a time, which
//! [`crate::Sender::publish`] writes straight into the loaned shared-memory slot, so a 1.4 MB
//! mixture never exists on the stack or in a temporary buffer.

use rfs::Mixture;

use crate::error::{Result, WireError};
use rfs::stages::Agent;

use crate::payload::{
    AgentState, CONTROL_DIM, Component, Control, DoneReport, DoneStatus, Header, MAX_RECORDS,
    MEAS_DIM, Measurement, Record, SCHEMA_VERSION, STATE_DIM, StageId, StepCommand, StepKind,
};

/// What a receiver expects of a payload's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Expect {
    /// The run this process belongs to.
    pub run_id: u64,
    /// The tick being processed, or `None` to accept any tick (monitors).
    pub tick: Option<u64>,
}

impl Expect {
    /// Expect `tick` of `run_id`.
    pub fn tick(run_id: u64, tick: u64) -> Self {
        Self {
            run_id,
            tick: Some(tick),
        }
    }
    /// Accept any tick of `run_id`.
    pub fn any_tick(run_id: u64) -> Self {
        Self { run_id, tick: None }
    }
}

/// Checks schema, run and tick of a header (the part shared with fixed-size payloads).
pub fn check_stamp(
    topic: &str,
    schema: u32,
    run_id: u64,
    tick: u64,
    expect: &Expect,
) -> Result<()> {
    if schema != SCHEMA_VERSION {
        return Err(WireError::Schema {
            topic: topic.into(),
            expected: SCHEMA_VERSION,
            got: schema,
        });
    }
    if run_id != expect.run_id {
        return Err(WireError::RunMismatch {
            topic: topic.into(),
            expected: expect.run_id,
            got: run_id,
        });
    }
    if let Some(t) = expect.tick
        && t != tick
    {
        return Err(WireError::TickMismatch {
            topic: topic.into(),
            expected: t,
            got: tick,
        });
    }
    Ok(())
}

/// Validates a bulk payload: stamp, count against the body and [`MAX_RECORDS`], dimension
/// against the record type's range, and every used entry finite. On success the body is
/// exactly `header.count` valid records of dimension `header.dim`.
pub fn validate<R: Record>(
    topic: &str,
    header: &Header,
    body: &[R],
    expect: &Expect,
) -> Result<()> {
    check_stamp(topic, header.schema, header.run_id, header.tick, expect)?;
    let count = header.count as usize;
    let capacity = body.len().min(MAX_RECORDS);
    if count > capacity {
        return Err(WireError::CountOverCapacity {
            topic: topic.into(),
            count: count as u64,
            capacity: capacity as u64,
        });
    }
    if count < body.len() {
        return Err(WireError::CountMismatch {
            topic: topic.into(),
            count: count as u64,
            len: body.len() as u64,
        });
    }
    let (min, max) = R::DIM_RANGE;
    if !(min..=max).contains(&header.dim) {
        return Err(WireError::Dimension {
            topic: topic.into(),
            dim: header.dim,
            min,
            max,
        });
    }
    let dim = header.dim as usize;
    for (index, r) in body.iter().enumerate() {
        if let Some(field) = r.non_finite_field(dim) {
            return Err(WireError::NotFinite {
                topic: topic.into(),
                index,
                field,
            });
        }
    }
    Ok(())
}

/// Validates a received step command; returns its kind.
pub fn check_step(topic: &str, cmd: &StepCommand, expect: &Expect) -> Result<StepKind> {
    check_stamp(topic, cmd.schema, cmd.run_id, cmd.tick, expect)?;
    StepKind::from_code(cmd.kind).ok_or_else(|| WireError::InvalidValue {
        topic: topic.into(),
        what: format!("unknown step kind {}", cmd.kind),
    })
}

/// Validates a received done report; returns its stage and status.
pub fn check_done(
    topic: &str,
    report: &DoneReport,
    expect: &Expect,
) -> Result<(StageId, DoneStatus)> {
    check_stamp(topic, report.schema, report.run_id, report.tick, expect)?;
    let stage = StageId::from_code(report.stage).ok_or_else(|| WireError::InvalidValue {
        topic: topic.into(),
        what: format!("unknown stage id {}", report.stage),
    })?;
    let status = DoneStatus::from_code(report.status).ok_or_else(|| WireError::InvalidValue {
        topic: topic.into(),
        what: format!("unknown done status {}", report.status),
    })?;
    Ok((stage, status))
}

/// Component `i` of `m` as a wire record (unused entries zero). Panics never: `i` out of range
/// yields an all-zero record, which the caller avoids by iterating `0..m.len()`.
pub fn component_of(m: &Mixture, i: usize) -> Component {
    let d = m.dim();
    let mut c = Component {
        weight: 0.0,
        mean: [0.0; STATE_DIM],
        cov: [0.0; STATE_DIM * STATE_DIM],
    };
    if i >= m.len() || d > STATE_DIM {
        return c;
    }
    c.weight = m.weights()[i];
    c.mean[..d].copy_from_slice(&m.means()[i * d..(i + 1) * d]);
    let cov = &m.covs()[i * d * d..(i + 1) * d * d];
    for a in 0..d {
        c.cov[a * STATE_DIM..a * STATE_DIM + d].copy_from_slice(&cov[a * d..(a + 1) * d]);
    }
    c
}

/// The header for publishing `m` at `tick` of `run_id`.
pub fn mixture_header(m: &Mixture, run_id: u64, tick: u64) -> Header {
    Header::new(run_id, tick, m.dim(), m.len())
}

/// Validates a received mixture payload and rebuilds it into `out`, reusing its allocations
/// when the dimension is unchanged. Weights must be finite and non-negative; covariances are
/// taken as the producer's invariant (symmetric positive definite by construction in the
/// filter) and not re-factorised: use [`read_mixture_strict`] for untrusted producers.
pub fn read_mixture_into(
    topic: &str,
    header: &Header,
    body: &[Component],
    expect: &Expect,
    out: &mut Mixture,
) -> Result<()> {
    validate(topic, header, body, expect)?;
    let d = header.dim as usize;
    if out.dim() != d {
        *out = Mixture::new(d).map_err(|source| WireError::Mixture {
            topic: topic.into(),
            source,
        })?;
    } else {
        out.clear();
    }
    let mut cov = [0.0; STATE_DIM * STATE_DIM];
    for (i, c) in body.iter().enumerate() {
        if c.weight < 0.0 {
            return Err(WireError::InvalidValue {
                topic: topic.into(),
                what: format!("record {i}: weight {} is negative", c.weight),
            });
        }
        for a in 0..d {
            cov[a * d..(a + 1) * d].copy_from_slice(&c.cov[a * STATE_DIM..a * STATE_DIM + d]);
        }
        out.push_unchecked(c.weight, &c.mean[..d], &cov[..d * d]);
    }
    Ok(())
}

/// Validates a received mixture payload and rebuilds it as a new [`Mixture`].
pub fn read_mixture(
    topic: &str,
    header: &Header,
    body: &[Component],
    expect: &Expect,
) -> Result<Mixture> {
    let mut m = Mixture::new(STATE_DIM).map_err(|source| WireError::Mixture {
        topic: topic.into(),
        source,
    })?;
    read_mixture_into(topic, header, body, expect, &mut m)?;
    Ok(m)
}

/// Like [`read_mixture`], and additionally checks every covariance is symmetric positive
/// definite (a Cholesky factorisation per component, about 0.1 us each for 6-D).
pub fn read_mixture_strict(
    topic: &str,
    header: &Header,
    body: &[Component],
    expect: &Expect,
) -> Result<Mixture> {
    let fast = read_mixture(topic, header, body, expect)?;
    let d = fast.dim();
    Mixture::from_components(d, fast.weights(), fast.means(), fast.covs()).map_err(|source| {
        WireError::Mixture {
            topic: topic.into(),
            source,
        }
    })
}

// ---- Truth, scans, controls and estimates ----

fn dim_ok(topic: &str, what: &str, dim: usize, max: usize) -> Result<()> {
    if dim == 0 || dim > max {
        return Err(WireError::InvalidValue {
            topic: topic.into(),
            what: format!("{what} dimension {dim} is outside 1..={max}"),
        });
    }
    Ok(())
}

/// The wire record of a true agent (control zero: the plant publishes before it knows it).
pub fn agent_record(topic: &str, a: &Agent) -> Result<AgentState> {
    state_record(topic, a.id, &a.x)
}

fn state_record(topic: &str, id: u64, x: &[f64]) -> Result<AgentState> {
    dim_ok(topic, "state", x.len(), STATE_DIM)?;
    let id = u32::try_from(id).map_err(|_| WireError::InvalidValue {
        topic: topic.into(),
        what: format!("agent id {id} does not fit the wire's u32"),
    })?;
    let mut r = AgentState {
        id,
        alive: 1,
        ..AgentState::default()
    };
    r.x[..x.len()].copy_from_slice(x);
    Ok(r)
}

/// The header and records of a list of states (truth or estimates; estimates take their index
/// as id).
pub fn states_records<'a>(
    topic: &str,
    run_id: u64,
    tick: u64,
    nx: usize,
    states: impl ExactSizeIterator<Item = (u64, &'a [f64])>,
    out: &mut Vec<AgentState>,
) -> Result<Header> {
    dim_ok(topic, "state", nx, STATE_DIM)?;
    out.clear();
    for (id, x) in states {
        if x.len() != nx {
            return Err(WireError::InvalidValue {
                topic: topic.into(),
                what: format!("state of {} entries, expected {nx}", x.len()),
            });
        }
        out.push(state_record(topic, id, x)?);
    }
    Ok(Header::new(run_id, tick, nx, out.len()))
}

/// Agents from a validated truth sample.
pub fn read_agents(header: &Header, body: &[AgentState]) -> Vec<Agent> {
    let d = header.dim as usize;
    body.iter()
        .map(|r| Agent {
            id: u64::from(r.id),
            x: r.x[..d].to_vec(),
        })
        .collect()
}

/// Point estimates (full state) from a validated estimates sample.
pub fn read_points(header: &Header, body: &[AgentState]) -> Vec<Vec<f64>> {
    let d = header.dim as usize;
    body.iter().map(|r| r.x[..d].to_vec()).collect()
}

/// `alive` of an estimates record that carries a labeled filter's track: `u` holds the track's
/// label and existence, `[birth step, index, r]` (the labels as exact integers in `f64`).
pub const LABELED: u32 = 2;

/// Marks the estimates records `recs` (aligned with `labels` and `existence`) as a labeled
/// filter's tracks ([`LABELED`]).
pub fn label_records(
    topic: &str,
    recs: &mut [AgentState],
    labels: &[[u64; 2]],
    existence: &[f64],
) -> Result<()> {
    if labels.len() != recs.len() || existence.len() != recs.len() {
        return Err(WireError::InvalidValue {
            topic: topic.into(),
            what: format!(
                "{} labels and {} existences for {} estimates",
                labels.len(),
                existence.len(),
                recs.len()
            ),
        });
    }
    for ((r, l), e) in recs.iter_mut().zip(labels).zip(existence) {
        if l.iter().any(|&v| v >= 1 << 53) {
            return Err(WireError::InvalidValue {
                topic: topic.into(),
                what: format!("label {l:?} does not fit the wire's f64 exactly"),
            });
        }
        r.alive = LABELED;
        r.u = [l[0] as f64, l[1] as f64, *e];
    }
    Ok(())
}

/// The labels and existences of a validated estimates sample, if its records carry them.
pub fn read_labels(body: &[AgentState]) -> Option<(Vec<[u64; 2]>, Vec<f64>)> {
    if body.is_empty() || body.iter().any(|r| r.alive != LABELED) {
        return None;
    }
    Some((
        body.iter()
            .map(|r| [r.u[0] as u64, r.u[1] as u64])
            .collect(),
        body.iter().map(|r| r.u[2]).collect(),
    ))
}

/// Measurement records of a scan (`nz` entries each).
pub fn scan_records(topic: &str, nz: usize, scan: &[Vec<f64>]) -> Result<Vec<Measurement>> {
    dim_ok(topic, "measurement", nz, MEAS_DIM)?;
    scan.iter()
        .map(|z| {
            if z.len() != nz {
                return Err(WireError::InvalidValue {
                    topic: topic.into(),
                    what: format!("measurement of {} entries, expected {nz}", z.len()),
                });
            }
            let mut m = Measurement::default();
            m.z[..nz].copy_from_slice(z);
            Ok(m)
        })
        .collect()
}

/// A scan from a validated scan sample.
pub fn read_scan(header: &Header, body: &[Measurement]) -> Vec<Vec<f64>> {
    let d = header.dim as usize;
    body.iter().map(|m| m.z[..d].to_vec()).collect()
}

/// The stacked controls (`n * nu`) from a validated controls sample.
pub fn read_controls(header: &Header, body: &[Control]) -> Vec<f64> {
    let d = header.dim as usize;
    let mut out = Vec::with_capacity(body.len() * d);
    for c in body {
        out.extend_from_slice(&c.u[..d]);
    }
    out
}

/// The header of `controls` (stacked, `nu` each) for `tick`.
pub fn controls_header(
    topic: &str,
    run_id: u64,
    tick: u64,
    nu: usize,
    controls: &[f64],
) -> Result<Header> {
    dim_ok(topic, "control", nu, CONTROL_DIM)?;
    if !controls.len().is_multiple_of(nu) {
        return Err(WireError::InvalidValue {
            topic: topic.into(),
            what: format!("{} controls do not split into rows of {nu}", controls.len()),
        });
    }
    Ok(Header::new(run_id, tick, nu, controls.len() / nu))
}

/// Control record `i` of stacked controls.
pub fn control_record(controls: &[f64], nu: usize, i: usize) -> Control {
    let mut c = Control::default();
    c.u[..nu].copy_from_slice(&controls[i * nu..(i + 1) * nu]);
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::{MIXTURE_CAPACITY, Measurement};

    fn spd(d: usize, seed: f64) -> Vec<f64> {
        // A + A^T + d*I with awkward values, so bit patterns are not trivial.
        let mut c = vec![0.0; d * d];
        for a in 0..d {
            for b in 0..d {
                let v = ((a * 7 + b * 3) as f64 * 0.137 + seed).sin() * 0.1;
                c[a * d + b] += v;
                c[b * d + a] += v;
            }
            c[a * d + a] += d as f64 + seed.cos().abs();
        }
        c
    }

    fn mixture(d: usize, n: usize) -> Mixture {
        let mut m = Mixture::new(d).unwrap();
        for i in 0..n {
            let s = i as f64 * 1.618_033_988_75 + 0.1;
            let mean: Vec<f64> = (0..d).map(|k| (s * (k + 1) as f64).tan() * 1e3).collect();
            m.push(1.0 / (1.0 + s), &mean, &spd(d, s)).unwrap();
        }
        m
    }

    fn to_wire(m: &Mixture) -> (Header, Vec<Component>) {
        let h = mixture_header(m, 7, 42);
        (h, (0..m.len()).map(|i| component_of(m, i)).collect())
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn estimate_labels_round_trip_and_bad_ones_are_refused() {
        let pts = [vec![1.0, 2.0], vec![3.0, 4.0]];
        let mut recs = Vec::new();
        let states = pts
            .iter()
            .enumerate()
            .map(|(i, p)| (i as u64, p.as_slice()));
        states_records("est", 1, 2, 2, states, &mut recs).unwrap();
        assert_eq!(
            read_labels(&recs),
            None,
            "unlabeled records carry no labels"
        );
        let labels = [[0, 7], [12, 3]];
        label_records("est", &mut recs, &labels, &[0.9, 0.5]).unwrap();
        assert_eq!(read_labels(&recs), Some((labels.to_vec(), vec![0.9, 0.5])));
        let e = label_records("est", &mut recs, &labels[..1], &[0.9]).unwrap_err();
        assert!(
            e.to_string()
                .contains("1 labels and 1 existences for 2 estimates"),
            "{e}"
        );
        let e = label_records("est", &mut recs, &[[1 << 53, 0], [0, 0]], &[0.9, 0.5]).unwrap_err();
        assert!(e.to_string().contains("does not fit"), "{e}");
    }

    #[test]
    fn mixture_round_trip_is_bit_exact() {
        for d in 1..=6 {
            let m = mixture(d, 37);
            let (h, body) = to_wire(&m);
            let back = read_mixture("t", &h, &body, &Expect::tick(7, 42)).unwrap();
            assert_eq!(back.dim(), d);
            assert_eq!(bits(back.weights()), bits(m.weights()));
            assert_eq!(bits(back.means()), bits(m.means()));
            assert_eq!(bits(back.covs()), bits(m.covs()));
            let strict = read_mixture_strict("t", &h, &body, &Expect::tick(7, 42)).unwrap();
            assert_eq!(strict, m);
            // Unused entries are zero.
            assert!(body[0].mean[d..].iter().all(|&x| x == 0.0));
        }
        // Full capacity, reusing the output allocation.
        let m = mixture(6, MIXTURE_CAPACITY);
        let (h, body) = to_wire(&m);
        let mut out = Mixture::new(6).unwrap();
        read_mixture_into("t", &h, &body, &Expect::any_tick(7), &mut out).unwrap();
        assert_eq!(bits(out.covs()), bits(m.covs()));
    }

    #[test]
    fn each_bad_case_is_named() {
        let m = mixture(6, 3);
        let (h, body) = to_wire(&m);
        let ok = Expect::tick(7, 42);
        let e = read_mixture("rfs/x/mixture", &h, &body, &Expect::tick(7, 43)).unwrap_err();
        assert!(matches!(
            e,
            WireError::TickMismatch {
                expected: 43,
                got: 42,
                ..
            }
        ));
        assert!(e.to_string().contains("rfs/x/mixture"), "{e}");

        let e = read_mixture("t", &h, &body, &Expect::tick(8, 42)).unwrap_err();
        assert!(matches!(e, WireError::RunMismatch { .. }), "{e}");

        let mut bad = h;
        bad.schema = SCHEMA_VERSION + 1;
        assert!(matches!(
            read_mixture("t", &bad, &body, &ok),
            Err(WireError::Schema { got, .. }) if got == SCHEMA_VERSION + 1
        ));

        let mut bad = h;
        bad.count = 4;
        let e = read_mixture("t", &bad, &body, &ok).unwrap_err();
        assert!(
            matches!(
                e,
                WireError::CountOverCapacity {
                    count: 4,
                    capacity: 3,
                    ..
                }
            ),
            "{e}"
        );
        bad.count = 2;
        assert!(matches!(
            read_mixture("t", &bad, &body, &ok),
            Err(WireError::CountMismatch { .. })
        ));

        for dim in [0, 7, u32::MAX] {
            let mut bad = h;
            bad.dim = dim;
            let e = read_mixture("t", &bad, &body, &ok).unwrap_err();
            assert!(matches!(e, WireError::Dimension { .. }), "{e}");
        }

        for (field, poke) in [
            (
                "weight",
                (|c: &mut Component| c.weight = f64::NAN) as fn(&mut Component),
            ),
            ("mean", |c| c.mean[5] = f64::INFINITY),
            ("cov", |c| c.cov[35] = f64::NAN),
        ] {
            let mut b = body.clone();
            poke(&mut b[2]);
            let e = read_mixture("t", &h, &b, &ok).unwrap_err();
            assert_eq!(
                e,
                WireError::NotFinite {
                    topic: "t".into(),
                    index: 2,
                    field
                }
            );
        }
        // NaN outside the used block (dim 2) is ignored: it is not part of the mixture.
        let m2 = mixture(2, 1);
        let (h2, mut b2) = to_wire(&m2);
        b2[0].cov[35] = f64::NAN;
        assert!(read_mixture("t", &h2, &b2, &ok).is_ok());

        let mut b = body.clone();
        b[1].weight = -1.0;
        assert!(matches!(
            read_mixture("t", &h, &b, &ok),
            Err(WireError::InvalidValue { .. })
        ));

        let mut b = body.clone();
        b[0].cov[1] = 100.0; // not symmetric positive definite
        assert!(read_mixture("t", &h, &b, &ok).is_ok());
        assert!(matches!(
            read_mixture_strict("t", &h, &b, &ok),
            Err(WireError::Mixture { .. })
        ));
    }

    #[test]
    fn measurements_validate() {
        let h = Header::new(1, 5, 3, 2);
        let mut z = vec![Measurement { z: [1.0, 2.0, 3.0] }; 2];
        assert!(validate("scan", &h, &z, &Expect::tick(1, 5)).is_ok());
        z[1].z[2] = f64::NAN;
        assert!(validate("scan", &h, &z, &Expect::tick(1, 5)).is_err());
        z[1].z[2] = 0.0;
        let mut h4 = h;
        h4.dim = 4;
        assert!(matches!(
            validate("scan", &h4, &z, &Expect::any_tick(1)),
            Err(WireError::Dimension { dim: 4, .. })
        ));
    }

    #[test]
    fn commands_and_reports_validate() {
        let ok = Expect::tick(3, 9);
        let c = StepCommand::new(3, 9, StepKind::Snapshot);
        assert_eq!(check_step("step", &c, &ok), Ok(StepKind::Snapshot));
        let mut bad = c;
        bad.kind = 77;
        assert!(
            check_step("step", &bad, &ok)
                .unwrap_err()
                .to_string()
                .contains("unknown step kind 77")
        );
        assert!(matches!(
            check_step("step", &c, &Expect::tick(3, 10)),
            Err(WireError::TickMismatch { .. })
        ));
        let r = DoneReport::new(3, 9, StageId::Filter, DoneStatus::Ok);
        assert_eq!(
            check_done("done", &r, &ok),
            Ok((StageId::Filter, DoneStatus::Ok))
        );
        let mut bad = r;
        bad.stage = 12;
        assert!(check_done("done", &bad, &ok).is_err());
        let mut bad = r;
        bad.status = 5;
        assert!(check_done("done", &bad, &ok).is_err());
    }
}
