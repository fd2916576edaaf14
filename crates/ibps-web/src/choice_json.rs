//! A choice of the best ([`ibps::Choice`]) as the API writes it: the 0-based index of the new
//! demonstration named best (a number), `"kept"` (the best so far stays best) or `"cant_tell"`.

use ibps::Choice;
use serde::de::{self, Visitor};
use serde::{Deserializer, Serializer};

/// Writes `choice` as a number, `"kept"` or `"cant_tell"`.
///
/// # Errors
/// Those of the serializer.
pub fn serialize<S: Serializer>(choice: &Choice, s: S) -> Result<S::Ok, S::Error> {
    match *choice {
        Choice::New(c) => s.serialize_u64(c as u64),
        Choice::Kept => s.serialize_str("kept"),
        Choice::CantTell => s.serialize_str("cant_tell"),
    }
}

/// Reads a number (0 or more), `"kept"` or `"cant_tell"`.
///
/// # Errors
/// A message naming what was expected, for anything else.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Choice, D::Error> {
    struct V;
    const EXPECTED: &str =
        "the 0-based index of a new demonstration (a number), \"kept\" or \"cant_tell\"";
    impl Visitor<'_> for V {
        type Value = Choice;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(EXPECTED)
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<Choice, E> {
            usize::try_from(v)
                .map(Choice::New)
                .map_err(|_| E::custom(format!("choice {v} is out of range")))
        }
        fn visit_i64<E: de::Error>(self, v: i64) -> Result<Choice, E> {
            u64::try_from(v).map_or_else(
                |_| {
                    Err(E::custom(format!(
                        "choice {v}: the index of a new demonstration is 0 or more"
                    )))
                },
                |v| self.visit_u64(v),
            )
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<Choice, E> {
            match v {
                "kept" => Ok(Choice::Kept),
                "cant_tell" => Ok(Choice::CantTell),
                other => Err(E::custom(format!(
                    "unknown choice `{}`; expected {EXPECTED}",
                    other.chars().take(40).collect::<String>()
                ))),
            }
        }
    }
    d.deserialize_any(V)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Serialize, serde::Deserialize, PartialEq)]
    struct W(#[serde(with = "super")] Choice);

    #[test]
    fn a_choice_round_trips_and_bad_ones_are_named() {
        for (c, text) in [
            (Choice::New(2), "2"),
            (Choice::Kept, "\"kept\""),
            (Choice::CantTell, "\"cant_tell\""),
        ] {
            assert_eq!(serde_json::to_string(&W(c)).unwrap(), text);
            assert_eq!(serde_json::from_str::<W>(text).unwrap(), W(c));
        }
        let e = serde_json::from_str::<W>("-1").unwrap_err().to_string();
        assert!(e.contains("0 or more"), "{e}");
        let e = serde_json::from_str::<W>("\"best\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown choice `best`"), "{e}");
        assert!(serde_json::from_str::<W>("1.5").is_err());
    }
}
