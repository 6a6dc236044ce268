//! The result files, one module per file: the types every command writes with
//! [`crate::output::write_json`] and every reader (report, sweep, demo, primitives, realize)
//! reads back with [`crate::output::read_json`], so a renamed or retyped field is a compile
//! error or an error naming the file and the field, never a silent "not available".
//!
//! The files hold these types as serde writes them, keys sorted (`write_json` goes through a
//! `serde_json::Value`), plus the `checksum` field `write_json` adds. This module holds the
//! shapes only; the code that fills them stays with the command that writes them.
//!
//! Reading rules:
//! - every field must be there. An `Option` field that the writer always writes (`null` for
//!   `None`) says `#[serde(deserialize_with = "nullable")]`: serde alone would read a missing
//!   `Option` field as `None`;
//! - a field that may really be absent says `#[serde(default)]` and, next to it, why;
//! - other fields of the file (the checksum) are ignored.
//!
//! | file | written by | type |
//! | --- | --- | --- |
//! | `summary.json` of `rollover commands` | [`crate::experiments::commands`] | [`commands::Summary`] |
//! | `summary.json` of `rollover explore` | [`crate::experiments::explore`] | [`explore::Summary`] |
//! | `analysis.json` | [`crate::experiments::analyze`] | [`analysis::Analysis`] |
//! | `primitives.json` | [`crate::experiments::primitives`] | [`primitives::Summary`] |
//! | `realize.json` | [`crate::experiments::realize`] | [`realize::Summary`] |
//! | `realize_poses.json` | [`crate::experiments::realize`] | [`realize::Poses`] |
//! | `authority.json` | [`crate::experiments::authority`] | [`authority::Summary`] |
//! | `successes.json` | [`crate::experiments::successes`] | [`successes::Summary`] |
//! | `in_air.json` of `rollover in-air` | [`crate::experiments::in_air`] | [`in_air::Summary`] |
//! | `demo.json` | [`crate::experiments::demo`] | [`demo::DemoRecord`] |
//! | `sweep.json` | [`crate::experiments::sweep`] | [`sweep::SweepRecord`] |

pub mod analysis;
pub mod authority;
pub mod commands;
pub mod demo;
pub mod explore;
pub mod in_air;
pub mod primitives;
pub mod realize;
pub mod successes;
pub mod sweep;

use serde::{Deserialize, Deserializer};

/// Reads an `Option` field that every writer writes, `null` for `None`: unlike serde's
/// default for `Option`, a missing field is an error (use as
/// `#[serde(deserialize_with = "nullable")]`).
pub(crate) fn nullable<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::deserialize(d)
}

/// Reads a list of f32 in which serde_json wrote every NaN as `null` (an undefined head
/// direction): `null` reads back as NaN.
pub(crate) fn f32s_with_nan<'de, D>(d: D) -> Result<Vec<f32>, D::Error>
where
    D: Deserializer<'de>,
{
    let v: Vec<Option<f32>> = Vec::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f32::NAN)).collect())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use serde::Serialize;

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Record {
        #[serde(deserialize_with = "nullable")]
        must: Option<u32>,
        #[serde(default)]
        may: Option<u32>,
        #[serde(deserialize_with = "f32s_with_nan")]
        theta: Vec<f32>,
    }

    #[test]
    fn a_nullable_field_must_be_there_and_nan_comes_back() {
        let r: Record = serde_json::from_str(r#"{"must": null, "theta": [1.0, null]}"#).unwrap();
        assert_eq!((r.must, r.may), (None, None));
        assert!(r.theta[0] == 1.0 && r.theta[1].is_nan());
        let e = serde_json::from_str::<Record>(r#"{"may": 1, "theta": []}"#).unwrap_err();
        assert!(e.to_string().contains("missing field `must`"), "{e}");
        // What the writer writes reads back.
        let r = Record { must: Some(3), may: None, theta: vec![f32::NAN, 2.5] };
        let back: Record = serde_json::from_value(serde_json::to_value(&r).unwrap()).unwrap();
        assert_eq!(back.must, Some(3));
        assert!(back.theta[0].is_nan() && back.theta[1] == 2.5);
    }
}
