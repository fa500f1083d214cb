//! Per-tick records: what both the in-process loop and the pipeline produce, and what the run
//! directory and the digest are made of.

use sha2::{Digest, Sha256};

/// One true agent at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentRecord {
    /// Stable agent id.
    pub id: u64,
    /// Full state at the tick.
    pub x: Vec<f64>,
    /// Control applied from this tick to the next.
    pub u: Vec<f64>,
}

/// Everything recorded for one tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TickRecord {
    /// Tick index.
    pub k: u64,
    /// Time, s (`k * dt`).
    pub t: f64,
    /// Distance between the (estimated) swarm and the desired mixture at this tick.
    pub cost: f64,
    /// Control effort `sum_i u_i^T R u_i` over the estimated components.
    pub control_effort: f64,
    /// Euclidean norm of the stacked controls.
    pub control_norm: f64,
    /// True agents alive at this tick.
    pub agents: Vec<AgentRecord>,
    /// Expected cardinality of the estimate (sum of weights).
    pub expected_count: f64,
    /// Extracted estimates (full state each).
    pub estimates: Vec<Vec<f64>>,
    /// The labeled filter: each estimate's track label `[birth step, index]` (empty otherwise).
    pub labels: Vec<[u64; 2]>,
    /// The labeled filter: each estimate's existence probability (empty otherwise).
    pub existence: Vec<f64>,
    /// The variance of the filter's cardinality: the GM-PHD's is Poisson (its expected count),
    /// the labeled filter's `sum r (1 - r)` (not part of the digest: it follows from the state).
    pub cardinality_var: f64,
    /// Desired target points at this tick (positions; not part of the digest: they follow from the
    /// scenario).
    pub targets: Vec<Vec<f64>>,
    /// OSPA between the true and the estimated positions (NaN when not tracking).
    pub ospa: f64,
    /// Solver iterations of the controller at this tick.
    pub iterations: u64,
    /// Wall time of the control step, ms (not part of the digest).
    pub control_ms: f64,
    /// Wall time of the filter step, ms (not part of the digest).
    pub filter_ms: f64,
    /// Agents (components) the safety filter braked at this tick (in the digest through the
    /// controls they apply).
    pub braked: u64,
    /// Closest pair of true agents at this tick, m; filled in by the recorder (not part of the
    /// digest: it follows from the agents).
    pub min_separation: f64,
    /// Closest approach of true agents during the step to the next tick, m (NaN at the last);
    /// filled in by the recorder.
    pub min_separation_between: f64,
}

/// A running SHA-256 over the tick records' bit patterns, in tick order.
#[derive(Debug, Clone, Default)]
pub struct RunDigest {
    hasher: Sha256,
}

impl RunDigest {
    /// Adds one tick. Timings are excluded: the digest is a function of the numbers only.
    pub fn update(&mut self, r: &TickRecord) {
        let h = &mut self.hasher;
        h.update(r.k.to_le_bytes());
        for v in [
            r.t,
            r.cost,
            r.control_effort,
            r.control_norm,
            r.expected_count,
            r.ospa,
        ] {
            h.update(v.to_bits().to_le_bytes());
        }
        h.update(r.iterations.to_le_bytes());
        h.update((r.agents.len() as u64).to_le_bytes());
        for a in &r.agents {
            h.update(a.id.to_le_bytes());
            a.x.iter()
                .chain(&a.u)
                .for_each(|v| h.update(v.to_bits().to_le_bytes()));
        }
        h.update((r.estimates.len() as u64).to_le_bytes());
        for e in &r.estimates {
            e.iter().for_each(|v| h.update(v.to_bits().to_le_bytes()));
        }
        // Only a labeled filter's records have labels: the others' digests are as before.
        if !r.labels.is_empty() {
            for (l, e) in r.labels.iter().zip(&r.existence) {
                h.update(l[0].to_le_bytes());
                h.update(l[1].to_le_bytes());
                h.update(e.to_bits().to_le_bytes());
            }
        }
    }

    /// The hex digest so far.
    pub fn hex(&self) -> String {
        let out = self.hasher.clone().finalize();
        out.iter().map(|b| format!("{b:02x}")).collect()
    }
}
