//! The Rerun export: `run --rerun FILE.rrd` / `--rerun-connect [URL]` log every tick as it is
//! recorded, `export DIR --rerun FILE.rrd` a run directory's ticks ([`crate::scene`] builds the
//! frames). Entities, each one batch per tick on the `tick` timeline (and `t`, in seconds):
//!
//! - `world/agents`, `world/estimates`, `world/targets`, `world/measurements`: `Points3D`;
//! - `world/covariances`: `Ellipsoids3D`, the 2-sigma ellipsoids of the estimates;
//! - `metrics/...`: `Scalars` (distance, counts, OSPA, closest pair);
//!
//! with a blueprint: the 3-D view beside the time series. The SDK is behind the `rerun` cargo
//! feature (off by default, as it doubles a clean build); without it the options say how to get it.

use crate::scene::{Frame, Scene};
use anyhow::Result;
use rfs::scenario::Scenario;
use std::path::{Path, PathBuf};

/// The viewer's default address (`rerun` listens there): what `--rerun-connect` without a value
/// connects to.
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Where a run's recording goes.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RerunArgs {
    /// Write a Rerun recording of the run to FILE.rrd (agents, estimates with covariances,
    /// targets, measurements, the scalar series); open it with `rerun FILE.rrd` (viewer 0.36).
    /// Needs the supervisor built with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// Stream the run live to a Rerun viewer at URL instead [default: the viewer's own address,
    /// rerun+http://127.0.0.1:9876/proxy]. Needs `--features rerun`.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_URL, conflicts_with = "rerun")]
    pub rerun_connect: Option<String>,
}

impl RerunArgs {
    /// Whether a recording was asked for.
    pub fn wanted(&self) -> bool {
        self.rerun.is_some() || self.rerun_connect.is_some()
    }
}

/// The observer that logs a run of `s` as `args` say (`None`: no recording asked for).
pub fn observer(args: &RerunArgs, s: &Scenario) -> Result<Option<Box<dyn rfs::run::TickObserver>>> {
    if !args.wanted() {
        return Ok(None);
    }
    let scene = Scene::of(s)?;
    let rec = sdk::Recording::open(args, &s.name)?;
    Ok(Some(Box::new(Live { scene, rec })))
}

/// Logs the run directory `dir` as `args` say.
pub fn export(dir: &Path, args: &RerunArgs) -> Result<()> {
    if !args.wanted() {
        anyhow::bail!("export: nothing to export to: give --rerun FILE.rrd or --rerun-connect");
    }
    let frames = crate::scene::frames_of_dir(dir)?;
    let name = dir
        .file_name()
        .map_or("run".into(), |n| n.to_string_lossy().into_owned());
    let mut rec = sdk::Recording::open(args, &name)?;
    for f in &frames {
        rec.log(f)?;
    }
    rec.finish()?;
    tracing::info!(
        "exported {} ticks of {} (no covariances or measurements: a run directory does not hold them; `run --rerun` logs them live)",
        frames.len(),
        dir.display()
    );
    Ok(())
}

/// Logs each tick of a live run.
struct Live {
    scene: Scene,
    rec: sdk::Recording,
}

impl rfs::run::TickObserver for Live {
    fn observe(
        &mut self,
        r: &rfs::run::record::TickRecord,
        posterior: &rfs::Mixture,
        scan: Option<&[Vec<f64>]>,
    ) -> rfs::Result<()> {
        let frame = self.scene.live(r, posterior, scan);
        self.rec.log(&frame).map_err(rerun_err)
    }

    fn finish(&mut self) -> rfs::Result<()> {
        self.rec.finish().map_err(rerun_err)
    }
}

/// The entity of a frame's scalar `name` (ticks.csv's name): `metrics/cost`,
/// `metrics/count/{true, expected, extracted}`, `metrics/error/{ospa, min_separation}`.
#[cfg_attr(not(feature = "rerun"), allow(dead_code))]
fn scalar_path(name: &str) -> String {
    match name {
        "cost" => "metrics/cost".into(),
        "ospa" | "min_separation" => format!("metrics/error/{name}"),
        n => format!("metrics/count/{}", n.trim_end_matches("_count")),
    }
}

