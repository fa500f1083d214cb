//! The plant: the true agents. It applies the controls it is given, adds process noise, and carries
//! out the scenario's scheduled births and deaths. Explicit state, one `step` per tick, no clock.

use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::rng::{Stream, TickRng};

/// One true agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    /// Stable id (initial agents are 0..n, newborns count on from there).
    pub id: u64,
    /// Full state.
    pub x: Vec<f64>,
}

/// A scheduled birth: `count` agents at tick `k` drawn from N(mean, L L^T).
#[derive(Debug, Clone, PartialEq)]
pub struct Birth {
    /// Tick at which the agents exist for the first time.
    pub k: u64,
    /// Number of agents.
    pub count: usize,
    /// Mean state.
    pub mean: Vec<f64>,
    /// Lower Cholesky factor of the spread (row-major), or empty for none.
    pub spread_chol: Vec<f64>,
}

/// A scheduled death at tick `k`: the listed ids, plus `count` more chosen at random.
#[derive(Debug, Clone, PartialEq)]
pub struct Death {
    /// Tick from which the agents are gone.
    pub k: u64,
    /// Ids that die.
    pub ids: Vec<u64>,
    /// Further agents that die, chosen by the plant's random stream.
    pub count: usize,
}

/// Fixed parameters of the plant.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    /// Agent dynamics.
    pub model: LinearModel,
    /// Lower Cholesky factor of the process noise (row-major nx x nx), or empty for none.
    pub noise_chol: Vec<f64>,
    /// Scheduled births.
    pub births: Vec<Birth>,
    /// Scheduled deaths.
    pub deaths: Vec<Death>,
    /// Scenario seed.
    pub seed: u64,
}

/// A factor `G` of a process-noise covariance `G G^T` (row-major `nx x nx`).
#[derive(Debug, Clone, Copy)]
pub enum NoiseFactor<'a> {
    /// Lower triangular (the Cholesky factor of a positive definite covariance): the noise is
    /// `w_r = sum_{c <= r} G_rc z_c`.
    Lower(&'a [f64]),
    /// Any square factor (e.g. from the eigen-decomposition of a singular covariance): the noise is
    /// `w_r = sum_c G_rc z_c`.
    Full(&'a [f64]),
}

/// Reusable buffers of [`move_agent`] (length `nx` each).
#[derive(Debug, Clone)]
pub struct MoveScratch {
    next: Vec<f64>,
    w: Vec<f64>,
    z: Vec<f64>,
}

impl MoveScratch {
    /// Buffers for states of dimension `nx`.
    pub fn new(nx: usize) -> Self {
        Self {
            next: vec![0.0; nx],
            w: vec![0.0; nx],
            z: vec![0.0; nx],
        }
    }
}

/// One agent's move over one tick, as the plant makes it: `x <- A x + B u + w` with `w = G z`, `z`
/// standard normal drawn from `rng` (`nx` draws; none without `noise`).
pub fn move_agent(
    model: &LinearModel,
    x: &mut [f64],
    u: &[f64],
    noise: Option<NoiseFactor>,
    rng: &mut TickRng,
    s: &mut MoveScratch,
) {
    model.step_into(x, u, &mut s.next);
    match noise {
        None => {}
        Some(NoiseFactor::Lower(l)) => {
            rng.correlated_normal(l, &mut s.w);
            s.next.iter_mut().zip(&s.w).for_each(|(x, n)| *x += n);
        }
        Some(NoiseFactor::Full(g)) => {
            let n = s.z.len();
            s.z.iter_mut().for_each(|z| *z = rng.normal());
            for (r, w) in s.w.iter_mut().enumerate() {
                *w = (0..n).map(|c| g[r * n + c] * s.z[c]).sum();
            }
            s.next.iter_mut().zip(&s.w).for_each(|(x, n)| *x += n);
        }
    }
    x.copy_from_slice(&s.next);
}

/// The plant's mutable state: everything a snapshot must hold.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// Tick of `agents`.
    pub k: u64,
    /// Agents alive at tick `k`, in id order.
    pub agents: Vec<Agent>,
    /// Next id to hand out.
    pub next_id: u64,
}

/// The true swarm.
#[derive(Debug, Clone)]
pub struct Plant {
    cfg: PlantConfig,
    state: PlantState,
}

