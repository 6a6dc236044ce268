//! Chains of primitives named by their state labels (paper, Fig. 15-16): a sequence given on
//! the command line (`realize --sequence C,B,C`, `explore --then-execute C,B,C`), or
//! `longest`, the longest chain through distinct primitives of a library.

//!
//! A library is seen here as its transitions, `(from, to)` state labels in library order:
//! what the host's own [`Primitive`]s and the target's [`PrimitiveSummary`] reports both give.
//!
//! [`PrimitiveSummary`]: rollover_firmware_api::wire::PrimitiveSummary

use anyhow::{Result, bail};
use rollover_core::MUSCLES;
use rollover_core::config::MAX_CHAIN_STEPS;
use rollover_core::primitive::Primitive;
use rollover_core::states::{StableState, label_char};
use std::collections::VecDeque;

/// The transitions of a library of primitives: `(from, to)` labels, in library order.
pub fn transitions(library: &[Primitive<MUSCLES>]) -> Vec<(u8, u8)> {
    library.iter().map(|p| (p.from, p.to)).collect()
}

/// The state labels of `seq`, given by command-line flag `flag`: `longest` (the
/// [`longest_chain`] of `library`), or labels (`C,B,C`, [`parse_sequence`]).
pub fn labels(
    flag: &str,
    seq: &str,
    library: &[(u8, u8)],
    states: &[StableState],
) -> Result<Vec<u8>> {
    if seq == "longest" { Ok(longest_chain(library)) } else { parse_sequence(flag, seq, states) }
}

/// The labels to play for `seq` ([`labels`]), preceded by the shortest route through
/// `library`'s transitions from `here` (the state the body rests in) to the chain's start.
pub fn with_route(
    flag: &str,
    seq: &str,
    here: Option<u8>,
    library: &[(u8, u8)],
    states: &[StableState],
) -> Result<Vec<u8>> {
    let chain = labels(flag, seq, library, states)?;
    let Some(&first) = chain.first() else {
        bail!("the library has no primitives");
    };
    // Breadth-first over the few states.
    let mut route = Vec::new();
    if let Some(h) = here.filter(|&h| h != first) {
        let mut prev: Vec<Option<u8>> = vec![None; 256];
        let mut queue = VecDeque::from([h]);
        let mut seen = [false; 256];
        seen[h as usize] = true;
        while let Some(a) = queue.pop_front() {
            for &(_, to) in library.iter().filter(|t| t.0 == a) {
                if !seen[to as usize] {
                    seen[to as usize] = true;
                    prev[to as usize] = Some(a);
                    queue.push_back(to);
                }
            }
        }
        if seen[first as usize] {
            let mut at = first;
            while let Some(b) = prev[at as usize] {
                route.push(b);
                at = b;
            }
            route.reverse();
        }
    }
    route.extend(&chain);
    if route.len() > MAX_CHAIN_STEPS + 1 {
        bail!("{} with its route is longer than the executor plays", name(&route));
    }
    Ok(route)
}

/// A chain's name: its labels joined by commas ("C,B,C").
pub fn name(labels: &[u8]) -> String {
    labels.iter().map(|&l| label_char(l).to_string()).collect::<Vec<_>>().join(",")
}

/// The state labels of a chain `seq` given by command-line flag `flag` ("A,B,C"), each a
/// state of `states`.
pub fn parse_sequence(flag: &str, seq: &str, states: &[StableState]) -> Result<Vec<u8>> {
    let mut labels = Vec::new();
    for part in seq.split(',') {
        let part = part.trim();
        let mut chars = part.chars();
        let label = match (chars.next(), chars.next()) {
            (Some(c), None) if c.is_ascii_uppercase() => c as u8 - b'A',
            _ => bail!("{flag} {seq}: '{part}' is not a state label (A, B, ...)"),
        };
        if !states.iter().any(|s| s.label == label) {
            bail!("{flag} {seq}: this run has no state {part}");
        }
        labels.push(label);
    }
    if labels.len() < 2 || labels.len() > MAX_CHAIN_STEPS + 1 {
        bail!("{flag} {seq}: a chain needs 2 to {} states", MAX_CHAIN_STEPS + 1);
    }
    Ok(labels)
}

