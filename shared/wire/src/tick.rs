//! The per-tick protocol shared by the supervisor and the stage processes: receiving the sample
//! of one tick (with the duplicate rule of a redone tick) and the restore blob. (Conversions
//! between `rfs` types and wire records are in [`crate::convert`].)
//!
//! # Duplicates after a restart
//! When a stage dies in the middle of tick `k`, every stage redoes tick `k` from the snapshots of
//! tick `k - 1`, so a reader may see tick `k`'s sample twice (the abandoned attempt's and the
//! redo's; bit-identical, since every stage is deterministic). A reader takes the first sample of
//! the tick it needs and drops, at the next tick, any leftover sample of the tick before it.
//! Every other tick is an error naming the topic ([`WireError::TickMismatch`]).

use crate::convert::{Expect, validate};
use crate::error::Result;
use crate::payload::{Header, Record, SCHEMA_VERSION};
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
    use crate::convert::*;
    use crate::payload::*;
    use rfs::stages::Agent;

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