impl Plant {
    /// A plant at tick 0 with the given initial states (ids 0..n), after the births and deaths
    /// scheduled at tick 0.
    pub fn new(cfg: PlantConfig, initial: &[Vec<f64>]) -> Result<Self> {
        let nx = cfg.model.nx();
        for (i, x) in initial.iter().enumerate() {
            if x.len() != nx {
                return Err(RfsError::dimension(
                    format!("initial agent {i}"),
                    nx,
                    x.len(),
                ));
            }
        }
        let agents = initial
            .iter()
            .enumerate()
            .map(|(i, x)| Agent {
                id: i as u64,
                x: x.clone(),
            })
            .collect();
        let mut p = Self {
            cfg,
            state: PlantState {
                k: 0,
                agents,
                next_id: initial.len() as u64,
            },
        };
        p.apply_schedule(0)?;
        Ok(p)
    }

    /// Agents alive now, in id order.
    pub fn agents(&self) -> &[Agent] {
        &self.state.agents
    }

    /// Current tick.
    pub fn tick(&self) -> u64 {
        self.state.k
    }

    /// The model.
    pub fn model(&self) -> &LinearModel {
        &self.cfg.model
    }

    /// Advances from tick `k` to `k + 1`: `x' = A x + B u + w` for every agent with its control
    /// (`controls[i]` for `agents()[i]`), then the births and deaths scheduled at `k + 1`.
    pub fn step(&mut self, k: u64, controls: &[Vec<f64>]) -> Result<()> {
        if k != self.state.k {
            return Err(RfsError::invalid(
                "plant step",
                format!("asked for tick {k}, the plant is at tick {}", self.state.k),
            ));
        }
        if controls.len() != self.state.agents.len() {
            return Err(RfsError::dimension(
                "plant controls",
                self.state.agents.len(),
                controls.len(),
            ));
        }
        let model = &self.cfg.model;
        let (nx, nu) = (model.nx(), model.nu());
        let mut rng = TickRng::new(self.cfg.seed, Stream::Plant, k);
        let noise =
            (!self.cfg.noise_chol.is_empty()).then_some(NoiseFactor::Lower(&self.cfg.noise_chol));
        let mut scratch = MoveScratch::new(nx);
        for (a, u) in self.state.agents.iter_mut().zip(controls) {
            if u.len() != nu || u.iter().any(|v| !v.is_finite()) {
                return Err(RfsError::invalid(
                    "plant controls",
                    format!("control of agent {} is not {nu} finite numbers", a.id),
                ));
            }
            move_agent(model, &mut a.x, u, noise, &mut rng, &mut scratch);
        }
        self.state.k = k + 1;
        self.apply_schedule(k + 1)
    }

    /// Scenario loading checks the schedule; what it cannot know (a listed id taken earlier by a
    /// random death) is an error here, never skipped.
    fn apply_schedule(&mut self, k: u64) -> Result<()> {
        let mut rng = TickRng::new(self.cfg.seed ^ 0x5eed, Stream::Plant, k);
        for (i, d) in self.cfg.deaths.iter().enumerate().filter(|(_, d)| d.k == k) {
            let before = self.state.agents.len();
            self.state.agents.retain(|a| !d.ids.contains(&a.id));
            if before - self.state.agents.len() != d.ids.len() || d.count > self.state.agents.len()
            {
                return Err(RfsError::invalid(
                    format!("plant.deaths[{i}]"),
                    format!(
                        "at tick {k}, ids {:?} and {} more cannot die: not all of them are alive",
                        d.ids, d.count
                    ),
                ));
            }
            for _ in 0..d.count {
                let i = (rng.next_u64() % self.state.agents.len() as u64) as usize;
                self.state.agents.remove(i);
            }
        }
        let nx = self.cfg.model.nx();
        for b in self.cfg.births.iter().filter(|b| b.k == k) {
            for _ in 0..b.count {
                let mut x = b.mean.clone();
                if !b.spread_chol.is_empty() {
                    let mut w = vec![0.0; nx];
                    rng.correlated_normal(&b.spread_chol, &mut w);
                    x.iter_mut().zip(&w).for_each(|(x, n)| *x += n);
                }
                self.state.agents.push(Agent {
                    id: self.state.next_id,
                    x,
                });
                self.state.next_id += 1;
            }
        }
        Ok(())
    }

    /// The state to restore after a crash.
    pub fn snapshot(&self) -> PlantState {
        self.state.clone()
    }

    /// Restores a snapshot.
    pub fn restore(&mut self, s: PlantState) {
        self.state = s;
    }
}
