//! Zenoh endpoints as the user writes them (`--zenoh`, `--zenoh-connect`, `bridge serve
//! --listen/--connect`): checked here, before Zenoh sees them, so that a mistake is reported in
//! the user's words (Zenoh's own errors are debug dumps with its source paths).

/// The transports the bridge is built with.
pub const PROTOCOLS: [&str; 2] = ["tcp", "tls"];

/// An endpoint's host and port (`tcp/HOST:PORT`, an IPv6 address in brackets), after checking
/// it is one; the error says what is wrong with `e`, quoting it.
pub fn parse(e: &str) -> Result<(String, u16), String> {
    let example = "PROTOCOL/HOST:PORT, e.g. tcp/hostA:7447 or tls/10.0.0.2:7447";
    let bad = |why: String| Err(format!("Zenoh endpoint {e:?}: {why} (expected {example})"));
    let Some((proto, rest)) = e.split_once('/') else {
        return bad("no protocol".into());
    };
    if !PROTOCOLS.contains(&proto) {
        return bad(format!(
            "unknown protocol {proto:?} (this build has {})",
            PROTOCOLS.join(", ")
        ));
    }
    // Zenoh's metadata (`?...`) and configuration (`#...`) suffixes.
    let addr = rest.split(['?', '#']).next().unwrap_or_default();
    let Some((host, port)) = addr.rsplit_once(':') else {
        return bad("no port".into());
    };
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    if host.is_empty()
        || host.contains(['/', ' '])
        || (host.contains(':') && !addr.starts_with('['))
    {
        return bad(format!("{host:?} is not a host name or address"));
    }
    match port.parse::<u16>() {
        Ok(p) => Ok((host.to_string(), p)),
        Err(_) => bad(format!("port {port:?} is not a number from 0 to 65535")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_in_the_users_words() {
        assert_eq!(parse("tcp/127.0.0.1:7447"), Ok(("127.0.0.1".into(), 7447)));
        assert_eq!(parse("tls/hostA:1?x=y"), Ok(("hostA".into(), 1)));
        assert_eq!(parse("tcp/[::1]:7447"), Ok(("::1".into(), 7447)));
        for (e, says) in [
            ("hostA:7447", "no protocol"),
            ("udp/hostA:7447", "unknown protocol \"udp\""),
            ("tcp/hostA", "no port"),
            ("tcp/hostA:77777", "port \"77777\""),
            ("tcp/:7447", "not a host"),
            ("tcp/::1:7447", "not a host"),
        ] {
            let err = parse(e).unwrap_err();
            assert!(err.contains(says) && err.contains(e), "{e}: {err}");
            assert!(!err.contains(".rs"), "{err}");
        }
    }
}
