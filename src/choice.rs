//! Named choices: the enums a user picks by name (agent, preset, dataset kind, video format,
//! camera view, encoder). Each says how it is spelt and what it means, so front ends (the
//! command line, sweep files) parse them without the library depending on any of them.

/// An enum chosen by name.
pub trait Choice: Copy + PartialEq + Send + Sync + 'static {
    /// Every value, in the order help texts list them.
    const ALL: &'static [Self];

    /// The name users type.
    fn name(self) -> &'static str;

    /// One line on what the value means.
    fn help(self) -> &'static str;

    /// The value of a name, exactly as [`Choice::name`] spells it.
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// The names, for error messages.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|c| c.name()).collect()
    }
}

/// Implements [`Choice`] from a table: `impl_choice!(Type { Variant => "name", "help"; ... })`.
macro_rules! impl_choice {
    ($ty:ident { $($variant:ident => $name:literal, $help:literal;)+ }) => {
        impl $crate::choice::Choice for $ty {
            const ALL: &'static [$ty] = &[$($ty::$variant),+];
            fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
            fn help(self) -> &'static str {
                match self {
                    $($ty::$variant => $help),+
                }
            }
        }
    };
}

pub(crate) use impl_choice;

#[cfg(test)]
mod tests {
    use super::Choice;
    use crate::agents::config::{AgentKind, Preset};
    use crate::collect::AntMazeKind;
    use crate::nn::EncoderKind;
    use crate::render::{VideoFormat, View};

    fn round_trips<T: Choice + std::fmt::Debug>() {
        for &c in T::ALL {
            assert_eq!(T::from_name(c.name()), Some(c));
            assert!(!c.help().is_empty(), "{c:?} has no help");
        }
        let mut names = T::names();
        names.dedup();
        assert_eq!(names.len(), T::ALL.len(), "names are distinct");
        assert_eq!(T::from_name("no-such-name"), None);
    }

    #[test]
    fn every_choice_parses_its_own_names() {
        round_trips::<AgentKind>();
        round_trips::<Preset>();
        round_trips::<AntMazeKind>();
        round_trips::<VideoFormat>();
        round_trips::<View>();
        round_trips::<EncoderKind>();
        // The spellings users and sweep files already use.
        assert_eq!(EncoderKind::ImpalaSmall.name(), "impala-small");
        assert_eq!(Preset::from_name("cpu"), Some(Preset::Cpu));
    }
}
