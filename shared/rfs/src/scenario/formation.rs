//! `[desired]` formations: target points listed inline or read from a file, the built-in
//! patterns, and keyframes (a sequence of formations switched or blended over time).
//!
//! A points file is CSV with a header naming its columns `x`, `y` and, for three position axes,
//! optionally `z` (a planar formation has z = 0), or JSON lines of positions (`[x, y]`,
//! `[x, y, z]` or `{"x": .., "y": .., "z": ..}` per line); `#` starts a comment line in either.
//! Errors name the file and the line.

use super::checks::{KeyProblem, check_magnitude};
use super::patterns;
use super::spec::{DesiredSpec, PatternKind, PointsSpec, ScenarioSpec};
use crate::error::{Problem, problem};
use std::path::{Path, PathBuf};

/// Each formation's first tick and its points, in tick order.
pub type Keyframes = Vec<(u64, Vec<Vec<f64>>)>;

/// The largest points file read (a million 3-D points in CSV is about 60 MB).
pub const MAX_POINTS_FILE_BYTES: u64 = 256 << 20;

/// Where a points file named in the scenario `scenario_file` is: relative paths from the
/// scenario's directory (from the working directory for a scenario that is not a file).
pub fn resolve(scenario_file: &str, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    match Path::new(scenario_file).parent() {
        Some(dir) if Path::new(scenario_file).is_file() => dir.join(p),
        _ => p.to_path_buf(),
    }
}

/// The points of a points file, each with `np` coordinates, or `file:line: problem`.
pub fn read_points(path: &Path, np: usize) -> std::result::Result<Vec<Vec<f64>>, Problem> {
    let name = path.display().to_string();
    crate::phd::io::check_regular_file(path, MAX_POINTS_FILE_BYTES).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
    let lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let mut lines = lines.peekable();
    let first = lines
        .peek()
        .map(|(_, l)| *l)
        .ok_or_else(|| format!("{name}: no points (the file is empty)"))?;
    let at = |line: usize, p: String| problem!("{name}:{line}: {p}");
    let mut points = Vec::new();
    if first.starts_with('[') || first.starts_with('{') {
        for (line, l) in lines {
            let v: serde_json::Value =
                serde_json::from_str(l).map_err(|e| at(line, format!("not JSON: {e}")))?;
            let coords: Vec<(String, &serde_json::Value)> = match &v {
                serde_json::Value::Array(a) => a
                    .iter()
                    .enumerate()
                    .map(|(i, x)| (["x", "y", "z"].get(i).unwrap_or(&"?").to_string(), x))
                    .collect(),
                serde_json::Value::Object(o) => {
                    if let Some(k) = o.keys().find(|k| !["x", "y", "z"].contains(&k.as_str())) {
                        return Err(at(
                            line,
                            format!("unknown key {k:?} (expected \"x\", \"y\", \"z\")"),
                        ));
                    }
                    ["x", "y", "z"]
                        .iter()
                        .filter_map(|k| o.get(*k).map(|x| (k.to_string(), x)))
                        .collect()
                }
                _ => {
                    return Err(at(
                        line,
                        "expected a position: [x, y(, z)] or {\"x\": .., \"y\": ..}".into(),
                    ));
                }
            };
            let mut p = Vec::with_capacity(coords.len());
            for (axis, x) in coords {
                let x = x
                    .as_f64()
                    .ok_or_else(|| at(line, format!("{axis} is {x}: not a number")))?;
                p.push(x);
            }
            points.push(fit(p, np).map_err(|e| at(line, e.0))?);
        }
    } else {
        let (_, header) = lines.next().expect("peeked");
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_lowercase()).collect();
        let col = |c: &str| cols.iter().position(|h| h == c);
        if let Some(h) = cols.iter().find(|h| !["x", "y", "z"].contains(&h.as_str())) {
            return Err(at(
                1,
                format!("unknown column {h:?}: the header names the columns x, y and optionally z"),
            ));
        }
        let (Some(cx), Some(cy)) = (col("x"), col("y")) else {
            return Err(at(
                1,
                format!("the header {header:?} lacks the column x or y"),
            ));
        };
        let cz = col("z");
        for (line, l) in lines {
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if fields.len() != cols.len() {
                return Err(at(
                    line,
                    format!("has {} fields, the header {}", fields.len(), cols.len()),
                ));
            }
            let num = |c: usize| -> std::result::Result<f64, Problem> {
                fields[c].parse::<f64>().map_err(|_| {
                    at(
                        line,
                        format!("{} is {:?}: not a number", cols[c], fields[c]),
                    )
                })
            };
            let mut p = vec![num(cx)?, num(cy)?];
            if let Some(cz) = cz {
                p.push(num(cz)?);
            }
            points.push(fit(p, np).map_err(|e| at(line, e.0))?);
        }
    }
    if points.is_empty() {
        return Err(problem!("{name}: no points (only a header)"));
    }
    Ok(points)
}

