//! Pieces shared by the commands: the parser of `--form(s)` values and the progress bar.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use safeteach::DynamicsForm;
use std::io::IsTerminal;
use std::time::Duration;

/// The clap parser of a `--form(s)` value: the names and one-line descriptions of
/// [`DynamicsForm::ALL`] as the possible values, parsed with `DynamicsForm`'s `FromStr`.
#[derive(Clone, Copy, Debug)]
pub struct FormParser;

impl FormParser {
    fn value(f: DynamicsForm) -> PossibleValue {
        PossibleValue::new(f.as_str()).help(f.description())
    }

    fn names() -> PossibleValuesParser {
        PossibleValuesParser::new(DynamicsForm::ALL.map(Self::value))
    }
}

impl TypedValueParser for FormParser {
    type Value = DynamicsForm;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<DynamicsForm, clap::Error> {
        // The possible-values parser gives clap's usual "invalid value … [possible values: …]".
        let name = Self::names().parse_ref(cmd, arg, value)?;
        name.parse()
            .map_err(|e| clap::Error::raw(clap::error::ErrorKind::InvalidValue, e))
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(DynamicsForm::ALL.into_iter().map(Self::value)))
    }
}

/// A progress bar on stderr with the given indicatif template, hidden when stderr is not a
/// terminal.
pub fn progress_bar(total: u64, template: &str, tick: Duration) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total), target);
    let style = ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.enable_steady_tick(tick);
    bar
}