fn rerun_err(e: anyhow::Error) -> rfs::RfsError {
    rfs::RfsError::invalid("rerun", format!("{e:#}"))
}

#[cfg(feature = "rerun")]
mod sdk {
    use super::{Frame, RerunArgs, scalar_path};
    use anyhow::{Context, Result};
    use rerun::blueprint as bp;
    use std::path::PathBuf;

    /// A recording stream: a file or a viewer. A file is written as `FILE.rrd.partial` and
    /// renamed when the run ends, so a failed run leaves no recording behind.
    pub struct Recording {
        stream: rerun::RecordingStream,
        what: String,
        /// The file being written and its final name.
        file: Option<(PathBuf, PathBuf)>,
    }

    impl Drop for Recording {
        fn drop(&mut self) {
            if let Some((partial, _)) = self.file.take() {
                let _ = std::fs::remove_file(partial);
            }
        }
    }

    /// The 3-D view (two thirds of the width) beside the three time series, the time line on
    /// the `tick` timeline following the latest tick; the side panels folded away (the time
    /// panel to its one-line bar).
    fn blueprint() -> bp::Blueprint {
        use rerun::blueprint::components::{PanelState, PlayState};
        bp::Blueprint::new(
            bp::Horizontal::new([
                bp::Spatial3DView::new("Swarm").with_origin("/world").into(),
                bp::Vertical::new([
                    bp::TimeSeriesView::new("Distance to the formation")
                        .with_origin("/metrics/cost")
                        .into(),
                    bp::TimeSeriesView::new("Agents: true, expected, extracted")
                        .with_origin("/metrics/count")
                        .into(),
                    bp::TimeSeriesView::new("OSPA, closest pair (m)")
                        .with_origin("/metrics/error")
                        .into(),
                ])
                .into(),
            ])
            .with_column_shares([2.0, 1.0]),
        )
        .with_blueprint_panel(bp::BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(bp::SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            bp::TimePanel::new()
                .with_state(PanelState::Collapsed)
                .with_timeline("tick")
                .with_play_state(PlayState::Following),
        )
    }

    impl Recording {
        /// Opens the file or connects to the viewer that `args` name.
        pub fn open(args: &RerunArgs, name: &str) -> Result<Self> {
            let builder = rerun::RecordingStreamBuilder::new("rfs-swarm")
                .recording_name(name)
                .with_blueprint(blueprint());
            match (&args.rerun, &args.rerun_connect) {
                (Some(path), _) => {
                    let mut partial = path.clone().into_os_string();
                    partial.push(".partial");
                    let partial = PathBuf::from(partial);
                    let stream = builder
                        .save(&partial)
                        .with_context(|| format!("--rerun {}", path.display()))?;
                    Ok(Self {
                        stream,
                        what: path.display().to_string(),
                        file: Some((partial, path.clone())),
                    })
                }
                (None, Some(url)) => Ok(Self {
                    stream: builder
                        .connect_grpc_opts(url.clone())
                        .with_context(|| format!("--rerun-connect {url}"))?,
                    what: url.clone(),
                    file: None,
                }),
                (None, None) => anyhow::bail!("no Rerun recording asked for"),
            }
        }

        /// Logs one tick.
        pub fn log(&mut self, f: &Frame) -> Result<()> {
            let r = &self.stream;
            r.set_time_sequence("tick", f.k as i64);
            r.set_duration_secs("t", f.t);
            let points = |p: &[[f32; 3]], radius: f32, rgb: [u8; 3]| {
                rerun::Points3D::new(p.iter().copied())
                    .with_radii([rerun::Radius::new_ui_points(radius)])
                    .with_colors([rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])])
            };
            let ctx = |e: &str| format!("{}: logging {e} of tick {}", self.what, f.k);
            r.log("world/agents", &points(&f.agents, 2.5, [40, 110, 220]))
                .with_context(|| ctx("agents"))?;
            r.log(
                "world/estimates",
                &points(&f.estimates, 2.0, [240, 120, 20]),
            )
            .with_context(|| ctx("estimates"))?;
            r.log("world/targets", &points(&f.targets, 1.5, [40, 170, 60]))
                .with_context(|| ctx("targets"))?;
            if let Some(m) = &f.measurements {
                r.log("world/measurements", &points(m, 1.0, [150, 150, 150]))
                    .with_context(|| ctx("measurements"))?;
            }
            if let Some(e) = &f.ellipsoids {
                let ellipsoids = rerun::Ellipsoids3D::from_centers_and_half_sizes(
                    e.iter().map(|e| e.center),
                    e.iter().map(|e| e.half_sizes),
                )
                .with_quaternions(e.iter().map(|e| rerun::Quaternion::from_xyzw(e.rotation)))
                .with_colors([rerun::Color::from_unmultiplied_rgba(240, 120, 20, 110)])
                .with_fill_mode(rerun::FillMode::MajorWireframe);
                r.log("world/covariances", &ellipsoids)
                    .with_context(|| ctx("covariances"))?;
            }
            for (name, v) in &f.scalars {
                r.log(scalar_path(name), &rerun::Scalars::single(*v))
                    .with_context(|| ctx(name))?;
            }
            Ok(())
        }