/// The longest chain of labels through distinct primitives (depth-first over the few
/// transitions; ties keep the first found in library order).
pub fn longest_chain(library: &[(u8, u8)]) -> Vec<u8> {
    fn dfs(
        at: u8,
        library: &[(u8, u8)],
        used: &mut Vec<bool>,
        path: &mut Vec<u8>,
        best: &mut Vec<u8>,
    ) {
        if path.len() > best.len() {
            *best = path.clone();
        }
        if path.len() > MAX_CHAIN_STEPS {
            return;
        }
        for (i, &(from, to)) in library.iter().enumerate() {
            if !used[i] && from == at {
                used[i] = true;
                path.push(to);
                dfs(to, library, used, path, best);
                path.pop();
                used[i] = false;
            }
        }
    }
    let mut best = Vec::new();
    let mut starts: Vec<u8> = library.iter().map(|t| t.0).collect();
    starts.dedup();
    for s in starts {
        let mut used = vec![false; library.len()];
        let mut path = vec![s];
        dfs(s, library, &mut used, &mut path, &mut best);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{primitive, states};

    #[test]
    fn sequences_are_labels_of_this_runs_states() {
        let s = states();
        let s = s.states();
        assert_eq!(parse_sequence("--sequence", "C,B,C", s).unwrap(), vec![2, 1, 2]);
        assert_eq!(parse_sequence("--sequence", " A , B ", s).unwrap(), vec![0, 1]);
        for bad in ["C", "C,D", "c,b", "C,,B", "CB,C"] {
            let e = parse_sequence("--sequence", bad, s).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--sequence {bad}:")), "{bad}: {e}");
        }
        let lib = transitions(&[primitive(0, 1), primitive(1, 2)]);
        assert_eq!(labels("--sequence", "longest", &lib, s).unwrap(), vec![0, 1, 2]);
        assert_eq!(labels("--sequence", "B,A", &lib, s).unwrap(), vec![1, 0]);
    }

    #[test]
    fn the_longest_chain_uses_each_primitive_once() {
        // A<->B, B<->C, and C->A: the longest path through distinct edges has 5 of them.
        let lib = transitions(&[
            primitive(0, 1),
            primitive(1, 0),
            primitive(1, 2),
            primitive(2, 1),
            primitive(2, 0),
        ]);
        let chain = longest_chain(&lib);
        assert_eq!(chain.len(), 6, "{chain:?}");
        let mut edges: Vec<(u8, u8)> = chain.windows(2).map(|w| (w[0], w[1])).collect();
        edges.sort_unstable();
        edges.dedup();
        assert_eq!(edges.len(), 5, "{chain:?}");
        assert!(edges.iter().all(|e| lib.contains(e)));
        assert!(longest_chain(&[]).is_empty());
    }

    fn four() -> rollover_core::states::StableStates {
        use rollover_core::learning::LearningConfig;
        use rollover_core::states::{Region, StableStates};
        let r = |peak: f32| Region {
            peak_rad: peak.to_radians(),
            lower_rad: (peak - 5.0).to_radians(),
            upper_rad: (peak + 5.0).to_radians(),
            weight: 0.25,
        };
        let mut s = StableStates::new(&LearningConfig::default());
        s.set_regions(&[r(80.0), r(125.0), r(180.0), r(240.0)]).unwrap();
        s
    }

    #[test]
    fn the_chain_starts_with_the_shortest_route_from_where_the_body_rests() {
        let four = four();
        let st = four.states();
        let lib = [(0, 1), (1, 2), (2, 1), (2, 3), (3, 2)];
        let route = |seq, here, lib: &[(u8, u8)]| with_route("--then-execute", seq, here, lib, st);
        // Resting in A: A -> B -> C first, then C, B, C.
        assert_eq!(route("C,B,C", Some(0), &lib).unwrap(), vec![0, 1, 2, 1, 2]);
        // Already in C, or nowhere (between states): the chain as asked.
        assert_eq!(route("C,B,C", Some(2), &lib).unwrap(), vec![2, 1, 2]);
        assert_eq!(route("C,B,C", None, &lib).unwrap(), vec![2, 1, 2]);
        // No route from D's side to A (no primitive leads into A): the executor waits.
        assert_eq!(route("A,B", Some(3), &lib).unwrap(), vec![0, 1]);
        assert!(route("E,A", Some(0), &lib).unwrap_err().to_string().contains("no state E"));
        assert!(route("longest", Some(0), &[]).is_err());
        // The route counts towards the executor's chain length.
        let long = "D,C,D,C,D,C,D,C";
        assert!(route(long, Some(0), &lib).unwrap_err().to_string().contains("longer"));
        assert_eq!(name(&[2, 1, 2]), "C,B,C");
    }
}
