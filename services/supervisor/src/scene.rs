//! What the Rerun export shows of one tick ([`Frame`]): the true agents, the estimates and their
//! covariance ellipsoids, the target points, the scan, and the tick's scalars, in 3-D positions
//! (a 2-D model's get z = 0). Built from a live tick ([`Scene::live`]: what `run --rerun` logs)
//! or from a run directory's tables ([`frames_of_dir`]: `export DIR --rerun`), with no Rerun
//! code, so that both are tested without the SDK.

use crate::run_columns as cols;
use crate::table::Table;
use anyhow::{Context, Result, bail};
use nalgebra::{Matrix3, Rotation3, SymmetricEigen, UnitQuaternion};
use rfs::Mixture;
use rfs::run::record::TickRecord;
use std::collections::BTreeMap;
use std::path::Path;

/// Standard deviations an ellipsoid's half sizes span (2 sigma: 86 % of a 2-D Gaussian's mass
/// lies inside, 74 % of a 3-D one's).
pub const N_SIGMA: f64 = 2.0;
/// Weight from which a component of the posterior is drawn as an ellipsoid: the estimates'
/// extraction threshold, so the ellipsoids are the covariances of the extracted estimates.
pub const ELLIPSOID_WEIGHT: f64 = 0.5;

/// A position in the scene.
pub type P3 = [f32; 3];

/// A covariance ellipsoid: its centre, its half sizes along its axes and their rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(not(feature = "rerun"), allow(dead_code))]
pub struct Ellipsoid {
    /// The component's mean position.
    pub center: P3,
    /// [`N_SIGMA`] standard deviations along each principal axis.
    pub half_sizes: P3,
    /// The rotation from the axes to the scene, as a quaternion `[x, y, z, w]`.
    pub rotation: [f32; 4],
}

/// One tick of a recording.
#[derive(Debug, Clone, PartialEq)]
// Only the SDK's logging reads every field (the `rerun` feature).
#[cfg_attr(not(feature = "rerun"), allow(dead_code))]
pub struct Frame {
    /// Tick.
    pub k: u64,
    /// Time, s.
    pub t: f64,
    /// The true agents' positions.
    pub agents: Vec<P3>,
    /// The extracted estimates' positions.
    pub estimates: Vec<P3>,
    /// The posterior's components of weight at least [`ELLIPSOID_WEIGHT`] (`None` from a run
    /// directory, which holds no covariances).
    pub ellipsoids: Option<Vec<Ellipsoid>>,
    /// The desired target points.
    pub targets: Vec<P3>,
    /// The scan, where the sensor measures positions (`None` where the run has no scan on
    /// positions, the scan is not seen (a pipeline's supervisor does not read it) or from a run
    /// directory).
    pub measurements: Option<Vec<P3>>,
    /// The tick's scalars that are finite, by name (`cost`, `true_count`, ...).
    pub scalars: Vec<(&'static str, f64)>,
}

/// The scalar series a frame carries, as named in ticks.csv.
pub const SCALARS: [&str; 6] = [
    "cost",
    cols::TRUE_COUNT,
    cols::EXPECTED_COUNT,
    cols::EXTRACTED_COUNT,
    cols::OSPA,
    cols::MIN_SEPARATION,
];

/// How a run's states map into the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The state's position indices (2 or 3).
    pub position_indices: Vec<usize>,
    /// For each scene axis, the measurement entry that measures it (`None`: not measured).
    pub measured_axes: Option<[Option<usize>; 3]>,
}

impl Scene {
    /// The scene of scenario `s`.
    pub fn of(s: &rfs::scenario::Scenario) -> Result<Self> {
        let position_indices = s.model.position_indices.clone();
        let measured = rfs::stages::build::sensor_model(s)?.map(|m| m.measured);
        Ok(Self::new(position_indices, measured.as_deref()))
    }

    /// The scene of a model with positions `position_indices` and a sensor that measures the
    /// state entries `measured`.
    pub fn new(position_indices: Vec<usize>, measured: Option<&[usize]>) -> Self {
        let measured_axes = measured.map(|m| {
            let mut axes = [None; 3];
            for (a, &i) in position_indices.iter().enumerate().take(3) {
                axes[a] = m.iter().position(|&j| j == i);
            }
            axes
        });
        Self {
            position_indices,
            measured_axes,
        }
    }