        /// Flushes what is buffered (the file is complete, the viewer has it) and gives the
        /// file its name.
        /// A viewer that cannot be reached is a warning: the run directory is the run's result.
        pub fn finish(&mut self) -> Result<()> {
            let flushed = self
                .stream
                .flush_blocking()
                .with_context(|| format!("{}: flushing the recording", self.what));
            if let (Err(e), None) = (&flushed, &self.file) {
                tracing::warn!("--rerun-connect: the viewer did not get the run: {e:#}");
                return Ok(());
            }
            flushed?;
            if let Some((partial, path)) = self.file.take() {
                std::fs::rename(&partial, &path).with_context(|| {
                    format!(
                        "--rerun: renaming {} to {}",
                        partial.display(),
                        path.display()
                    )
                })?;
                tracing::info!("wrote the Rerun recording {}", path.display());
            }
            Ok(())
        }
    }
}

#[cfg(not(feature = "rerun"))]
mod sdk {
    use super::{Frame, RerunArgs};
    use anyhow::Result;

    /// Stands in for the SDK's recording stream: opening one fails and says how to get it.
    pub enum Recording {}

    impl Recording {
        pub fn open(args: &RerunArgs, _name: &str) -> Result<Self> {
            let option = if args.rerun.is_some() {
                "--rerun"
            } else {
                "--rerun-connect"
            };
            anyhow::bail!(
                "{option}: this supervisor was built without the Rerun export; build it with `cargo build --release -p supervisor --features rerun` (README, \"A 3-D view over time\")"
            )
        }

        pub fn log(&mut self, _: &Frame) -> Result<()> {
            match *self {}
        }

        pub fn finish(&mut self) -> Result<()> {
            match *self {}
        }
    }
}

/// The read-back of what was logged (needs the SDK's decoder: `--features rerun`).
#[cfg(all(test, feature = "rerun"))]
mod tests {
    use super::*;
    use crate::scene::tests::{Collect, Scratch, live_run};
    use rerun::external::re_log_encoding::rrd::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    use rerun::{ComponentIdentifier, TimelineName};
    use std::collections::BTreeMap;

    type Counts = BTreeMap<String, BTreeMap<i64, usize>>;

    /// Per entity and tick, the number of instances logged (points, ellipsoids, scalars), and
    /// whether the file holds a blueprint.
    fn read_back(path: &Path) -> (Counts, bool) {
        let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
        let tick = TimelineName::from_static_str("tick");
        let components = [
            ComponentIdentifier::from_static_str("Points3D:positions"),
            ComponentIdentifier::from_static_str("Ellipsoids3D:centers"),
            ComponentIdentifier::from_static_str("Scalars:scalars"),
        ];
        let (mut out, mut blueprint) = (Counts::new(), false);
        for msg in DecoderApp::decode_lazy(file) {
            let LogMsg::ArrowMsg(store, arrow) = msg.unwrap() else {
                continue;
            };
            if store.kind() != rerun::StoreKind::Recording {
                blueprint = true;
                continue;
            }
            let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
            if chunk.is_static() || !chunk.timelines().contains_key(&tick) {
                continue;
            }
            // The batcher merges ticks into chunks: count rows, not chunks.
            for c in components {
                for ((t, _), span) in chunk
                    .iter_component_indices(tick, c)
                    .zip(chunk.iter_component_offsets(c))
                {
                    *out.entry(chunk.entity_path().to_string())
                        .or_default()
                        .entry(t.as_i64())
                        .or_default() += span.len;
                }
            }
        }
        (out, blueprint)
    }

