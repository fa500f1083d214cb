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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_values_and_sets_nested_keys() {
        let mut t: Table = "a = 1\n[b]\nc = [1, 2]\n[[d]]\ne = 1\n".parse().unwrap();
        for s in ["a=2", "b.c=[3]", "x.y.z=\"s\"", "d.0.e=5", "b.kind=ilqr"] {
            let (k, v) = parse_assignment(s).unwrap();
            apply(&mut t, &k, v).unwrap();
        }
        assert_eq!(t["a"].as_integer(), Some(2));
        assert_eq!(t["b"]["c"].as_array().unwrap().len(), 1);
        assert_eq!(t["x"]["y"]["z"].as_str(), Some("s"));
        assert_eq!(t["d"][0]["e"].as_integer(), Some(5));
        assert_eq!(t["b"]["kind"].as_str(), Some("ilqr"));
        assert!(parse_assignment("novalue").is_err());
        let (k, v) = parse_assignment("a.q=1").unwrap();
        assert!(apply(&mut t, &k, v).unwrap_err().contains("not a table"));
        let (k, v) = parse_assignment("d.7.e=1").unwrap();
        assert!(apply(&mut t, &k, v).is_err());
        // A number out of range is an error, not a string.
        let e = parse_assignment("steps=99999999999999999999").unwrap_err();
        assert!(
            e.contains("out of range") && e.contains("9223372036854775807"),
            "{e}"
        );
        assert!(parse_assignment("a=[1, 2").is_err());
        assert_eq!(
            parse_assignment("kind=qn_mpc").unwrap().1.as_str(),
            Some("qn_mpc")
        );
        // An index into a list the scenario does not have.
        let (k, v) = parse_assignment("plant.births.0.k=1").unwrap();
        let e = apply(&mut t, &k, v).unwrap_err();
        assert!(
            e.contains("no `plant.births`") && e.contains("element 0"),
            "{e}"
        );
    }
}
