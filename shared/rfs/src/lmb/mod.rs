//! The labeled multi-Bernoulli (LMB) filter with Gaussian-mixture spatial densities (Reuter, Vo, Vo &
//! Dietmayer 2014): labeled tracks, each with an existence probability `r` and a density, and a
//! cardinality distribution that is not Poisson.
//!
//! One step:
//! 1. **Predict**: every track's components `A m + B u, A P A^T + Q` (the GM-PHD's prediction, one
//!    control row per component), `r <- p_S r`.
//! 2. **Gate** the tracks' components against the scan (the GM-PHD's gate, with weights `r w`), and
//!    split tracks and measurements into independent groups (tracks that share no gated measurement,
//!    directly or through others, do not interact). New agents are born as the GM-PHD's are: the
//!    scenario's birth intensity `b(x)` is a Poisson process, so a measurement `z` that no track
//!    takes is clutter or a new agent, with weight `kappa + e(z)`, `e(z) = p_D int b(x) g(z|x) dx`
//!    (as in the track-oriented marginal MeMBer filter, Williams 2015). Any number of agents may
//!    appear at once, where one birth track per birth component would take one of them.
//! 3. **Associate** each group: the marginal probability that track `t` takes measurement `z`, or
//!    none, over all one-to-one assignments ([`assoc::exact`] while the group's hypotheses fit the
//!    budget, else sampled with [`assoc::gibbs`], reported in [`GroupStats`]).
//! 4. **Update**: `r' = P(none) r (1 - p_D) / (1 - r p_D) + sum_z P(z)`; the density is the mixture
//!    of the missed and of each measurement's Kalman update, weighted by those probabilities. This is
//!    the LMB that matches the first moment of the exact labeled (delta-GLMB) posterior on each track.
//!    Each measurement `z` starts a track, labelled (this step + 1, the index of `z`), of existence
//!    `P(z untaken) e(z) / (kappa + e(z))` and density the birth intensity updated with `z`.
//! 5. **Prune** tracks below the existence threshold, reduce each track's mixture (prune, merge,
//!    cap), and **extract** the tracks of existence at least the extraction threshold (0.5).
//!
//! Everything is deterministic (fixed orders; the Gibbs draws come from a counter-based stream keyed
//! by the seed and the step).

pub mod assoc;
pub mod cardinality;
mod params;
mod state;

pub use cardinality::Cardinality;
pub use params::LmbParams;
pub use state::{Label, LmbState};

use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::mixture::Mixture;
use crate::phd::reduce::reduce_with;
use crate::phd::update::{UpdateStats, UpdateWorkspace, check_scan, gate};
use crate::phd::{ComponentCap, PhdParams, ReduceWorkspace, predict};
use crate::rng::{Stream, TickRng};
use assoc::{Marginals, TrackOptions};

/// How the groups of one update were solved.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GroupStats {
    /// Groups with at least one gated measurement.
    pub groups: usize,
    /// Tracks in the largest group.
    pub largest: usize,
    /// Groups over the hypothesis budget, solved by Gibbs sampling (their marginals sum only the
    /// hypotheses the sampler visited).
    pub sampled: usize,
    /// Hypotheses summed, over all groups.
    pub hypotheses: usize,
}

/// What one step did and produced.
#[derive(Debug, Clone, PartialEq)]
pub struct LmbReport {
    /// Index of this step (the step counter before it).
    pub step: u64,
    /// Tracks after pruning.
    pub tracks: usize,
    /// Components over all tracks.
    pub components: usize,
    /// The gate's statistics.
    pub update: UpdateStats,
    /// The association groups.
    pub groups: GroupStats,
    /// The cardinality distribution.
    pub cardinality: Cardinality,
    /// Extracted estimates: the mean of the heaviest component of each extracted track, in track
    /// order.
    pub estimates: Vec<Vec<f64>>,
    /// Index (in the state's track order) of each estimate's track.
    pub tracks_extracted: Vec<usize>,
}

