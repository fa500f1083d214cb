//! `monitor --iox2-config`: the iceoryx2 configuration of a run, for iceoryx2's own `iox2` tool.
//!
//! A run's services and nodes live under the run's iceoryx2 prefix (`rfs_<id>_`, see
//! [`wire::RunId::config`]); `iox2` uses the default prefix unless a config file says otherwise.
//! `iox2` (iceoryx2-cli 0.10) has no option naming a config file: like every iceoryx2 program
//! that uses the global config, it loads the first of `./config/iceoryx2.toml` (below its
//! working directory), `~/.config/iceoryx2/iceoryx2.toml` and `/etc/iceoryx2/iceoryx2.toml`.
//! So the config is written as `DIR/config/iceoryx2.toml` and `iox2` is run from `DIR`, which
//! changes nothing for any other iceoryx2 program.

use std::path::{Path, PathBuf};

use wire::RunId;

/// First line of every file written here: an existing file without it is not overwritten.
const MARK: &str = "# iceoryx2 config of rfs-swarm run ";

/// The run's iceoryx2 config as TOML (all of it, the run's prefix included), with a header.
pub fn toml_of(run: RunId) -> anyhow::Result<String> {
    let cfg = run.config()?;
    let body = toml::to_string_pretty(&cfg)
        .map_err(|e| anyhow::anyhow!("serialising the iceoryx2 config: {e}"))?;
    Ok(format!(
        "{MARK}{} (prefix {}), written by `monitor --iox2-config`.\n\
         # iox2 reads it as config/iceoryx2.toml below its working directory.\n{body}",
        run.env_value(),
        run.prefix()
    ))
}

/// Where the config goes without `--iox2-dir`: `<tmp>/rfs-<id>-iox2`.
pub fn default_dir(run: RunId) -> PathBuf {
    std::env::temp_dir().join(format!("rfs-{}-iox2", run.env_value()))
}

/// The file `iox2` run from `dir` loads.
pub fn file_in(dir: &Path) -> PathBuf {
    dir.join("config").join("iceoryx2.toml")
}

/// Writes the run's config to `dir/config/iceoryx2.toml`; returns that path. Refuses to
/// replace a file it did not write (e.g. a project's own iceoryx2 config).
pub fn write(run: RunId, dir: &Path) -> anyhow::Result<PathBuf> {
    let file = file_in(dir);
    if file.exists() {
        let old = std::fs::read_to_string(&file).unwrap_or_default();
        if !old.starts_with(MARK) {
            return Err(anyhow::anyhow!(
                "{} exists and was not written by the monitor: not replacing it (pick another --iox2-dir)",
                file.display()
            ));
        }
    }
    let text = toml_of(run)?;
    if let Some(parent) = file.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", parent.display()))?;
    }
    std::fs::write(&file, text).map_err(|e| anyhow::anyhow!("writing {}: {e}", file.display()))?;
    Ok(file)
}

/// How to run `iox2` on the run with the config written to `dir`.
pub fn usage(dir: &Path) -> String {
    let d = shell_quote(&dir.to_string_lossy());
    format!(
        "iox2 has no option naming a config file: it loads config/iceoryx2.toml below its working directory.\n\
         The run's services and nodes:\n  \
         cd {d} && iox2 service list\n  \
         cd {d} && iox2 node list\n\
         (details: `iox2 service details SERVICE`; check the loaded config: `cd {d} && iox2 config show current`)"
    )
}

/// `s` as one shell word.
fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+:=@%,".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_toml_is_the_runs_config_and_reads_back_equal() {
        let run = RunId(0x0123_4567_89ab_cdef);
        let text = toml_of(run).unwrap();
        assert!(text.starts_with(MARK), "{text}");
        assert!(
            text.contains("prefix = \"rfs_0123456789abcdef_\""),
            "{text}"
        );
        let back: wire::iox::Config = toml::from_str(&text).unwrap();
        assert_eq!(back, run.config().unwrap());
    }

    #[test]
    fn writes_below_config_and_never_replaces_a_foreign_file() {
        let run = RunId(0x00ff);
        let tmp = std::env::temp_dir().join(format!(
            "rfs-monitor-iox2-test-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&tmp);
        let f = write(run, &tmp).unwrap();
        assert_eq!(f, tmp.join("config/iceoryx2.toml"));
        let from_file = wire::iox::config_from_file(&f).unwrap();
        assert_eq!(
            from_file,
            run.config().unwrap(),
            "iceoryx2 loads it as the run's config"
        );
        // Written again (same or another run): fine, it is ours.
        write(RunId(0x0100), &tmp).unwrap();
        // A file someone else wrote stays.
        std::fs::write(&f, "[global]\nprefix = \"mine_\"\n").unwrap();
        let e = write(run, &tmp).unwrap_err();
        assert!(e.to_string().contains("not replacing"), "{e}");
        assert!(std::fs::read_to_string(&f).unwrap().contains("mine_"));
        let _ = std::fs::remove_dir_all(&tmp);
    }

    #[test]
    fn usage_quotes_the_directory() {
        let u = usage(Path::new("/tmp/a b"));
        assert!(u.contains("cd '/tmp/a b' && iox2 service list"), "{u}");
        let u = usage(Path::new("/tmp/rfs-00-iox2"));
        assert!(u.contains("cd /tmp/rfs-00-iox2 && iox2 node list"), "{u}");
    }
}
