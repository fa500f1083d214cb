//! A minimal JSON reader for one line of a JSON-lines file. Numbers are parsed by `str::parse::<f64>`
//! (correctly rounded), so values written in shortest round-trip form read back bit for bit, which
//! `serde_json` without its `float_roundtrip` feature does not guarantee.

/// A JSON value.
#[derive(Debug, Clone, PartialEq)]
pub enum Json {
    Null,
    Bool(bool),
    Num(f64),
    Str(String),
    Arr(Vec<Json>),
    Obj(Vec<(String, Json)>),
}

use crate::error::{Problem, problem};

type R<T> = std::result::Result<T, Problem>;

impl Json {
    /// The value of `key` in an object (first occurrence).
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(kv) => kv.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
    /// The value of a required `key`.
    pub fn field(&self, key: &str) -> R<&Json> {
        if !matches!(self, Json::Obj(_)) {
            return Err("not a JSON object".into());
        }
        self.get(key)
            .ok_or_else(|| problem!("missing field \"{key}\""))
    }
    /// Checks that this is an object whose keys are all in `allowed`, each at most once.
    pub fn check_keys(&self, allowed: &[&str]) -> R<()> {
        let Json::Obj(kv) = self else {
            return Err("not a JSON object".into());
        };
        for (i, (k, _)) in kv.iter().enumerate() {
            if !allowed.contains(&k.as_str()) {
                return Err(problem!(
                    "unknown key \"{k}\" (expected {})",
                    allowed
                        .iter()
                        .map(|a| format!("\"{a}\""))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
            if kv[..i].iter().any(|(k0, _)| k0 == k) {
                return Err(problem!("duplicate key \"{k}\""));
            }
        }
        Ok(())
    }
    pub fn as_f64(&self, what: &str) -> R<f64> {
        match self {
            Json::Num(v) => Ok(*v),
            _ => Err(problem!("{what}: not a number")),
        }
    }
    /// A non-negative integer (exactly representable).
    pub fn as_index(&self, what: &str) -> R<u64> {
        let v = self.as_f64(what)?;
        if v >= 0.0 && v.fract() == 0.0 && v <= 9_007_199_254_740_992.0 {
            Ok(v as u64)
        } else {
            Err(problem!("{what}: {v} is not a non-negative integer"))
        }
    }
    pub fn as_array(&self, what: &str) -> R<&[Json]> {
        match self {
            Json::Arr(a) => Ok(a),
            _ => Err(problem!("{what}: not an array")),
        }
    }
    /// An array of arrays of numbers.
    pub fn as_vectors(&self, what: &str) -> R<Vec<Vec<f64>>> {
        self.as_array(what)?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.as_array(&format!("{what}[{i}]"))?
                    .iter()
                    .map(|x| x.as_f64(&format!("{what}[{i}]")))
                    .collect()
            })
            .collect()
    }
    /// An array of matrices, each an array of rows of numbers.
    pub fn as_matrices(&self, what: &str) -> R<Vec<Vec<Vec<f64>>>> {
        self.as_array(what)?
            .iter()
            .enumerate()
            .map(|(i, m)| m.as_vectors(&format!("{what}[{i}]")))
            .collect()
    }
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

/// Parses one complete JSON value (surrounding whitespace allowed, nothing else).
pub fn parse_line(line: &str) -> R<Json> {
    let mut p = Parser {
        s: line.as_bytes(),
        i: 0,
    };
    let v = p.value(0)?;
    p.ws();
    if p.i != p.s.len() {
        return Err(problem!("trailing characters at column {}", p.i + 1));
    }
    Ok(v)
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && matches!(self.s[self.i], b' ' | b'\t' | b'\r' | b'\n') {
            self.i += 1;
        }
    }
    fn err<T>(&self, what: &str) -> R<T> {
        match self.s.get(self.i) {
            Some(&c) => Err(problem!(
                "{what}: unexpected '{}' at column {}",
                c as char,
                self.i + 1
            )),
            None => Err(problem!("{what}: unexpected end of line")),
        }
    }
    fn eat(&mut self, c: u8) -> bool {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn value(&mut self, depth: usize) -> R<Json> {
        if depth > 64 {
            return Err("nested too deeply".into());
        }
        self.ws();
        match self.s.get(self.i) {
            Some(b'{') => {
                self.i += 1;
                let mut kv = Vec::new();
                if self.eat(b'}') {
                    return Ok(Json::Obj(kv));
                }
                loop {
                    self.ws();
                    if self.s.get(self.i) != Some(&b'"') {
                        return self.err("expected a key");
                    }
                    let k = self.string()?;
                    if !self.eat(b':') {
                        return self.err("expected ':'");
                    }
                    let v = self.value(depth + 1)?;
                    kv.push((k, v));
                    if self.eat(b',') {
                        continue;
                    }
                    if self.eat(b'}') {
                        return Ok(Json::Obj(kv));
                    }
                    return self.err("expected ',' or '}'");
                }
            }
            Some(b'[') => {
                self.i += 1;
                let mut a = Vec::new();
                if self.eat(b']') {
                    return Ok(Json::Arr(a));
                }
                loop {
                    a.push(self.value(depth + 1)?);
                    if self.eat(b',') {
                        continue;
                    }
                    if self.eat(b']') {
                        return Ok(Json::Arr(a));
                    }
                    return self.err("expected ',' or ']'");
                }
            }
            Some(b'"') => Ok(Json::Str(self.string()?)),
            Some(b't') => self.word("true", Json::Bool(true)),
            Some(b'f') => self.word("false", Json::Bool(false)),
            Some(b'n') => self.word("null", Json::Null),
            Some(b'-' | b'0'..=b'9') => self.number(),
            _ => self.err("expected a value"),
        }
    }
    fn word(&mut self, w: &str, v: Json) -> R<Json> {
        if self.s[self.i..].starts_with(w.as_bytes()) {
            self.i += w.len();
            Ok(v)
        } else {
            self.err("expected a value")
        }
    }
    fn digits(&mut self) -> usize {
        let start = self.i;
        while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
            self.i += 1;
        }
        self.i - start
    }
    fn number(&mut self) -> R<Json> {
        let start = self.i;
        if self.s[self.i] == b'-' {
            self.i += 1;
        }
        if self.digits() == 0 {
            return self.err("bad number");
        }
        if self.s.get(self.i) == Some(&b'.') {
            self.i += 1;
            if self.digits() == 0 {
                return self.err("bad number");
            }
        }
        if matches!(self.s.get(self.i), Some(b'e' | b'E')) {
            self.i += 1;
            if matches!(self.s.get(self.i), Some(b'+' | b'-')) {
                self.i += 1;
            }
            if self.digits() == 0 {
                return self.err("bad number");
            }
        }
        let text = std::str::from_utf8(&self.s[start..self.i]).map_err(|e| e.to_string())?;
        let v: f64 = text.parse().map_err(|_| format!("bad number {text}"))?;
        if !v.is_finite() {
            return Err(problem!("number {text} is out of range (not finite)"));
        }
        Ok(Json::Num(v))
    }
    fn string(&mut self) -> R<String> {
        self.i += 1; // opening quote
        let mut out = String::new();
        loop {
            let Some(&c) = self.s.get(self.i) else {
                return Err("unterminated string".into());
            };
            self.i += 1;
            match c {
                b'"' => return Ok(out),
                b'\\' => {
                    let Some(&e) = self.s.get(self.i) else {
                        return Err("unterminated string".into());
                    };
                    self.i += 1;
                    match e {
                        b'"' => out.push('"'),
                        b'\\' => out.push('\\'),
                        b'/' => out.push('/'),
                        b'b' => out.push('\u{8}'),
                        b'f' => out.push('\u{c}'),
                        b'n' => out.push('\n'),
                        b'r' => out.push('\r'),
                        b't' => out.push('\t'),
                        b'u' => {
                            let hex = self
                                .s
                                .get(self.i..self.i + 4)
                                .and_then(|h| std::str::from_utf8(h).ok())
                                .and_then(|h| u32::from_str_radix(h, 16).ok())
                                .ok_or("bad \\u escape")?;
                            self.i += 4;
                            out.push(char::from_u32(hex).unwrap_or('\u{fffd}'));
                        }
                        _ => return Err(problem!("bad escape at column {}", self.i)),
                    }
                }
                _ => {
                    // Copy a run of plain bytes (valid UTF-8: the line is a &str).
                    let start = self.i - 1;
                    while self.i < self.s.len() && !matches!(self.s[self.i], b'"' | b'\\') {
                        self.i += 1;
                    }
                    out.push_str(
                        std::str::from_utf8(&self.s[start..self.i]).map_err(|e| e.to_string())?,
                    );
                }
            }
        }
    }
}
