//! Choices a person names on the command line and in files: fieldless enums written as one
//! kebab-case name each, the same name serde writes. [`named!`] gives such an enum its list of
//! choices, its names, `Display` and `FromStr`, so that each is written once, beside the
//! variants.

/// Implements, for a fieldless enum, `ALL` (every choice, in the order given), `name` (the name
/// on the command line and in files), `Display` (the name) and `FromStr` (the name, trimmed;
/// another name is an [`Error::Config`](crate::Error::Config) that names the setting and lists
/// the choices):
///
/// ```text
/// named!(Ellipses, "ellipses", [Fitted => "fitted", Mixed => "mixed"]);
/// ```
///
/// The names must be serde's (`rename_all = "kebab-case"`); a test checks every such enum.
macro_rules! named {
    ($ty:ident, $setting:literal, [$($variant:ident => $name:literal),+ $(,)?]) => {
        impl $ty {
            /// Every choice.
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];

            /// The name used on the command line and in files.
            pub fn name(&self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::error::Error;

            fn from_str(s: &str) -> $crate::error::Result<Self> {
                let s = s.trim();
                $ty::ALL
                    .into_iter()
                    .find(|c| c.name() == s)
                    .ok_or_else(|| $crate::error::Error::Config {
                        name: $setting,
                        message: format!(
                            "unknown {} `{s}`; expected {}",
                            $setting,
                            $crate::named::choices(&[$($name),+])
                        ),
                    })
            }
        }
    };
}

pub(crate) use named;

/// `a or b`, or `one of a, b, c`: the choices an error lists.
pub(crate) fn choices(names: &[&str]) -> String {
    match names {
        [a, b] => format!("{a} or {b}"),
        _ => format!("one of {}", names.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use crate::posterior::{Ellipses, Proposal, Rejuvenation, Sampler};
    use crate::select::Strategy;

    /// Each choice's name is serde's, reads back, and another name is refused by the setting's
    /// name with the choices listed.
    fn check<T>(all: &[T], setting: &str)
    where
        T: std::str::FromStr<Err = crate::Error>
            + std::fmt::Display
            + serde::Serialize
            + PartialEq
            + std::fmt::Debug,
    {
        for c in all {
            let name = c.to_string();
            assert_eq!(serde_json::to_value(c).unwrap(), name.as_str(), "{name}");
            assert_eq!(&format!(" {name} ").parse::<T>().unwrap(), c);
        }
        let e = "nonesuch".parse::<T>().unwrap_err().to_string();
        assert!(e.contains(setting) && e.contains("`nonesuch`"), "{e}");
        for c in all {
            assert!(e.contains(&c.to_string()), "{e}");
        }
    }

    #[test]
    fn every_named_choice_is_serdes_name_and_reads_back() {
        check(&Ellipses::ALL, "ellipses");
        check(&Rejuvenation::ALL, "rejuvenation");
        check(&Proposal::ALL, "proposal");
        check(&Sampler::ALL, "sampler");
        check(&Strategy::ALL, "strategy");
        assert_eq!(super::choices(&["a", "b"]), "a or b");
        assert_eq!(super::choices(&["a", "b", "c"]), "one of a, b, c");
    }
}
