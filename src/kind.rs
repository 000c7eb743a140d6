//! What the typed kinds (`EnvKind`, `NetKind`, `AlgoKind`, `NoiseKind`, `Task`, `What`,
//! `Launcher`) share: one canonical name per value, accepted aliases, case-insensitive parsing
//! at the edge (command line, YAML), and the list of valid names for help and errors, all read
//! off the enum itself.
//!
//! A kind implements [`Kind`] and calls [`impl_kind!`](crate::impl_kind) for `FromStr`,
//! `Display`, serde (as its canonical name) and clap's `ValueEnum`.

use crate::Error;

pub trait Kind: Copy + Eq + Sized + 'static {
    /// What the kind is called in errors ("env", "net", ...).
    const WHAT: &'static str;
    /// Every value, in the order help and errors list them.
    fn all() -> &'static [Self];
    /// The canonical name: what config files and run directories record.
    fn name(self) -> &'static str;
    /// Other spellings accepted on input (compared case-insensitively).
    fn aliases(self) -> &'static [&'static str] {
        &[]
    }

    /// Canonical name or alias, any case.
    fn parse(s: &str) -> Result<Self, Error> {
        let t = s.trim();
        Self::all()
            .iter()
            .copied()
            .find(|k| {
                k.name().eq_ignore_ascii_case(t)
                    || k.aliases().iter().any(|a| a.eq_ignore_ascii_case(t))
            })
            .ok_or_else(|| Error::UnknownName {
                kind: Self::WHAT,
                name: s.to_string(),
                valid: Self::names().join(", "),
            })
    }

    fn names() -> Vec<&'static str> {
        Self::all().iter().map(|k| k.name()).collect()
    }
}

/// `FromStr`, `Display`, `Serialize`/`Deserialize` by canonical name, and clap `ValueEnum`
/// (aliases included) for a type that implements [`Kind`].
#[macro_export]
macro_rules! impl_kind {
    ($t:ty) => {
        impl $t {
            /// The canonical name ([`Kind::name`](crate::kind::Kind::name)).
            pub fn as_str(self) -> &'static str {
                $crate::kind::Kind::name(self)
            }
        }
        impl std::str::FromStr for $t {
            type Err = $crate::Error;
            fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
                <$t as $crate::kind::Kind>::parse(s)
            }
        }
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::kind::Kind::name(*self))
            }
        }
        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(
                &self,
                s: S,
            ) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_str($crate::kind::Kind::name(*self))
            }
        }
        impl<'de> serde::Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(
                d: D,
            ) -> std::result::Result<Self, D::Error> {
                let s = <String as serde::Deserialize>::deserialize(d)?;
                <$t as $crate::kind::Kind>::parse(&s).map_err(serde::de::Error::custom)
            }
        }
        impl clap::ValueEnum for $t {
            fn value_variants<'a>() -> &'a [Self] {
                <$t as $crate::kind::Kind>::all()
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(
                    clap::builder::PossibleValue::new($crate::kind::Kind::name(*self))
                        .aliases($crate::kind::Kind::aliases(*self).iter().copied()),
                )
            }
        }
    };
}

/// clap's parser for a kind: our own error line (`unknown env 'x'; valid: ...`, the same as a
/// bad name in a scenario file), and the names and aliases as the flag's possible values in
/// `--help`.
#[derive(Clone)]
pub struct KindParser<K>(std::marker::PhantomData<K>);

impl<K: Kind> KindParser<K> {
    pub fn new() -> Self {
        KindParser(std::marker::PhantomData)
    }
}

impl<K: Kind> Default for KindParser<K> {
    fn default() -> Self {
        Self::new()
    }
}

impl<K: Kind + Send + Sync> clap::builder::TypedValueParser for KindParser<K> {
    type Value = K;

    fn parse_ref(
        &self,
        _cmd: &clap::Command,
        _arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<K, clap::Error> {
        let s = value.to_string_lossy();
        K::parse(&s)
            .map_err(|e| clap::Error::raw(clap::error::ErrorKind::InvalidValue, format!("{e}\n")))
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(K::all().iter().map(|k| {
            clap::builder::PossibleValue::new(k.name()).aliases(k.aliases().iter().copied())
        })))
    }
}
