//! Config enums written as one word (`feedback = "navigation"`, `--feedback navigation`): the
//! word of each variant once, and from it `name()` and `FromStr` ([`config_words!`]).

/// `"a"`, `"a" or "b"`, `"a", "b" or "c"`: the words a value may take, for an error.
pub(crate) fn expected(words: &[&str]) -> String {
    let quoted: Vec<String> = words.iter().map(|word| format!("{word:?}")).collect();
    match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

/// `name()` (the word of a variant) and `FromStr` (the variant of a word, white space around it
/// ignored; otherwise `"<text>": expected "a", "b" or "c"`) for an enum of unit variants, from one
/// table `Enum { Variant => "word", ... }`.
macro_rules! config_words {
    ($enum:ident { $($variant:ident => $word:literal),+ $(,)? }) => {
        impl $enum {
            /// The word the config and the command line use.
            pub fn name(self) -> &'static str {
                match self {
                    $($enum::$variant => $word,)+
                }
            }
        }

        impl std::str::FromStr for $enum {
            type Err = String;
            fn from_str(text: &str) -> Result<Self, String> {
                [$($enum::$variant),+]
                    .into_iter()
                    .find(|value| value.name() == text.trim())
                    .ok_or_else(|| format!("{text:?}: expected {}", $crate::config::words::expected(&[$($word),+])))
            }
        }
    };
}

pub(crate) use config_words;

#[cfg(test)]
mod tests {
    use crate::calibration::feedback::Feedback;
    use crate::calibration::precalibration::Precalibration;
    use crate::config::ModelName;

    /// Every word names its variant and back; any other text is refused, listing the words.
    #[test]
    fn words_name_their_variants_and_nothing_else() {
        for value in [Precalibration::Auto, Precalibration::On, Precalibration::Off] {
            assert_eq!(value.name().parse::<Precalibration>(), Ok(value));
        }
        for value in [Feedback::None, Feedback::Parameters, Feedback::Navigation] {
            assert_eq!(format!(" {} ", value.name()).parse::<Feedback>(), Ok(value));
        }
        for value in [ModelName::Paper, ModelName::Extended] {
            assert_eq!(value.name().parse::<ModelName>(), Ok(value));
        }
        assert_eq!("yes".parse::<Precalibration>(), Err("\"yes\": expected \"auto\", \"on\" or \"off\"".to_string()));
        assert_eq!("open".parse::<Feedback>(), Err("\"open\": expected \"none\", \"parameters\" or \"navigation\"".to_string()));
        assert_eq!("full".parse::<ModelName>(), Err("\"full\": expected \"paper\" or \"extended\"".to_string()));
    }
}