    fn position(&self, x: &[f64]) -> P3 {
        let mut p = [0.0; 3];
        for (a, &i) in self.position_indices.iter().enumerate().take(3) {
            p[a] = x.get(i).copied().unwrap_or(f64::NAN) as f32;
        }
        p
    }

    /// The frame of a recorded tick `r` (after the recorder measured its separation), with the
    /// posterior `posterior` and the scan `scan` when the run has them.
    pub fn live(&self, r: &TickRecord, posterior: &Mixture, scan: Option<&[Vec<f64>]>) -> Frame {
        let ellipsoids = (0..posterior.len())
            .filter(|&i| posterior.weight(i) >= ELLIPSOID_WEIGHT)
            .map(|i| self.ellipsoid(posterior.mean(i), posterior.cov(i), posterior.dim()))
            .collect();
        let measurements = match (self.measured_axes, scan) {
            (Some(axes), Some(scan)) if axes.iter().any(Option::is_some) => Some(
                scan.iter()
                    .map(|z| {
                        axes.map(|a| {
                            a.map_or(0.0, |r| z.get(r).copied().unwrap_or(f64::NAN)) as f32
                        })
                    })
                    .collect(),
            ),
            _ => None,
        };
        let scalars = [
            r.cost,
            r.agents.len() as f64,
            r.expected_count,
            r.estimates.len() as f64,
            r.ospa,
            r.min_separation,
        ];
        Frame {
            k: r.k,
            t: r.t,
            agents: r.agents.iter().map(|a| self.position(&a.x)).collect(),
            estimates: r.estimates.iter().map(|x| self.position(x)).collect(),
            ellipsoids: Some(ellipsoids),
            targets: r.targets.iter().map(|p| to_p3(p)).collect(),
            measurements,
            scalars: finite_scalars(scalars),
        }
    }

    /// The ellipsoid of a component with mean `mean` and row-major covariance `cov` (`dim x dim`):
    /// the eigen-decomposition of its position block, the rotation made proper.
    fn ellipsoid(&self, mean: &[f64], cov: &[f64], dim: usize) -> Ellipsoid {
        let pi = &self.position_indices;
        let p = Matrix3::from_fn(|r, c| match (pi.get(r), pi.get(c)) {
            (Some(&i), Some(&j)) if r < 3 && c < 3 => cov[i * dim + j],
            _ => 0.0,
        });
        let (half_sizes, rotation) = axes_of(&p);
        Ellipsoid {
            center: self.position(mean),
            half_sizes,
            rotation,
        }
    }
}

/// [`N_SIGMA`] half sizes and the rotation (quaternion `[x, y, z, w]`) of the symmetric positive
/// semi-definite `p`.
pub fn axes_of(p: &Matrix3<f64>) -> (P3, [f32; 4]) {
    let e = SymmetricEigen::new(*p);
    let mut v = e.eigenvectors;
    if v.determinant() < 0.0 {
        v.set_column(2, &(-v.column(2)));
    }
    let half = e.eigenvalues.map(|l| (N_SIGMA * l.max(0.0).sqrt()) as f32);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(v));
    let c = q.coords;
    (
        [half[0], half[1], half[2]],
        [c.x as f32, c.y as f32, c.z as f32, c.w as f32],
    )
}

fn to_p3(p: &[f64]) -> P3 {
    let mut o = [0.0; 3];
    for (a, v) in p.iter().take(3).enumerate() {
        o[a] = *v as f32;
    }
    o
}

fn finite_scalars(values: [f64; 6]) -> Vec<(&'static str, f64)> {
    SCALARS
        .into_iter()
        .zip(values)
        .filter(|(_, v)| v.is_finite())
        .collect()
}

