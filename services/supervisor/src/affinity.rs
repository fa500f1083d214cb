//! Where the pipeline's processes run: all on one CPU by default.
//!
//! A pipeline tick is a chain of causally ordered wake-ups (supervisor -> filter, or sensor ->
//! filter, -> controller -> plant -> supervisor) in which exactly one process works at a time. When
//! the woken process is placed on an idle vCPU, the wake-up costs an inter-processor interrupt and
//! on a VM a halted vCPU to be rescheduled by the host: measured 72 us for one step/done round
//! trip on this project's 2-vCPU VMs. With both ends on the same CPU the wake-up is a local
//! context switch: 6.2 us. Since the chain is serial, one CPU loses no parallelism inside a tick.
//!
//! With a window of ticks (the stages run ahead of the supervisor, which wakes once per half
//! window) the supervisor's own threads run on the other CPUs; in lock-step its stepping thread
//! is part of the chain and shares the stages' CPU. Stages are pinned as they are spawned (in the
//! child, before it executes, so no thread of it ever runs elsewhere).
//!
//! The exception is a controller with work for more than one CPU: from
//! [`SPREAD_CONTROLLER_AGENTS`] agents its solve runs on rayon's pool (the result is the same on
//! any number of threads), and its tick lasts tens of milliseconds or more, against which the
//! 72 us of waking it on another vCPU is noise. Under `auto` that stage may use every allowed CPU.

use anyhow::{Result, bail};

/// The CPU placement asked for on the command line (`--cpu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// One CPU of the allowed set, chosen by run id (parallel runs spread over the CPUs).
    Auto,
    /// Leave placement to the kernel.
    Off,
    /// This CPU.
    Cpu(usize),
}

impl std::str::FromStr for Placement {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "off" => Ok(Self::Off),
            n => n
                .parse()
                .map(Self::Cpu)
                .map_err(|_| format!("expected auto, off or a CPU number, got {n:?}")),
        }
    }
}

/// The CPUs this thread may run on, in increasing order.
pub fn allowed_cpus() -> Result<Vec<usize>> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most `size_of` bytes into it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        bail!(
            "reading this process's CPU affinity: {}",
            std::io::Error::last_os_error()
        );
    }
    Ok((0..libc::CPU_SETSIZE as usize)
        // SAFETY: `i` is below CPU_SETSIZE.
        .filter(|&i| unsafe { libc::CPU_ISSET(i, &set) })
        .collect())
}

/// Agents from which `auto` lets the controller stage use every allowed CPU (see the module
/// docs). The paper's Cases (four components) stay on the chain's CPU, CW-77 and larger spread.
pub const SPREAD_CONTROLLER_AGENTS: usize = 64;

/// A CPU set to apply in a child before it executes (see [`apply`]).
pub fn cpu_set(cpus: &[usize]) -> Result<libc::cpu_set_t> {
    // SAFETY: cpu_set_t is plain data; CPU_SET writes one bit below CPU_SETSIZE.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &cpu in cpus {
        if cpu >= libc::CPU_SETSIZE as usize {
            bail!("CPU {cpu} is out of range");
        }
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    Ok(set)
}

/// Applies `set` to the calling thread: one system call, safe between fork and exec.
pub fn apply(set: &libc::cpu_set_t) -> std::io::Result<()> {
    // SAFETY: `set` is a valid cpu_set_t of the size passed.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Pins the calling thread (and every thread or process it starts afterwards) to `cpus`.
pub fn pin_to_set(cpus: &[usize]) -> Result<()> {
    apply(&cpu_set(cpus)?).map_err(|e| anyhow::anyhow!("pinning this thread to CPUs {cpus:?}: {e}"))
}

/// Where a pipeline run's threads go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    /// The lock-step thread and the stages (None: left to the kernel).
    pub chain: Option<usize>,
    /// Everything else, the recorder thread (empty: left to the kernel).
    pub others: Vec<usize>,
    /// Every CPU this process may use (a spread controller's set).
    pub all: Vec<usize>,
}

impl Plan {
    /// The CPUs stage `controller` (true for the controller stage) of a run with `agents` agents
    /// is pinned to; `None` leaves it to the kernel.
    pub fn stage_cpus(&self, controller: bool, agents: usize) -> Option<Vec<usize>> {
        let c = self.chain?;
        if controller && agents >= SPREAD_CONTROLLER_AGENTS && self.all.len() > 1 {
            Some(self.all.clone())
        } else {
            Some(vec![c])
        }
    }
}

/// Resolves `placement` for a run with id `run` (nothing is pinned yet). The chain is left to
/// the kernel for `off` or when only one CPU is allowed anyway.
pub fn plan(placement: Placement, run: u64) -> Result<Plan> {
    let allowed = allowed_cpus()?;
    let cpu = match placement {
        Placement::Off => None,
        Placement::Auto if allowed.len() <= 1 => None,
        Placement::Auto => Some(allowed[(run % allowed.len() as u64) as usize]),
        Placement::Cpu(c) if allowed.contains(&c) => Some(c),
        Placement::Cpu(c) => bail!("--cpu {c}: this process may only run on CPUs {allowed:?}"),
    };
    let Some(cpu) = cpu else {
        return Ok(Plan {
            chain: None,
            others: Vec::new(),
            all: allowed,
        });
    };
    let others: Vec<usize> = allowed.iter().copied().filter(|&c| c != cpu).collect();
    Ok(Plan {
        chain: Some(cpu),
        others,
        all: allowed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_placements() {
        assert_eq!("auto".parse::<Placement>(), Ok(Placement::Auto));
        assert_eq!("off".parse::<Placement>(), Ok(Placement::Off));
        assert_eq!("3".parse::<Placement>(), Ok(Placement::Cpu(3)));
        assert!("x".parse::<Placement>().unwrap_err().contains("auto, off"));
    }

    #[test]
    fn pins_a_thread_to_an_allowed_cpu_and_rejects_others() {
        std::thread::spawn(|| {
            let allowed = allowed_cpus().unwrap();
            assert!(!allowed.is_empty());
            let last = *allowed.last().unwrap();
            let p = plan(Placement::Cpu(last), 0).unwrap();
            assert_eq!(p.chain, Some(last));
            assert_eq!(p.others.len(), allowed.len() - 1);
            assert!(!p.others.contains(&last));
            pin_to_set(&[last]).unwrap();
            assert_eq!(allowed_cpus().unwrap(), vec![last]);
            let err = plan(Placement::Cpu(last + 1), 0).unwrap_err().to_string();
            assert!(err.contains("may only run on CPUs"), "{err}");
            assert_eq!(plan(Placement::Off, 0).unwrap().chain, None);
            // Small runs keep every stage on the chain's CPU; a large run's controller spreads.
            assert_eq!(p.stage_cpus(false, 10_000), Some(vec![last]));
            assert_eq!(p.stage_cpus(true, 4), Some(vec![last]));
            let spread = p.stage_cpus(true, SPREAD_CONTROLLER_AGENTS).unwrap();
            let want = if allowed.len() > 1 {
                allowed.clone()
            } else {
                vec![last]
            };
            assert_eq!(spread, want);
            assert_eq!(
                plan(Placement::Off, 0).unwrap().stage_cpus(true, 10_000),
                None
            );
            // Back to the whole set: the thread may move again.
            pin_to_set(&allowed).unwrap();
            assert_eq!(allowed_cpus().unwrap(), allowed);
        })
        .join()
        .unwrap();
    }
}
