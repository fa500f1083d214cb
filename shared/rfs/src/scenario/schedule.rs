//! The `[plant]` schedule of births and deaths, checked when the scenario is loaded.

use super::PlantSection;

/// Checks the scheduled births and deaths against the run and each other, as the plant will carry
/// them out (tick by tick: that tick's deaths in file order, then its births in file order; ids
/// 0..n for the initial agents, then counting on at each birth). Returns the key and the problem.
pub fn check_schedule(
    p: &PlantSection,
    steps: u64,
    n_initial: u64,
) -> std::result::Result<(), (String, String)> {
    for (i, b) in p.births.iter().enumerate() {
        if b.k > steps {
            return Err((
                format!("plant.births[{i}].k"),
                format!(
                    "tick {} is after the last step ({steps}): the birth would never happen",
                    b.k
                ),
            ));
        }
    }
    for (i, d) in p.deaths.iter().enumerate() {
        if d.k > steps {
            return Err((
                format!("plant.deaths[{i}].k"),
                format!(
                    "tick {} is after the last step ({steps}): the death would never happen",
                    d.k
                ),
            ));
        }
        if d.ids.is_empty() && d.count == 0 {
            return Err((
                format!("plant.deaths[{i}]"),
                "names no agent: give ids or a count".into(),
            ));
        }
    }
    let mut ticks: Vec<u64> = p
        .births
        .iter()
        .map(|b| b.k)
        .chain(p.deaths.iter().map(|d| d.k))
        .collect();
    ticks.sort_unstable();
    ticks.dedup();
    let (mut alive, mut next_id) = (n_initial, n_initial);
    // Explicitly killed ids and the death entry that killed them.
    let mut dead: std::collections::BTreeMap<u64, usize> = Default::default();
    for k in ticks {
        for (i, d) in p.deaths.iter().enumerate().filter(|(_, d)| d.k == k) {
            for (j, &id) in d.ids.iter().enumerate() {
                let key = format!("plant.deaths[{i}].ids");
                if id >= next_id {
                    let born = if next_id == 0 {
                        "no agent exists yet".to_string()
                    } else {
                        format!("the agents by then are ids 0..={}", next_id - 1)
                    };
                    return Err((
                        key,
                        format!(
                            "agent {id} does not exist at tick {k}: {born} (agents born at tick {k} cannot die at tick {k})"
                        ),
                    ));
                }
                if d.ids[..j].contains(&id) {
                    return Err((key, format!("agent {id} is listed twice")));
                }
                if let Some(&e) = dead.get(&id) {
                    return Err((
                        key,
                        format!(
                            "agent {id} does not exist at tick {k}: it died at tick {} (plant.deaths[{e}])",
                            p.deaths[e].k
                        ),
                    ));
                }
                dead.insert(id, i);
            }
            let listed = d.ids.len() as u64;
            if listed > alive {
                return Err((
                    format!("plant.deaths[{i}].ids"),
                    format!(
                        "lists {listed} agents, but only {alive} are alive at tick {k} (earlier random deaths took the others)"
                    ),
                ));
            }
            alive -= listed;
            if d.count as u64 > alive {
                return Err((
                    format!("plant.deaths[{i}].count"),
                    format!(
                        "{} agents cannot die at tick {k}: {alive} are alive then{}",
                        d.count,
                        if d.ids.is_empty() {
                            String::new()
                        } else {
                            " besides the listed ids".into()
                        }
                    ),
                ));
            }
            alive -= d.count as u64;
        }
        for b in p.births.iter().filter(|b| b.k == k) {
            alive += b.count as u64;
            next_id += b.count as u64;
        }
    }
    Ok(())
}
