//! Chains of primitives named by their state labels (paper, Fig. 15-16): a sequence given on
//! the command line (`realize --sequence C,B,C`, `explore --then-execute C,B,C`), or
//! `longest`, the longest chain through distinct primitives of a library.

use anyhow::{Result, bail};
use rollover_core::MUSCLES;
use rollover_core::config::MAX_CHAIN_STEPS;
use rollover_core::primitive::Primitive;
use rollover_core::states::StableStates;

/// The state labels of `seq`, given by command-line flag `flag`: `longest` (the
/// [`longest_chain`] of `library`), or labels (`C,B,C`, [`parse_sequence`]).
pub fn labels(
    flag: &str,
    seq: &str,
    library: &[Primitive<MUSCLES>],
    states: &StableStates,
) -> Result<Vec<u8>> {
    if seq == "longest" { Ok(longest_chain(library)) } else { parse_sequence(flag, seq, states) }
}

/// The state labels of a chain `seq` given by command-line flag `flag` ("A,B,C"), each a
/// state of `states`.
pub fn parse_sequence(flag: &str, seq: &str, states: &StableStates) -> Result<Vec<u8>> {
    let mut labels = Vec::new();
    for part in seq.split(',') {
        let part = part.trim();
        let mut chars = part.chars();
        let label = match (chars.next(), chars.next()) {
            (Some(c), None) if c.is_ascii_uppercase() => c as u8 - b'A',
            _ => bail!("{flag} {seq}: '{part}' is not a state label (A, B, ...)"),
        };
        if states.index_of(label).is_none() {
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
pub fn longest_chain(library: &[Primitive<MUSCLES>]) -> Vec<u8> {
    fn dfs(
        at: u8,
        library: &[Primitive<MUSCLES>],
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
        for (i, p) in library.iter().enumerate() {
            if !used[i] && p.from == at {
                used[i] = true;
                path.push(p.to);
                dfs(p.to, library, used, path, best);
                path.pop();
                used[i] = false;
            }
        }
    }
    let mut best = Vec::new();
    let mut starts: Vec<u8> = library.iter().map(|p| p.from).collect();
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
        assert_eq!(parse_sequence("--sequence", "C,B,C", &s).unwrap(), vec![2, 1, 2]);
        assert_eq!(parse_sequence("--sequence", " A , B ", &s).unwrap(), vec![0, 1]);
        for bad in ["C", "C,D", "c,b", "C,,B", "CB,C"] {
            let e = parse_sequence("--sequence", bad, &s).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--sequence {bad}:")), "{bad}: {e}");
        }
        let lib = [primitive(0, 1), primitive(1, 2)];
        assert_eq!(labels("--sequence", "longest", &lib, &s).unwrap(), vec![0, 1, 2]);
        assert_eq!(labels("--sequence", "B,A", &lib, &s).unwrap(), vec![1, 0]);
    }

    #[test]
    fn the_longest_chain_uses_each_primitive_once() {
        // A<->B, B<->C, and C->A: the longest path through distinct edges has 5 of them.
        let lib =
            [primitive(0, 1), primitive(1, 0), primitive(1, 2), primitive(2, 1), primitive(2, 0)];
        let chain = longest_chain(&lib);
        assert_eq!(chain.len(), 6, "{chain:?}");
        let mut edges: Vec<(u8, u8)> = chain.windows(2).map(|w| (w[0], w[1])).collect();
        edges.sort_unstable();
        edges.dedup();
        assert_eq!(edges.len(), 5, "{chain:?}");
        assert!(edges.iter().all(|&(a, b)| lib.iter().any(|p| (p.from, p.to) == (a, b))));
        assert!(longest_chain(&[]).is_empty());
    }
}
