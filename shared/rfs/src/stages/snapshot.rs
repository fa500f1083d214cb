//! Bit-exact byte encodings of the stage states, for the pipeline's snapshots and restores.
//!
//! Every number is written little-endian; every `f64` as its bit pattern (NaN payloads and signed
//! zeros survive), every length as a `u64` before its items. Each encoding starts with a magic
//! tag and a format version, so a blob of the wrong stage or of another build is refused with a
//! named error instead of being misread. `decode_*(encode_*(s)) == s` bit for bit, which is what
//! makes a restored stage redo a tick exactly.
//!
//! The functions work over the public fields of [`PlantState`], [`EstimatorState`] and
//! [`ControllerState`] (and the [`Solution`] inside it); a field added to one of those types must
//! be added here too (the exhaustive struct patterns below make that a compile error).

use super::controller::ControllerState;
use super::estimator::EstimatorState;
use super::plant::{Agent, PlantState};
use crate::control::{Diagnostics, Dims, FeedbackGains, Solution, StopReason};
use crate::error::{Result, RfsError};
use crate::lmb::{Label, LmbState};
use crate::mixture::Mixture;
use crate::phd::PhdState;

/// Format version of every encoding in this module.
pub const FORMAT: u32 = 2;
const MAGIC_PLANT: u32 = 0x504c_4e54; // "PLNT"
const MAGIC_ESTIMATOR: u32 = 0x4553_544d; // "ESTM"
const MAGIC_CONTROLLER: u32 = 0x4354_524c; // "CTRL"

/// Appends little-endian numbers to a byte vector.
#[derive(Debug, Default, Clone)]
pub struct Encoder {
    /// The bytes so far.
    pub buf: Vec<u8>,
}

impl Encoder {
    /// An empty encoder.
    pub fn new() -> Self {
        Self::default()
    }
    /// A `u32`.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `u64`.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `usize` as `u64`.
    pub fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }
    /// An `f64` as its bit pattern.
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    /// A `bool` as one byte.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }
    /// A length-prefixed `f64` slice.
    pub fn f64s(&mut self, v: &[f64]) {
        self.usize(v.len());
        self.buf.reserve(v.len() * 8);
        for x in v {
            self.f64(*x);
        }
    }
    /// A length-prefixed byte slice.
    pub fn bytes(&mut self, v: &[u8]) {
        self.usize(v.len());
        self.buf.extend_from_slice(v);
    }
}

/// Reads what an [`Encoder`] wrote; every read checks the remaining length.
#[derive(Debug, Clone)]
pub struct Decoder<'a> {
    buf: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Decoder<'a> {
    /// Decodes `buf`; `what` names the blob in errors.
    pub fn new(what: &'static str, buf: &'a [u8]) -> Self {
        Self { buf, pos: 0, what }
    }
    fn err(&self, problem: impl Into<String>) -> RfsError {
        RfsError::invalid(
            self.what,
            format!("at byte {}: {}", self.pos, problem.into()),
        )
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.buf.len() - self.pos < n {
            return Err(self.err(format!(
                "truncated (needs {n} more bytes, {} left)",
                self.buf.len() - self.pos
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    /// A `u32`.
    pub fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// A `u64`.
    pub fn u64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
    /// A `usize` (written as `u64`), refused when larger than what the rest of the blob could hold
    /// at `item` bytes per element (a corrupted length never allocates gigabytes).
    pub fn len(&mut self, item: usize) -> Result<usize> {
        let v = self.u64()?;
        let left = (self.buf.len() - self.pos) as u64;
        if item > 0 && v > left / item as u64 {
            return Err(self.err(format!("length {v} exceeds the {left} bytes left")));
        }
        usize::try_from(v).map_err(|_| self.err(format!("length {v} does not fit")))
    }
    /// A `usize` value (not a length).
    pub fn usize(&mut self) -> Result<usize> {
        let v = self.u64()?;
        usize::try_from(v).map_err(|_| self.err(format!("value {v} does not fit")))
    }
    /// An `f64` from its bit pattern.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_bits(self.u64()?))
    }
    /// A `bool`.
    pub fn bool(&mut self) -> Result<bool> {
        match self.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(self.err(format!("bool byte {b}"))),
        }
    }
    /// A length-prefixed `f64` vector.
    pub fn f64s(&mut self) -> Result<Vec<f64>> {
        let n = self.len(8)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(self.f64()?);
        }
        Ok(out)
    }
    /// A length-prefixed byte slice.
    pub fn bytes(&mut self) -> Result<&'a [u8]> {
        let n = self.len(1)?;
        self.take(n)
    }
    /// Checks the magic tag and format version.
    pub fn header(&mut self, magic: u32) -> Result<()> {
        let m = self.u32()?;
        if m != magic {
            return Err(self.err(format!(
                "tag {m:#010x}, expected {magic:#010x} (a blob of another stage?)"
            )));
        }
        let f = self.u32()?;
        if f != FORMAT {
            return Err(self.err(format!("format {f}, this build reads {FORMAT}")));
        }
        Ok(())
    }
    /// Errors unless every byte was read.
    pub fn finish(&self) -> Result<()> {
        if self.pos != self.buf.len() {
            return Err(RfsError::invalid(
                self.what,
                format!("{} trailing bytes", self.buf.len() - self.pos),
            ));
        }
        Ok(())
    }
}