/// One (track, measurement) association candidate.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    track: u32,
    meas: u32,
    /// `ln(r p_D q(z))`: the log-sum of the track's gated components' terms.
    ln_sum: f64,
}

/// The LMB filter: parameters, state and reusable buffers.
#[derive(Debug, Clone)]
pub struct Lmb {
    params: LmbParams,
    /// The prediction's parameters: no survival factor (applied to `r`), no birth, no spawn.
    motion: PhdParams,
    state: LmbState,
    predicted: Mixture,
    weighted: Mixture,
    track_mix: Mixture,
    reduced: Mixture,
    uws: UpdateWorkspace,
    /// The birth intensity's gate.
    bws: UpdateWorkspace,
    rws: ReduceWorkspace,
}

impl Lmb {
    /// A filter starting from the tracks of `prior` (see [`LmbState::from_prior`]).
    pub fn with_prior(params: LmbParams, prior: &Mixture) -> Result<Self> {
        params.validate()?;
        let nx = params.phd.nx();
        if prior.dim() != nx {
            return Err(RfsError::dimension("prior intensity", nx, prior.dim()));
        }
        let state = LmbState::from_prior(prior)?;
        let mut motion = params.phd.clone();
        motion.p_s = 1.0;
        motion.birth = Mixture::new(nx)?;
        Ok(Self {
            params,
            motion,
            state,
            predicted: Mixture::new(nx)?,
            weighted: Mixture::new(nx)?,
            track_mix: Mixture::new(nx)?,
            reduced: Mixture::new(nx)?,
            uws: UpdateWorkspace::default(),
            bws: UpdateWorkspace::default(),
            rws: ReduceWorkspace::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &LmbParams {
        &self.params
    }
    /// The tracks.
    pub fn state(&self) -> &LmbState {
        &self.state
    }
    /// A copy of the state, to [`Lmb::restore`] later.
    pub fn snapshot(&self) -> LmbState {
        self.state.clone()
    }
    /// Continues from a snapshot (checked first).
    pub fn restore(&mut self, state: LmbState) -> Result<()> {
        state.validate(self.params.phd.nx())?;
        self.state = state;
        Ok(())
    }
    /// The expected number of tracks, `sum r`.
    pub fn expected_cardinality(&self) -> f64 {
        self.state.existence.iter().sum()
    }

    /// The extraction of the current state: the tracks whose existence is at least the extraction
    /// threshold (`phd.extraction_threshold`, default 0.5), in track order, and the cardinality
    /// distribution. (Reuter et al. extract the `n` most likely tracks at the most probable
    /// cardinality `n`; with a survival probability below the truth's, a track missed once, at
    /// `r = 0.8`, then drops out although its agent is there.)
    pub fn extract(&self) -> (Cardinality, Vec<usize>) {
        let card = Cardinality::of(&self.state.existence);
        let t = self.params.phd.extraction_threshold;
        let chosen = (0..self.state.len())
            .filter(|&i| self.state.existence[i] >= t)
            .collect();
        (card, chosen)
    }

    /// The mean of track `i`'s heaviest component.
    pub fn track_mean(&self, i: usize) -> &[f64] {
        let d = &self.state.density;
        let best = self
            .state
            .components(i)
            .fold(None::<usize>, |b, c| match b {
                Some(b) if d.weight(b) >= d.weight(c) => Some(b),
                _ => Some(c),
            })
            .expect("a track has a component");
        d.mean(best)
    }

    /// One predict-update-prune-extract cycle on `scan`. `controls`: one row of `model.nu()` values
    /// per component of the current state (its `density`), or `None`. On error the state is
    /// unchanged.
    pub fn step<Z: AsRef<[f64]>>(
        &mut self,
        model: &LinearModel,
        controls: Option<&[f64]>,
        scan: &[Z],
    ) -> Result<LmbReport> {
        let phd = &self.params.phd;
        check_scan(scan, phd.nz())?;
        let nx = phd.nx();
        // 1. Predict the tracks.
        predict(
            &self.motion,
            model,
            &self.state.density,
            controls,
            &mut self.predicted,
        )?;
        let labels = &self.state.labels;
        let existence: Vec<f64> = self.state.existence.iter().map(|r| phd.p_s * r).collect();
        let offsets = &self.state.offsets;
        let nt = labels.len();
        let track_of: Vec<u32> = (0..nt)
            .flat_map(|t| (offsets[t]..offsets[t + 1]).map(move |_| t as u32))
            .collect();

        // 2. Gate with weights r w.
        self.weighted.clone_from(&self.predicted);
        for (c, w) in self.weighted.weights_mut().iter_mut().enumerate() {
            *w *= existence[track_of[c] as usize];
        }
        let stats = gate(phd, &self.weighted, scan, &mut self.uws)?;
        let nm = scan.len();
        // The birth intensity's term e(z) of each measurement, as ln(kappa + e(z)).
        gate(phd, &phd.birth, scan, &mut self.bws)?;
        let ln_kappa = phd.kappa().ln();
        let mut ln_e = vec![f64::NEG_INFINITY; nm];
        for (q, le) in ln_e.iter_mut().enumerate() {
            *le = log_sum_exp(self.bws.pairs_of(q).map(|(_, ln)| ln));
        }
        let ln_untaken: Vec<f64> = ln_e
            .iter()
            .map(|&le| log_sum_exp([ln_kappa, le].into_iter()))
            .collect();
        let mut cands: Vec<Candidate> = Vec::new();
        for q in 0..nm {
            let mut run: Option<(u32, f64, f64)> = None; // (track, max, sum of exp(ln - max))
            let flush = |run: Option<(u32, f64, f64)>, cands: &mut Vec<Candidate>| {
                if let Some((t, max, sum)) = run {
                    cands.push(Candidate {
                        track: t,
                        meas: q as u32,
                        ln_sum: max + sum.ln(),
                    });
                }
            };
            for (c, ln) in self.uws.pairs_of(q) {
                let t = track_of[c];
                run = match run {
                    Some((rt, max, sum)) if rt == t => {
                        if ln > max {
                            Some((t, ln, sum * (max - ln).exp() + 1.0))
                        } else {
                            Some((t, max, sum + (ln - max).exp()))
                        }
                    }
                    other => {
                        flush(other, &mut cands);
                        Some((t, ln, 1.0))
                    }
                };
            }
            flush(run, &mut cands);
        }
        // Candidates by track (stable: measurements ascending within a track).
        let mut cstart = vec![0u32; nt + 1];
        for c in &cands {
            cstart[c.track as usize + 1] += 1;
        }
        for t in 0..nt {
            cstart[t + 1] += cstart[t];
        }
        let mut by_track = vec![
            cands.first().copied().unwrap_or(Candidate {
                track: 0,
                meas: 0,
                ln_sum: 0.0,
            });
            cands.len()
        ];
        {
            let mut cursor = cstart.clone();
            for c in &cands {
                let slot = &mut cursor[c.track as usize];
                by_track[*slot as usize] = *c;
                *slot += 1;
            }
        }

        // Groups: tracks joined through shared measurements (union-find, smallest index as root).
        let mut parent: Vec<u32> = (0..nt as u32).collect();
        fn find(parent: &mut [u32], mut x: u32) -> u32 {
            while parent[x as usize] != x {
                parent[x as usize] = parent[parent[x as usize] as usize];
                x = parent[x as usize];
            }
            x
        }
        let mut first_of_meas = vec![u32::MAX; nm];
        for c in &cands {
            let f = first_of_meas[c.meas as usize];
            if f == u32::MAX {
                first_of_meas[c.meas as usize] = c.track;
            } else {
                let (a, b) = (find(&mut parent, f), find(&mut parent, c.track));
                if a != b {
                    let (lo, hi) = (a.min(b), a.max(b));
                    parent[hi as usize] = lo;
                }
            }
        }
        let mut group_of = vec![u32::MAX; nt];
        let mut groups: Vec<Vec<u32>> = Vec::new();
        for t in 0..nt {
            if cstart[t] == cstart[t + 1] {
                continue;
            }
            let root = find(&mut parent, t as u32) as usize;
            if group_of[root] == u32::MAX {
                group_of[root] = groups.len() as u32;
                groups.push(Vec::new());
            }
            groups[group_of[root] as usize].push(t as u32);
        }

        // 3. Associate each group.
        let p_d = phd.sensor.p_detect;
        let mut gstats = GroupStats {
            groups: groups.len(),
            ..GroupStats::default()
        };
        // Per track: P(none) and P(candidate), aligned with by_track.
        let mut p_none = vec![1.0; nt];
        let mut p_cand = vec![0.0; cands.len()];
        let mut local = vec![u32::MAX; nm];
        for (g, tracks) in groups.iter().enumerate() {
            let mut meas: Vec<u32> = Vec::new();
            let options: Vec<TrackOptions> = tracks
                .iter()
                .map(|&t| {
                    let t = t as usize;
                    let detections = (cstart[t]..cstart[t + 1])
                        .map(|ci| {
                            let c = by_track[ci as usize];
                            let q = c.meas as usize;
                            if local[q] == u32::MAX {
                                local[q] = meas.len() as u32;
                                meas.push(c.meas);
                            }
                            (local[q], c.ln_sum - ln_untaken[q])
                        })
                        .collect();
                    TrackOptions {
                        ln_none: (1.0 - existence[t] * p_d).ln(),
                        detections,
                    }
                })
                .collect();
            gstats.largest = gstats.largest.max(tracks.len());
            let bound = assoc::hypothesis_bound(&options);
            let marg: Marginals = if bound <= self.params.hypotheses as f64 {
                assoc::exact(&options, meas.len())
            } else {
                gstats.sampled += 1;
                let mut rng = TickRng::new(
                    self.params.seed ^ (g as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                    Stream::Filter,
                    self.state.steps,
                );
                assoc::gibbs(&options, meas.len(), self.params.gibbs_sweeps, &mut rng)
            };
            gstats.hypotheses += marg.hypotheses;
            for (k, &t) in tracks.iter().enumerate() {
                let t = t as usize;
                p_none[t] = marg.none[k];
                for (o, &p) in marg.detections[k].iter().enumerate() {
                    p_cand[cstart[t] as usize + o] = p;
                }
            }
            for &q in &meas {
                local[q as usize] = u32::MAX;
            }
        }
        if gstats.sampled > 0 {
            tracing::debug!(
                step = self.state.steps,
                sampled = gstats.sampled,
                largest = gstats.largest,
                "LMB groups over the hypothesis budget were sampled (Gibbs)"
            );
        }

        // 4-5. Update, prune, reduce.
        let mut new = LmbState {
            steps: self.state.steps + 1,
            labels: Vec::with_capacity(nt),
            existence: Vec::with_capacity(nt),
            offsets: vec![0],
            density: Mixture::new(nx)?,
        };
        let mut mean = vec![0.0; nx];
        let zs: Vec<&[f64]> = scan.iter().map(|z| z.as_ref()).collect();
        let mut taken = vec![0.0; nm];
        for (c, &p) in by_track.iter().zip(&p_cand) {
            taken[c.meas as usize] += p;
        }
        for t in 0..nt {
            let r = existence[t];
            let denom = 1.0 - r * p_d;
            let r_missed = if denom > 0.0 {
                p_none[t] * r * (1.0 - p_d) / denom
            } else {
                0.0
            };
            let cands_t = cstart[t] as usize..cstart[t + 1] as usize;
            let r_post = r_missed + p_cand[cands_t.clone()].iter().sum::<f64>();
            if !(r_post >= self.params.existence_prune) {
                continue;
            }
            let comps = offsets[t] as usize..offsets[t + 1] as usize;
            self.track_mix.clear();
            if r_missed > 0.0 {
                for c in comps.clone() {
                    let w = r_missed * self.predicted.weight(c) / r_post;
                    self.track_mix
                        .push_unchecked(w, self.predicted.mean(c), self.predicted.cov(c));
                }
            }
            for ci in cands_t {
                let p = p_cand[ci];
                if p <= 0.0 {
                    continue;
                }
                let cand = by_track[ci];
                let q = cand.meas as usize;
                for (c, ln) in self.uws.pairs_of(q) {
                    if !comps.contains(&c) {
                        continue;
                    }
                    let w = p * (ln - cand.ln_sum).exp() / r_post;
                    self.uws
                        .updated_mean(c, self.predicted.mean(c), zs[q], &mut mean);
                    self.track_mix
                        .push_unchecked(w, &mean, self.uws.updated_cov(c, nx));
                }
            }
            push_track(
                &self.params,
                &self.track_mix,
                &mut self.reduced,
                &mut self.rws,
                &mut new,
                labels[t],
                r_post,
            )?;
        }
        // New tracks from the measurements no track took.
        for q in 0..nm {
            if ln_e[q] == f64::NEG_INFINITY {
                continue;
            }
            let r_new = (1.0 - taken[q]).max(0.0) * (ln_e[q] - ln_untaken[q]).exp();
            if !(r_new >= self.params.existence_prune) {
                continue;
            }
            self.track_mix.clear();
            for (b, ln) in self.bws.pairs_of(q) {
                self.bws
                    .updated_mean(b, phd.birth.mean(b), zs[q], &mut mean);
                self.track_mix.push_unchecked(
                    (ln - ln_e[q]).exp(),
                    &mean,
                    self.bws.updated_cov(b, nx),
                );
            }
            let label = Label {
                birth: self.state.steps + 1,
                index: q as u32,
            };
            push_track(
                &self.params,
                &self.track_mix,
                &mut self.reduced,
                &mut self.rws,
                &mut new,
                label,
                r_new,
            )?;
        }
        tracing::debug!(
            step = self.state.steps,
            measurements = nm,
            tracks = new.len(),
            components = new.density.len(),
            groups = gstats.groups,
            largest_group = gstats.largest,
            "LMB step"
        );
        let step = self.state.steps;
        self.state = new;
        self.predicted.clear();
        let (cardinality, chosen) = self.extract();
        Ok(LmbReport {
            step,
            tracks: self.state.len(),
            components: self.state.density.len(),
            update: stats,
            groups: gstats,
            cardinality,
            estimates: chosen
                .iter()
                .map(|&i| self.track_mean(i).to_vec())
                .collect(),
            tracks_extracted: chosen,
        })
    }
}

/// Reduces the track mixture `mix` (prune, merge, cap into `reduced`), normalises it and appends it
/// to `new` as the track `label` of existence `r`.
fn push_track(
    params: &LmbParams,
    mix: &Mixture,
    reduced: &mut Mixture,
    rws: &mut ReduceWorkspace,
    new: &mut LmbState,
    label: Label,
    r: f64,
) -> Result<()> {
    let mix = if mix.len() > 1 {
        reduce_with(
            mix,
            params.phd.prune_threshold,
            params.phd.merge_threshold,
            ComponentCap::Fixed(params.track_components),
            reduced,
            rws,
        )?;
        &*reduced
    } else {
        mix
    };
    let total = mix.total_weight();
    if !(total > 0.0) {
        return Ok(());
    }
    for c in 0..mix.len() {
        new.density
            .push_unchecked(mix.weight(c) / total, mix.mean(c), mix.cov(c));
    }
    new.labels.push(label);
    new.existence.push(r.min(1.0));
    new.offsets.push(new.density.len() as u32);
    Ok(())
}

/// `ln sum exp(x)` (`-inf` for no terms).
fn log_sum_exp(xs: impl Iterator<Item = f64> + Clone) -> f64 {
    let max = xs.clone().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return max;
    }
    max + xs.map(|x| (x - max).exp()).sum::<f64>().ln()
}