/// The frames of run directory `dir` (CSV or Parquet tables), one per row of ticks.csv: what
/// the directory holds, so no ellipsoids and no measurements.
pub fn frames_of_dir(dir: &Path) -> Result<Vec<Frame>> {
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).with_context(|| {
            format!("{} is not a run directory (no summary.json)", dir.display())
        })?,
    )
    .with_context(|| format!("{}: summary.json is not JSON", dir.display()))?;
    let pos: Vec<usize> = summary["model"]["position_indices"]
        .as_array()
        .with_context(|| {
            format!(
                "{}: summary.json has no model.position_indices",
                dir.display()
            )
        })?
        .iter()
        .filter_map(|v| v.as_u64().map(|v| v as usize))
        .collect();
    if pos.is_empty() || pos.len() > 3 {
        bail!(
            "{}: summary.json: model.position_indices has {} entries; a scene needs 1 to 3",
            dir.display(),
            pos.len()
        );
    }
    let names = cols::Names::of(&summary);
    let read = |f: &str| Table::read(&dir.join(f));
    let ticks = read("ticks.csv")?;
    let need = |t: &Table, file: &str, c: &str| {
        t.col(c)
            .with_context(|| format!("{}: {file} has no column `{c}`", dir.display()))
    };
    let (kc, tc) = (
        need(&ticks, "ticks.csv", cols::K)?,
        need(&ticks, "ticks.csv", cols::T)?,
    );
    let scalar_cols: Vec<Option<usize>> = SCALARS.iter().map(|c| ticks.col(c)).collect();
    let mut frames: BTreeMap<u64, Frame> = BTreeMap::new();
    for r in &ticks.rows {
        let mut values = [f64::NAN; 6];
        for (v, c) in values.iter_mut().zip(&scalar_cols) {
            *v = c.map_or(f64::NAN, |c| r[c]);
        }
        let k = r[kc] as u64;
        frames.insert(
            k,
            Frame {
                k,
                t: r[tc],
                agents: vec![],
                estimates: vec![],
                ellipsoids: None,
                targets: vec![],
                measurements: None,
                scalars: finite_scalars(values),
            },
        );
    }
    // Per-row positions of a table whose position columns are `names_of(a, i)`.
    let mut add = |file: &str,
                   name_of: &dyn Fn(usize, usize) -> String,
                   put: &mut dyn FnMut(&mut Frame, P3)|
     -> Result<()> {
        let Ok(t) = read(file) else {
            return Ok(()); // a run without estimates or targets
        };
        let k = need(&t, file, cols::K)?;
        let pc: Vec<usize> = pos
            .iter()
            .enumerate()
            .map(|(a, &i)| need(&t, file, &name_of(a, i)))
            .collect::<Result<_>>()?;
        for row in &t.rows {
            let mut p = [0.0f32; 3];
            for (a, &c) in pc.iter().enumerate() {
                p[a] = row[c] as f32;
            }
            let Some(f) = frames.get_mut(&(row[k] as u64)) else {
                bail!(
                    "{}: {file}: tick {} is not in ticks.csv",
                    dir.display(),
                    row[k]
                );
            };
            put(f, p);
        }
        Ok(())
    };
    add("agents.csv", &|_, i| names.state(i), &mut |f, p| {
        f.agents.push(p)
    })?;
    add("estimates.csv", &|_, i| names.state(i), &mut |f, p| {
        f.estimates.push(p)
    })?;
    add("targets.csv", &|a, i| names.target(a, i), &mut |f, p| {
        f.targets.push(p)
    })?;
    Ok(frames.into_values().collect())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// `R diag(h^2) R^T = N^2 P`: the ellipsoid is the covariance, for any orientation.
    #[test]
    fn ellipsoid_axes_reproduce_the_covariance() {
        let mut seed = 7u64;
        let mut u = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for _ in 0..50 {
            let a = Matrix3::from_fn(|_, _| u());
            let p = a * a.transpose() + Matrix3::identity() * 0.01;
            let (h, q) = axes_of(&p);
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[3] as f64,
                q[0] as f64,
                q[1] as f64,
                q[2] as f64,
            ));
            let r = q.to_rotation_matrix().into_inner();
            let d = Matrix3::from_diagonal(&nalgebra::Vector3::new(
                (h[0] as f64).powi(2),
                (h[1] as f64).powi(2),
                (h[2] as f64).powi(2),
            ));
            let back = r * d * r.transpose() / (N_SIGMA * N_SIGMA);
            assert!((back - p).norm() < 1e-5 * p.norm(), "{back} != {p}");
        }
    }

    #[test]
    fn a_plane_covariance_is_a_flat_ellipse_in_the_plane() {
        let s = Scene::new(vec![0, 1], Some(&[0, 1]));
        let mut m = Mixture::new(4).unwrap();
        let cov = [
            4.0, 0.0, 0.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, 9.0, 0.0, //
            0.0, 0.0, 0.0, 9.0,
        ];
        m.push(0.9, &[1.0, 2.0, 0.0, 0.0], &cov).unwrap();
        m.push(0.2, &[5.0, 5.0, 0.0, 0.0], &cov).unwrap();
        let e = s.ellipsoid(m.mean(0), m.cov(0), 4);
        let mut h = e.half_sizes;
        h.sort_by(f32::total_cmp);
        assert_eq!(h, [0.0, 2.0, 4.0]);
        assert_eq!(e.center, [1.0, 2.0, 0.0]);
        // Only the heavy component is drawn, and the scan maps onto x-y.
        let r = TickRecord {
            k: 3,
            t: 0.3,
            ..Default::default()
        };
        let f = s.live(&r, &m, Some(&[vec![7.0, 8.0]]));
        assert_eq!(f.ellipsoids.map(|e| e.len()), Some(1));
        assert_eq!(f.measurements, Some(vec![[7.0, 8.0, 0.0]]));
        // No sensor on the positions, or no scan seen: no measurements drawn.
        let blind = Scene::new(vec![0, 1], Some(&[2]));
        assert_eq!(blind.live(&r, &m, Some(&[vec![7.0]])).measurements, None);
        assert_eq!(s.live(&r, &m, None).measurements, None);
    }

    /// Collects the frames of a live run.
    pub(crate) struct Collect(pub Scene, pub std::sync::Arc<std::sync::Mutex<Vec<Frame>>>);

    impl rfs::run::TickObserver for Collect {
        fn observe(
            &mut self,
            r: &TickRecord,
            posterior: &Mixture,
            scan: Option<&[Vec<f64>]>,
        ) -> rfs::Result<()> {
            self.1.lock().unwrap().push(self.0.live(r, posterior, scan));
            Ok(())
        }
        fn finish(&mut self) -> rfs::Result<()> {
            Ok(())
        }
    }

    /// A scratch directory under the system's temporary one, removed on drop.
    pub(crate) struct Scratch(pub std::path::PathBuf);

    impl Scratch {
        pub fn new(tag: &str) -> Self {
            let d = std::env::temp_dir().join(format!("rfs-{tag}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).unwrap();
            Self(d)
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A short imperfect-information run, in process, its live frames collected.
    pub(crate) fn live_run(dir: &Path, steps: u64) -> (rfs::scenario::Scenario, Vec<Frame>) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cw77_imperfect.toml");
        let s = rfs::scenario::Scenario::load(&path, &[format!("steps={steps}")]).unwrap();
        let frames = std::sync::Arc::new(std::sync::Mutex::new(vec![]));
        let o = Collect(Scene::of(&s).unwrap(), frames.clone());
        rfs::run::run_in_process_as(
            &s,
            &dir.join("run"),
            std::sync::Arc::new(rfs::run::tables::Csv),
            &mut |_, _| {},
            &|| None,
            Some(Box::new(o)),
        )
        .unwrap();
        let f = frames.lock().unwrap().clone();
        (s, f)
    }

    /// What `export DIR` shows is what the live run showed, less what the directory does not hold.
    #[test]
    fn a_run_directory_gives_the_live_frames() {
        let tmp = Scratch::new("scene");
        let (s, live) = live_run(&tmp.0, 6);
        assert_eq!(live.len(), 7);
        let from_dir = frames_of_dir(&tmp.0.join("run")).unwrap();
        assert_eq!(from_dir.len(), live.len());
        for (l, d) in live.iter().zip(&from_dir) {
            assert_eq!((l.k, l.t), (d.k, d.t));
            assert_eq!(l.agents, d.agents, "tick {}", l.k);
            assert_eq!(l.estimates, d.estimates, "tick {}", l.k);
            assert_eq!(l.targets, d.targets, "tick {}", l.k);
            assert_eq!(l.scalars, d.scalars, "tick {}", l.k);
            assert!(d.ellipsoids.is_none() && d.measurements.is_none());
            // Live: the scan (detections and clutter) and an ellipsoid per extracted estimate
            // (the GM-PHD extracts round(w) estimates of a component of weight w >= 0.5).
            assert!(l.measurements.as_ref().is_some_and(|m| !m.is_empty()));
            let e = l.ellipsoids.as_ref().unwrap();
            assert!(!e.is_empty() && e.len() <= l.estimates.len());
            assert!(e.iter().all(|e| e.half_sizes.iter().all(|h| *h > 0.0)));
            assert_eq!(l.agents.len(), l.scalars[1].1 as usize);
        }
        assert!(s.spec.sensor.is_some());
    }
}