/// Encodes a plant state.
pub fn encode_plant(s: &PlantState) -> Vec<u8> {
    let PlantState { k, agents, next_id } = s;
    let mut e = Encoder::new();
    e.u32(MAGIC_PLANT);
    e.u32(FORMAT);
    e.u64(*k);
    e.u64(*next_id);
    e.usize(agents.len());
    for Agent { id, x } in agents {
        e.u64(*id);
        e.f64s(x);
    }
    e.buf
}

/// Decodes a plant state.
pub fn decode_plant(b: &[u8]) -> Result<PlantState> {
    let mut d = Decoder::new("plant snapshot", b);
    d.header(MAGIC_PLANT)?;
    let k = d.u64()?;
    let next_id = d.u64()?;
    let n = d.len(16)?;
    let mut agents = Vec::with_capacity(n);
    for _ in 0..n {
        let id = d.u64()?;
        let x = d.f64s()?;
        agents.push(Agent { id, x });
    }
    d.finish()?;
    Ok(PlantState { k, agents, next_id })
}

fn encode_mixture(e: &mut Encoder, m: &Mixture) {
    e.usize(m.dim());
    e.f64s(m.weights());
    e.f64s(m.means());
    e.f64s(m.covs());
}

fn decode_mixture(d: &mut Decoder) -> Result<Mixture> {
    let dim = d.usize()?;
    let w = d.f64s()?;
    let mu = d.f64s()?;
    let cov = d.f64s()?;
    if mu.len() != w.len() * dim || cov.len() != w.len() * dim * dim {
        return Err(d.err(format!(
            "mixture of {} components: {} mean and {} covariance entries for dimension {dim}",
            w.len(),
            mu.len(),
            cov.len()
        )));
    }
    let mut m = Mixture::new(dim)?;
    for i in 0..w.len() {
        m.push_unchecked(
            w[i],
            &mu[i * dim..(i + 1) * dim],
            &cov[i * dim * dim..(i + 1) * dim * dim],
        );
    }
    Ok(m)
}

/// Encodes an estimator state.
pub fn encode_estimator(s: &EstimatorState) -> Vec<u8> {
    let mut e = Encoder::new();
    e.u32(MAGIC_ESTIMATOR);
    e.u32(FORMAT);
    match s {
        EstimatorState::Perfect => e.u32(0),
        EstimatorState::Phd(PhdState { steps, posterior }) => {
            e.u32(1);
            e.u64(*steps);
            encode_mixture(&mut e, posterior);
        }
        EstimatorState::Lmb(s) => {
            e.u32(2);
            e.u64(s.steps);
            e.usize(s.labels.len());
            for l in &s.labels {
                e.u64(l.birth);
                e.u32(l.index);
            }
            e.f64s(&s.existence);
            e.usize(s.offsets.len());
            for &o in &s.offsets {
                e.u32(o);
            }
            encode_mixture(&mut e, &s.density);
        }
    }
    e.buf
}

