//! `--set key=value` overrides: dotted keys into the scenario's TOML tree, applied before parsing.

use toml::{Table, Value};

/// Parses `key=value`; the value is read as a TOML value (`3`, `1e-3`, `"ilqr"`, `[1, 2]`, `true`),
/// falling back to a plain string (`kind=ilqr`).
pub fn parse_assignment(s: &str) -> Result<(String, Value), String> {
    let (key, raw) = s
        .split_once('=')
        .ok_or_else(|| format!("override `{s}` is not of the form key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(format!("override `{s}` has an empty key segment"));
    }
    let raw = raw.trim();
    let value = match format!("v = {raw}").parse::<Table>() {
        Ok(mut t) => t.remove("v").expect("the table has the key v"),
        // A bare word is a string (`kind=ilqr`); anything else that is no TOML value (a number
        // out of range, an unclosed list) is an error, not a string.
        Err(_) if is_bare_word(raw) => Value::String(raw.to_string()),
        Err(e) => {
            let digits = raw.strip_prefix(['-', '+']).unwrap_or(raw);
            if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit() || b == b'_') {
                return Err(format!(
                    "override `{s}`: {raw} is out of range: a whole number is from {} to {}",
                    i64::MIN,
                    i64::MAX
                ));
            }
            let why = e.message().trim().trim_end_matches('.').to_string();
            return Err(format!(
                "override `{s}`: `{raw}` is not a TOML value: {why}"
            ));
        }
    };
    Ok((key.to_string(), value))
}

/// Text read as a string when it is no TOML value: anything that does not start like a number,
/// a list, a table or a quoted string (`ilqr`, `my run`).
fn is_bare_word(raw: &str) -> bool {
    !raw.starts_with(|c: char| c.is_ascii_digit() || "+-.[{\"'".contains(c))
}

/// Sets the dotted `key` in `root` to `value`, creating intermediate tables. Array elements are
/// addressed by index (`initial.components.0.mean`).
pub fn apply(root: &mut Table, key: &str, value: Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur: &mut Value = root
        .entry(parts[0].to_string())
        .or_insert_with(|| Value::Table(Table::new()));
    if parts.len() == 1 {
        *cur = value;
        return Ok(());
    }
    for (depth, part) in parts.iter().enumerate().skip(1) {
        let last = depth == parts.len() - 1;
        cur = match cur {
            Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), value);
                    return Ok(());
                }
                if !t.contains_key(*part)
                    && let Some(idx) = parts.get(depth + 1).filter(|p| p.parse::<usize>().is_ok())
                {
                    // `plant.births.0.k` where the scenario has no `plant.births`: a list
                    // cannot be created by an index into it.
                    let list = parts[..=depth].join(".");
                    return Err(format!(
                        "the scenario has no `{list}`, so it has no element {idx} to set (give the whole list, e.g. --set '{list}=[...]')"
                    ));
                }
                t.entry(part.to_string())
                    .or_insert_with(|| Value::Table(Table::new()))
            }
            Value::Array(a) => {
                let idx: usize = part
                    .parse()
                    .map_err(|_| format!("`{part}` is not an index into an array"))?;
                let len = a.len();
                let slot = a
                    .get_mut(idx)
                    .ok_or_else(|| format!("index {idx} is past the end ({len} elements)"))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                let prefix = parts[..depth].join(".");
                return Err(format!("`{prefix}` is not a table"));
            }
        };
    }
    unreachable!("the loop returns on the last segment")
}
