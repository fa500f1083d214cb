//! The per-tick protocol helpers shared by the supervisor and the stage processes: receiving the
//! sample of one tick (with the duplicate rule of a redone tick), and converting truth, scans,
//! controls and estimates between `rfs` types and wire records.
//!
//! # Duplicates after a restart
//! When a stage dies in the middle of tick `k`, every stage redoes tick `k` from the snapshots of
//! tick `k - 1`, so a reader may see tick `k`'s sample twice (the abandoned attempt's and the
//! redo's; bit-identical, since every stage is deterministic). A reader takes the first sample of
//! the tick it needs and drops, at the next tick, any leftover sample of the tick before it.
//! Every other tick is an error naming the topic ([`WireError::TickMismatch`]).

use rfs::stages::Agent;

use crate::convert::{Expect, validate};
use crate::error::{Result, WireError};
use crate::payload::{
    AgentState, CONTROL_DIM, Control, Header, MEAS_DIM, Measurement, Record, SCHEMA_VERSION,
    STATE_DIM,
};
use crate::service::{BulkSample, MAX_WINDOW, Reader};

/// The sample of `tick` from `reader`, validated, or `None` when it has not arrived yet.
/// Leftovers of this run are dropped: samples of earlier ticks (duplicates from a redone tick)
/// and of the ticks up to a window ahead (published by an attempt that was abandoned); any other
/// tick is an error. Readers take samples in order, and a tick's samples are published after
/// those of the ticks before it, so a current sample of a later tick is never reached while
/// looking for `tick`.
pub fn recv_tick<E: Record>(
    reader: &Reader<[E], Header>,
    run_id: u64,
    tick: u64,
) -> Result<Option<BulkSample<E>>> {
    loop {
        let Some(s) = reader.try_recv_raw()? else {
            return Ok(None);
        };
        let h = s.user_header();
        let ahead = h.tick > tick && h.tick <= tick + MAX_WINDOW as u64 + 1;
        if h.schema == SCHEMA_VERSION && h.run_id == run_id && (h.tick < tick || ahead) {
            continue;
        }
        validate(reader.name(), h, s.payload(), &Expect::tick(run_id, tick))?;
        return Ok(Some(s));
    }
}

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

/// The restore blob the supervisor sends a stage: the controls of the tick before the restored
/// one (the filter's prediction needs them; empty for other stages) and the stage's snapshot
/// (empty: the initial state).
pub fn encode_restore(prev_controls: &[f64], state: &[u8]) -> Vec<u8> {
    let mut e = rfs::stages::snapshot::Encoder::new();
    e.f64s(prev_controls);
    e.bytes(state);
    e.buf
}

/// Splits a restore blob into the previous controls and the snapshot bytes.
pub fn decode_restore(blob: &[u8]) -> rfs::Result<(Vec<f64>, &[u8])> {
    let mut d = rfs::stages::snapshot::Decoder::new("restore blob", blob);
    let controls = d.f64s()?;
    let state = d.bytes()?;
    d.finish()?;
    Ok((controls, state))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip() {
        let agents = vec![
            Agent {
                id: 4,
                x: vec![1.0, -0.0, f64::MIN_POSITIVE, 3.5],
            },
            Agent {
                id: 9,
                x: vec![0.1; 4],
            },
        ];
        let mut recs = Vec::new();
        let h = states_records(
            "truth",
            1,
            2,
            4,
            agents.iter().map(|a| (a.id, a.x.as_slice())),
            &mut recs,
        )
        .unwrap();
        let back = read_agents(&h, &recs);
        assert_eq!(back, agents);
        assert_eq!(back[0].x[1].to_bits(), (-0.0f64).to_bits());
        let big = Agent {
            id: u64::from(u32::MAX) + 1,
            x: vec![0.0; 4],
        };
        assert!(agent_record("truth", &big).is_err());

        let scan = vec![vec![1.0, 2.0], vec![3.0, 4.0]];
        let z = scan_records("scan", 2, &scan).unwrap();
        assert_eq!(read_scan(&Header::new(1, 2, 2, 2), &z), scan);
        assert!(scan_records("scan", 2, &[vec![1.0]]).is_err());

        let u = [0.5, 1.5, -2.0, 3.0];
        let h = controls_header("controls", 1, 2, 2, &u).unwrap();
        assert_eq!(h.count, 2);
        let body: Vec<Control> = (0..2).map(|i| control_record(&u, 2, i)).collect();
        assert_eq!(read_controls(&h, &body), u.to_vec());
        assert!(controls_header("controls", 1, 2, 3, &u).is_err());

        let blob = encode_restore(&[1.0, f64::NAN], &[7, 8, 9]);
        let (c, st) = decode_restore(&blob).unwrap();
        assert_eq!(c[0], 1.0);
        assert!(c[1].is_nan());
        assert_eq!(st, &[7, 8, 9]);
        assert!(decode_restore(&blob[..blob.len() - 1]).is_err());
    }
}