/// Decodes an estimator state.
pub fn decode_estimator(b: &[u8]) -> Result<EstimatorState> {
    let mut d = Decoder::new("filter snapshot", b);
    d.header(MAGIC_ESTIMATOR)?;
    let s = match d.u32()? {
        0 => EstimatorState::Perfect,
        1 => {
            let steps = d.u64()?;
            let posterior = decode_mixture(&mut d)?;
            EstimatorState::Phd(PhdState { steps, posterior })
        }
        2 => {
            let steps = d.u64()?;
            let n = d.len(12)?;
            let mut labels = Vec::with_capacity(n);
            for _ in 0..n {
                labels.push(Label {
                    birth: d.u64()?,
                    index: d.u32()?,
                });
            }
            let existence = d.f64s()?;
            let m = d.len(4)?;
            let mut offsets = Vec::with_capacity(m);
            for _ in 0..m {
                offsets.push(d.u32()?);
            }
            let density = decode_mixture(&mut d)?;
            let s = LmbState {
                steps,
                labels,
                existence,
                offsets,
                density,
            };
            s.validate(s.density.dim())
                .map_err(|e| d.err(format!("labeled tracks: {e}")))?;
            EstimatorState::Lmb(s)
        }
        t => return Err(d.err(format!("estimator kind {t}"))),
    };
    d.finish()?;
    Ok(s)
}

fn encode_dims(e: &mut Encoder, d: &Dims) {
    let Dims { n, nx, nu, d, t } = *d;
    for v in [n, nx, nu, d, t] {
        e.usize(v);
    }
}

fn decode_dims(d: &mut Decoder) -> Result<Dims> {
    Ok(Dims {
        n: d.usize()?,
        nx: d.usize()?,
        nu: d.usize()?,
        d: d.usize()?,
        t: d.usize()?,
    })
}

fn reason_code(r: StopReason) -> u32 {
    match r {
        StopReason::Gradient => 0,
        StopReason::CostChange => 1,
        StopReason::ExpectedReduction => 2,
        StopReason::MaxIterations => 3,
        StopReason::LineSearchFailed => 4,
        StopReason::RegularisationLimit => 5,
        StopReason::Empty => 6,
    }
}

fn reason_of(d: &Decoder, c: u32) -> Result<StopReason> {
    Ok(match c {
        0 => StopReason::Gradient,
        1 => StopReason::CostChange,
        2 => StopReason::ExpectedReduction,
        3 => StopReason::MaxIterations,
        4 => StopReason::LineSearchFailed,
        5 => StopReason::RegularisationLimit,
        6 => StopReason::Empty,
        other => return Err(d.err(format!("stop reason {other}"))),
    })
}

fn encode_solution(e: &mut Encoder, s: &Solution) {
    let Solution {
        dims,
        plan,
        states,
        gains,
        cost,
        diagnostics,
    } = s;
    encode_dims(e, dims);
    e.f64s(plan);
    e.f64s(states);
    match gains {
        None => e.bool(false),
        Some(FeedbackGains { dims, group, k }) => {
            e.bool(true);
            encode_dims(e, dims);
            e.usize(*group);
            e.f64s(k);
        }
    }
    e.f64(*cost);
    let Diagnostics {
        iterations,
        evaluations,
        cost_history,
        converged,
        grad_norm,
        mu,
        cholesky_restarts,
        reason,
    } = diagnostics;
    e.usize(*iterations);
    e.usize(*evaluations);
    e.f64s(cost_history);
    e.bool(*converged);
    e.f64(*grad_norm);
    match mu {
        None => e.bool(false),
        Some(m) => {
            e.bool(true);
            e.f64(*m);
        }
    }
    e.usize(*cholesky_restarts);
    e.u32(reason_code(*reason));
}