/// A position read from a file as one of `np` coordinates (a planar point gets z = 0).
fn fit(mut p: Vec<f64>, np: usize) -> std::result::Result<Vec<f64>, Problem> {
    if let Some(i) = p.iter().position(|x| !x.is_finite()) {
        return Err(problem!(
            "{} is {}: every coordinate must be finite",
            ["x", "y", "z"][i.min(2)],
            p[i]
        ));
    }
    if p.len() == np {
        return Ok(p);
    }
    if p.len() == 2 && np == 3 {
        p.push(0.0);
        return Ok(p);
    }
    Err(problem!(
        "has {} coordinates, the model has {np} position axes",
        p.len()
    ))
}

/// The points of one formation: the listed or file points, scaled by `scale / 10` when read
/// from a file, then the pattern's. `key` names the table (`desired`, `desired.keyframes[1]`).
pub fn points(
    scenario_file: &str,
    key: &str,
    listed: &PointsSpec,
    pattern: Option<PatternKind>,
    pattern_count: Option<usize>,
    scale: f64,
    np: usize,
) -> std::result::Result<Vec<Vec<f64>>, KeyProblem> {
    let bad = |k: &str, p: String| (format!("{key}.{k}"), p);
    let mut out: Vec<Vec<f64>> = match listed {
        PointsSpec::List(list) => {
            for (i, p) in list.iter().enumerate() {
                if p.len() != np {
                    return Err(bad(
                        &format!("points[{i}]"),
                        format!(
                            "has {} coordinates, the model has {np} position axes",
                            p.len()
                        ),
                    ));
                }
                crate::error::ensure_finite("point", p)
                    .map_err(|e| bad(&format!("points[{i}]"), e.to_string()))?;
            }
            list.clone()
        }
        PointsSpec::File(name) => {
            let path = resolve(scenario_file, name);
            let mut pts = read_points(&path, np).map_err(|p| bad("points", p.into()))?;
            let f = scale / 10.0;
            pts.iter_mut().flatten().for_each(|x| *x *= f);
            for (i, p) in pts.iter().enumerate() {
                check_magnitude(&format!("{key}.points"), p)
                    .map_err(|(k, e)| (k, format!("{name}, point {}: {e}", i + 1)))?;
            }
            pts
        }
    };
    if pattern_count.is_some()
        && !matches!(
            pattern,
            Some(PatternKind::Star | PatternKind::Grid | PatternKind::Ring | PatternKind::Shell)
        )
    {
        let what = match pattern {
            Some(p) => format!("\"{}\" has a fixed number of points", p.name()),
            None => "there is no pattern".to_string(),
        };
        return Err(bad(
            "pattern_count",
            format!(
                "{what}: only the \"star\", \"grid\", \"ring\" and \"shell\" patterns take a point count"
            ),
        ));
    }
    let Some(pat) = pattern else {
        return Ok(out);
    };
    let planar = |xy: Vec<[f64; 2]>| -> Vec<Vec<f64>> {
        xy.into_iter()
            .map(|[x, y]| {
                let mut p = vec![0.0; np];
                p[0] = x;
                p[1] = y;
                p
            })
            .collect()
    };
    let spatial = |xyz: Vec<[f64; 3]>| -> Vec<Vec<f64>> {
        xyz.into_iter().map(|p| p[..np].to_vec()).collect()
    };
    if pat == PatternKind::Shell && np < 3 {
        return Err(bad(
            "pattern",
            format!("shell is spatial: it needs 3 position axes, the model has {np}"),
        ));
    }
    if np < 2 {
        return Err(bad(
            "pattern",
            format!(
                "{} is planar: it needs 2 or 3 position axes, the model has {np}",
                pat.name()
            ),
        ));
    }
    let count = || match pattern_count {
        Some(n) if n > 0 => Ok(n),
        Some(_) => Err(bad("pattern_count", "must be at least 1".into())),
        None => Err(bad(
            "pattern_count",
            format!(
                "pattern \"{}\" needs pattern_count (the number of points)",
                pat.name()
            ),
        )),
    };
    out.extend(match pat {
        PatternKind::Star77 => planar(patterns::star77(scale)),
        PatternKind::Star => planar(patterns::star(count()?, scale)),
        PatternKind::Grid => spatial(patterns::grid(count()?, scale)),
        PatternKind::Ring => spatial(patterns::ring(count()?, scale)),
        PatternKind::Shell => spatial(patterns::shell(count()?, scale)),
    });
    Ok(out)
}

