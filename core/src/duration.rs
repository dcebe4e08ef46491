//! Time values on the command lines: every time flag of every CLI takes a
//! duration with its unit (`80ms`, `0.25s`, `2min`: humantime's units) or a
//! plain number in the flag's own unit (its `value_name`, `MS` or `S`), so
//! that one style works everywhere and scripts written with plain numbers
//! keep working. Each returns the value in the flag's unit; the flag's own
//! range check (which names the flag) then applies to plain numbers and
//! durations alike.

/// A time flag's value that is neither a number nor a duration (clap
/// prefixes it with the flag and the value).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("neither a number nor a duration such as 80ms or 0.5s ({reason})")]
pub struct DurationError {
    /// The text given.
    pub value: String,
    /// Why humantime refused it.
    pub reason: String,
}

/// A clap value parser for a flag in milliseconds.
pub fn millis(value: &str) -> Result<f64, DurationError> {
    in_unit(value, 1e-3)
}

/// A clap value parser for a flag in seconds.
pub fn seconds(value: &str) -> Result<f64, DurationError> {
    in_unit(value, 1.0)
}

fn in_unit(value: &str, unit_s: f64) -> Result<f64, DurationError> {
    let text = value.trim();
    // A plain number (also NaN, infinities, negatives: the range check
    // that names the flag refuses them).
    if let Ok(plain) = text.parse::<f64>() {
        return Ok(plain);
    }
    humantime::parse_duration(text)
        .map(|d| d.as_secs_f64() / unit_s)
        .map_err(|e| DurationError {
            value: value.to_owned(),
            reason: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_numbers_are_in_the_flags_unit_and_durations_convert() {
        assert_eq!(millis("80"), Ok(80.0));
        assert_eq!(millis("80ms"), Ok(80.0));
        assert_eq!(millis("0.25s"), Ok(250.0));
        assert_eq!(seconds("3"), Ok(3.0));
        assert_eq!(seconds("500ms"), Ok(0.5));
        assert_eq!(seconds("2min"), Ok(120.0));
        assert_eq!(seconds(" 1.5s "), Ok(1.5));
        // Left to the flag's own check, which names the flag.
        assert!(millis("nan").unwrap().is_nan());
        assert_eq!(millis("-5"), Ok(-5.0));
    }

    #[test]
    fn anything_else_is_an_error_that_shows_the_expected_form() {
        for bad in ["80 parsecs", "ms", "", "-5ms", "1e400x"] {
            let error = millis(bad).unwrap_err();
            assert_eq!(error.value, bad);
            assert!(error.to_string().contains("80ms or 0.5s"), "{bad}: {error}");
        }
    }
}
