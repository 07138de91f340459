//! Enums with a fixed set of names (command-line values, config words): one implementation
//! of `name()`, [`FromStr`](std::str::FromStr) and [`Display`](std::fmt::Display), given by
//! [`named_enum!`](crate::named_enum).
//!
//! The parse error is a config error of the setting's key that lists the allowed names:
//! ``invalid setting `features`: `xyz` is not one of: inv, raw``.

/// The variant called `s` in `names`, each variant with one or more names (compared
/// exactly, or ignoring ASCII case when `ignore_case`).
///
/// ```
/// let names = [(1, "one"), (2, "two"), (2, "deux")];
/// assert_eq!(magcore::names::find(&names, "deux", false), Some(2));
/// assert_eq!(magcore::names::find(&names, "ONE", true), Some(1));
/// assert_eq!(magcore::names::find(&names, "ONE", false), None);
/// ```
pub fn find<T: Copy>(names: &[(T, &str)], s: &str, ignore_case: bool) -> Option<T> {
    names
        .iter()
        .find(|(_, n)| {
            if ignore_case {
                n.eq_ignore_ascii_case(s)
            } else {
                *n == s
            }
        })
        .map(|&(v, _)| v)
}

/// The message of a name that is none of `allowed`.
///
/// ```
/// assert_eq!(magcore::names::not_one_of("xyz", &["inv", "raw"]), "`xyz` is not one of: inv, raw");
/// ```
pub fn not_one_of(s: &str, allowed: &[&str]) -> String {
    format!("`{s}` is not one of: {}", allowed.join(", "))
}

/// Gives a fieldless enum its names: an inherent `name()` (the first name of each variant),
/// `FromStr` (any of the names; otherwise `<error>::config(key, "`x` is not one of: ...")`,
/// listing the first names in the order given) and `Display` (the name).
///
/// `error` is any type with a `config(key, message)` constructor ([`crate::Error`],
/// magnet-model's `ModelError`). Further names of a variant are accepted aliases;
/// `ignore_case` makes the comparison ignore ASCII case.
///
/// ```
/// #[derive(Debug, Clone, Copy, PartialEq)]
/// enum Speed { Slow, Fast }
/// magcore::named_enum!(Speed, key = "speed", error = magcore::Error, {
///     Slow => "slow" | "walk",
///     Fast => "fast",
/// });
/// assert_eq!(Speed::Fast.name(), "fast");
/// assert_eq!("walk".parse::<Speed>().unwrap(), Speed::Slow);
/// assert_eq!(Speed::Slow.to_string(), "slow");
/// let e = "run".parse::<Speed>().unwrap_err().to_string();
/// assert!(e.contains("`run` is not one of: slow, fast"), "{e}");
/// ```
#[macro_export]
macro_rules! named_enum {
    ($ty:ident, key = $key:literal, error = $err:ty, $(ignore_case = $fold:literal,)? {
        $($variant:ident => $name:literal $(| $alias:literal)*),+ $(,)?
    }) => {
        impl $ty {
            /// Name as used on the command line and in configs.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = $err;

            fn from_str(s: &str) -> ::std::result::Result<Self, $err> {
                const NAMES: &[($ty, &str)] = &[$(($ty::$variant, $name) $(, ($ty::$variant, $alias))*),+];
                $crate::names::find(NAMES, s, false $(|| $fold)?)
                    .ok_or_else(|| <$err>::config($key, $crate::names::not_one_of(s, &[$($name),+])))
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}