/// Names every points file of `spec` by its absolute path, so that the scenario as run (a run
/// directory's `scenario.toml`) reads the same files from anywhere.
pub fn pin_paths(spec: &mut ScenarioSpec, scenario_file: &str) {
    let pin = |p: &mut PointsSpec| {
        if let PointsSpec::File(name) = p {
            let path = resolve(scenario_file, name);
            *name = std::path::absolute(&path)
                .unwrap_or(path)
                .display()
                .to_string();
        }
    };
    if let Some(d) = spec.desired.as_mut() {
        pin(&mut d.points);
        d.keyframes.iter_mut().for_each(|kf| pin(&mut kf.points));
    }
}

/// The star's point count against the agents (other formations may have more points than agents).
pub(super) fn check_size(
    pattern: Option<PatternKind>,
    count: Option<usize>,
    agents: usize,
    key: &str,
) -> std::result::Result<(), KeyProblem> {
    let n = count.unwrap_or(0);
    if pattern == Some(PatternKind::Star) && n > agents {
        return Err((
            format!("{key}.pattern_count"),
            format!("{n} target points but the swarm has at most {agents} agents to cover them"),
        ));
    }
    Ok(())
}

/// `[desired] keyframes`: each formation's first tick and points. The first is at tick 0, the
/// ticks increase and stay within the run, every formation has the first's number of points, and
/// `points` and `pattern` are left out beside them.
pub(super) fn keyframes(
    file: &str,
    spec: &ScenarioSpec,
    desired: &DesiredSpec,
    np: usize,
    agents: usize,
) -> std::result::Result<Keyframes, KeyProblem> {
    let bad = |k: String, p: String| Err((k, p));
    if !desired.points.is_empty_list() || desired.pattern.is_some() {
        return bad(
            "desired.keyframes".into(),
            "give the formations either as keyframes or as desired.points / desired.pattern, not both"
                .into(),
        );
    }
    let mut out: Keyframes = Vec::new();
    for (i, kf) in desired.keyframes.iter().enumerate() {
        let key = format!("desired.keyframes[{i}]");
        if i == 0 && kf.k != 0 {
            return bad(
                format!("{key}.k"),
                format!("is {}: the first keyframe is at k = 0", kf.k),
            );
        }
        if let Some((prev, _)) = out.last()
            && kf.k <= *prev
        {
            return bad(
                format!("{key}.k"),
                format!(
                    "is {}: keyframes are in increasing k (the one before is at {prev})",
                    kf.k
                ),
            );
        }
        if kf.k > spec.steps as u64 {
            return bad(
                format!("{key}.k"),
                format!("is {}: after the last step ({})", kf.k, spec.steps),
            );
        }
        let points = points(
            file,
            &key,
            &kf.points,
            kf.pattern,
            kf.pattern_count,
            desired.pattern_scale,
            np,
        )?;
        if points.is_empty() {
            return bad(key, "no target points: give points or pattern".into());
        }
        check_size(kf.pattern, kf.pattern_count, agents, &key)?;
        if let Some((_, first)) = out.first()
            && points.len() != first.len()
        {
            let what = match &kf.points {
                PointsSpec::File(f) => format!("{f} gives"),
                PointsSpec::List(_) => "it has".to_string(),
            };
            return bad(
                format!("{key}.points"),
                format!(
                    "{what} {} points, the first keyframe {}: every formation needs the same number of points",
                    points.len(),
                    first.len()
                ),
            );
        }
        out.push((kf.k, points));
    }
    Ok(out)
}