    /// What the frames say each entity holds at each tick.
    fn expected(frames: &[Frame]) -> Counts {
        let mut c = Counts::new();
        for f in frames {
            let k = f.k as i64;
            let mut put = |e: &str, n: usize| {
                c.entry(e.to_string()).or_default().insert(k, n);
            };
            put("/world/agents", f.agents.len());
            put("/world/estimates", f.estimates.len());
            put("/world/targets", f.targets.len());
            if let Some(m) = &f.measurements {
                put("/world/measurements", m.len());
            }
            if let Some(e) = &f.ellipsoids {
                put("/world/covariances", e.len());
            }
            for (name, _) in &f.scalars {
                let path = format!("/{}", scalar_path(name));
                c.entry(path).or_default().insert(k, 1);
            }
        }
        c
    }

    struct Tee(Collect, Live);

    impl rfs::run::TickObserver for Tee {
        fn observe(
            &mut self,
            r: &rfs::run::record::TickRecord,
            posterior: &rfs::Mixture,
            scan: Option<&[Vec<f64>]>,
        ) -> rfs::Result<()> {
            self.0.observe(r, posterior, scan)?;
            self.1.observe(r, posterior, scan)
        }
        fn finish(&mut self) -> rfs::Result<()> {
            self.1.finish()
        }
    }

    #[test]
    fn a_live_recording_holds_every_tick_with_the_right_counts() {
        let tmp = Scratch::new("rerun-live");
        let rrd = tmp.0.join("live.rrd");
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cw77_imperfect.toml");
        let s = Scenario::load(&path, &["steps=8".into()]).unwrap();
        let args = RerunArgs {
            rerun: Some(rrd.clone()),
            rerun_connect: None,
        };
        let frames = std::sync::Arc::new(std::sync::Mutex::new(vec![]));
        let live = Live {
            scene: Scene::of(&s).unwrap(),
            rec: sdk::Recording::open(&args, "live").unwrap(),
        };
        let tee = Tee(Collect(Scene::of(&s).unwrap(), frames.clone()), live);
        rfs::run::run_in_process_as(
            &s,
            &tmp.0.join("run"),
            std::sync::Arc::new(rfs::run::tables::Csv),
            &mut |_, _| {},
            &|| None,
            Some(Box::new(tee)),
        )
        .unwrap();
        assert!(!tmp.0.join("live.rrd.partial").exists());
        let (counts, blueprint) = read_back(&rrd);
        let frames = frames.lock().unwrap().clone();
        assert_eq!(frames.len(), 9);
        assert!(blueprint, "no blueprint in {}", rrd.display());
        let want = expected(&frames);
        for e in [
            "/world/agents",
            "/world/measurements",
            "/world/covariances",
            "/metrics/cost",
        ] {
            assert_eq!(want[e].len(), 9, "{e}: not in every tick");
        }
        assert_eq!(counts, want);
    }

    #[test]
    fn an_exported_directory_holds_its_ticks() {
        let tmp = Scratch::new("rerun-export");
        let (_, live) = live_run(&tmp.0, 5);
        let rrd = tmp.0.join("export.rrd");
        let args = RerunArgs {
            rerun: Some(rrd.clone()),
            rerun_connect: None,
        };
        export(&tmp.0.join("run"), &args).unwrap();
        let (counts, _) = read_back(&rrd);
        let from_dir = crate::scene::frames_of_dir(&tmp.0.join("run")).unwrap();
        assert_eq!(counts, expected(&from_dir));
        assert_eq!(counts["/world/agents"].len(), live.len());
        assert!(!counts.contains_key("/world/measurements"));
    }

    #[test]
    fn a_failed_run_leaves_no_recording() {
        let tmp = Scratch::new("rerun-fail");
        let rrd = tmp.0.join("x.rrd");
        let args = RerunArgs {
            rerun: Some(rrd.clone()),
            rerun_connect: None,
        };
        drop(sdk::Recording::open(&args, "x").unwrap());
        assert!(!rrd.exists() && !tmp.0.join("x.rrd.partial").exists());
    }
}
