//! The one look of every progress bar (indicatif, on stderr; hidden when stderr is not a
//! terminal, so result files and logs never hold one).

use indicatif::{ProgressBar, ProgressStyle};

/// How a bar counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Count {
    /// The share done, `42%`.
    Percent,
    /// Steps done of all, `42/100`.
    Steps,
}

/// A bar of `len` steps: `label` (none when empty), the bar, the count, the message (set
/// with `set_message`; end it with a space), the time left.
pub fn bar(len: u64, label: &str, count: Count) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(style(label, count));
    bar
}

fn style(label: &str, count: Count) -> ProgressStyle {
    ProgressStyle::with_template(&template(label, count))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
}

fn template(label: &str, count: Count) -> String {
    let label = if label.is_empty() { String::new() } else { format!("{label} ") };
    let count = match count {
        Count::Percent => "{percent:>3}%",
        Count::Steps => "{pos}/{len}",
    };
    // An empty message leaves one space before the ETA.
    format!("{label}{{bar:40.cyan/blue}} {count} {{msg}}ETA {{eta}}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_style_is_a_valid_template() {
        assert_eq!(template("", Count::Percent), "{bar:40.cyan/blue} {percent:>3}% {msg}ETA {eta}");
        assert_eq!(
            template("realize", Count::Steps),
            "realize {bar:40.cyan/blue} {pos}/{len} {msg}ETA {eta}"
        );
        for label in ["", "start postures"] {
            for count in [Count::Percent, Count::Steps] {
                assert!(ProgressStyle::with_template(&template(label, count)).is_ok());
            }
        }
    }
}