fn decode_solution(d: &mut Decoder) -> Result<Solution> {
    let dims = decode_dims(d)?;
    let plan = d.f64s()?;
    let states = d.f64s()?;
    let gains = if d.bool()? {
        let dims = decode_dims(d)?;
        let group = d.usize()?;
        let k = d.f64s()?;
        Some(FeedbackGains { dims, group, k })
    } else {
        None
    };
    let cost = d.f64()?;
    let iterations = d.usize()?;
    let evaluations = d.usize()?;
    let cost_history = d.f64s()?;
    let converged = d.bool()?;
    let grad_norm = d.f64()?;
    let mu = if d.bool()? { Some(d.f64()?) } else { None };
    let cholesky_restarts = d.usize()?;
    let code = d.u32()?;
    let reason = reason_of(d, code)?;
    // States are kept in full or not at all (a receding controller keeps only its plan).
    if plan.len() != dims.plan_len() || !(states.is_empty() || states.len() == dims.states_len()) {
        return Err(d.err(format!(
            "plan of {} and states of {} entries do not match {dims:?}",
            plan.len(),
            states.len()
        )));
    }
    Ok(Solution {
        dims,
        plan,
        states,
        gains,
        cost,
        diagnostics: Diagnostics {
            iterations,
            evaluations,
            cost_history,
            converged,
            grad_norm,
            mu,
            cholesky_restarts,
            reason,
        },
    })
}

/// Encodes a controller state.
pub fn encode_controller(s: &ControllerState) -> Vec<u8> {
    let ControllerState { plan, pairing } = s;
    let mut e = Encoder::new();
    e.u32(MAGIC_CONTROLLER);
    e.u32(FORMAT);
    match plan {
        None => e.bool(false),
        Some((k0, sol)) => {
            e.bool(true);
            e.u64(*k0);
            encode_solution(&mut e, sol);
        }
    }
    match pairing {
        None => e.bool(false),
        Some(p) => {
            e.bool(true);
            e.usize(p.d);
            e.f64s(&p.holders);
            e.f64(p.spacing);
        }
    }
    e.buf
}

/// Decodes a controller state.
pub fn decode_controller(b: &[u8]) -> Result<ControllerState> {
    let mut d = Decoder::new("controller snapshot", b);
    d.header(MAGIC_CONTROLLER)?;
    let plan = if d.bool()? {
        let k0 = d.u64()?;
        Some((k0, decode_solution(&mut d)?))
    } else {
        None
    };
    let pairing = if d.bool()? {
        let dim = d.usize()?;
        let holders = d.f64s()?;
        let spacing = d.f64()?;
        if dim == 0 || !holders.len().is_multiple_of(dim) {
            return Err(d.err(format!(
                "pairing of {} entries is not a whole number of {dim}-dimensional points",
                holders.len()
            )));
        }
        Some(crate::metrics::PairingState {
            d: dim,
            holders,
            spacing,
        })
    } else {
        None
    };
    d.finish()?;
    Ok(ControllerState { plan, pairing })
}

/// Upper bound of [`encode_plant`]'s size for `agents` agents with `nx` states each.
pub fn plant_bytes(agents: usize, nx: usize) -> usize {
    agents.saturating_mul(8 + 8 + 8 * nx).saturating_add(32)
}

/// Upper bound of [`encode_estimator`]'s size for a posterior of `components` components.
pub fn estimator_bytes(components: usize, nx: usize) -> usize {
    components
        // A component's weight, mean and covariance; with the labeled filter at most one track
        // per component (label 12 bytes, existence 8, offset 4).
        .saturating_mul(8 * (1 + nx + nx * nx) + 24)
        .saturating_add(64)
}

/// Upper bound of [`encode_controller`]'s size for a plan over `t` steps of `n` components
/// (at most `history` cost-history entries; with `full`, the predicted states and the gains in
/// blocks of `group` components too), and a kept pairing of `pairing` entries.
#[allow(clippy::too_many_arguments)]
pub fn controller_bytes(
    n: usize,
    nx: usize,
    nu: usize,
    t: usize,
    group: usize,
    history: usize,
    full: bool,
    pairing: usize,
) -> usize {
    // In f64: a horizon of 1e18 steps must give a huge size (refused), not a wrapped one.
    let (n, nx, nu, t, group) = (n as f64, nx as f64, nu as f64, t as f64, group as f64);
    let kept = if full {
        (t + 1.0) * n * nx + t * n * group * nu * nx
    } else {
        0.0
    };
    (256.0 + 8.0 * (t * n * nu + kept + history as f64 + pairing as f64)) as usize
}
