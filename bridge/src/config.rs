//! Loading a Zenoh config file with errors a person can act on: the file,
//! the line and column, and the dotted path of the offending field.
//! Zenoh's own message gives the position but, for a wrong type, not the
//! field, and prints it in `Debug` form.

use std::path::{Path, PathBuf};

/// A Zenoh config file that cannot be used, named by its path.
#[derive(Debug, thiserror::Error)]
#[error("zenoh config {}: {problem}", path.display())]
pub struct ConfigError {
    pub path: PathBuf,
    /// What is wrong, with the line and the field where known.
    pub problem: String,
}

/// Loads `path` as a Zenoh config.
pub fn load(path: &Path) -> Result<zenoh::Config, ConfigError> {
    let refused = |problem: String| ConfigError {
        path: path.to_path_buf(),
        problem,
    };
    let content =
        std::fs::read_to_string(path).map_err(|e| refused(format!("cannot read: {e}")))?;
    if let Some(problem) = explain(&content) {
        return Err(refused(problem));
    }
    // Zenoh validates what serde alone does not (e.g. endpoint syntax).
    zenoh::Config::from_file(path).map_err(|e| refused(e.to_string()))
}

/// What is wrong with a JSON5 Zenoh config, or `None` if it deserializes.
pub fn explain(content: &str) -> Option<String> {
    let mut json5 = match json5::Deserializer::from_str(content) {
        Ok(d) => d,
        Err(e) => return Some(format!("not valid JSON5: {}", describe(&e))),
    };
    let mut track = serde_path_to_error::Track::new();
    let tracked = serde_path_to_error::Deserializer::new(&mut json5, &mut track);
    match zenoh_config::Config::from_deserializer(tracked) {
        Ok(_) => None,
        Err(Ok(_)) => Some("the values parse but fail Zenoh's validation".into()),
        Err(Err(e)) => Some(format!("field `{}`: {}", track.path(), describe(&e))),
    }
}

fn describe(error: &json5::Error) -> String {
    match error {
        json5::Error::Message {
            msg,
            location: Some(at),
        } => {
            // A syntax error's message is pest's multi-line drawing; its
            // last line says what was expected.
            let what = msg.rsplit("= ").next().unwrap_or(msg).trim();
            format!("{what} (line {}, column {})", at.line, at.column)
        }
        json5::Error::Message {
            msg,
            location: None,
        } => msg.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::explain;

    #[test]
    fn a_wrong_type_names_the_field_and_line() {
        let bad = "{\n  mode: \"peer\",\n  scouting: { multicast: { enabled: \"maybe\" } },\n}\n";
        let message = explain(bad).expect("an error");
        assert!(
            message.contains("field `scouting.multicast.enabled`") && message.contains("line 3"),
            "{message}"
        );
    }

    #[test]
    fn an_unknown_field_is_named_with_its_parent() {
        let bad = "{\n  listen: { endpointz: [\"tcp/0.0.0.0:7447\"] },\n}\n";
        let message = explain(bad).expect("an error");
        assert!(
            message.contains("listen")
                && message.contains("endpointz")
                && message.contains("line 2"),
            "{message}"
        );
    }

    #[test]
    fn a_syntax_error_gives_the_line() {
        let message = explain("{\n  mode: \"peer\"\n  listen: {,\n}\n").expect("an error");
        assert!(
            message.contains("not valid JSON5") && message.contains("(line 2, column 9)"),
            "{message}"
        );
        assert!(!message.contains('\n'), "one line: {message}");
    }

    #[test]
    fn the_shipped_configs_are_accepted() {
        for file in [
            "bridge.json5",
            "monitor.json5",
            "bridge-acl.json5",
            "bridge-tls.json5",
            "monitor-tls.json5",
            "router.json5",
            "bridge-router.json5",
            "monitor-router.json5",
            "router-tls.json5",
            "router-client-tls.json5",
        ] {
            let path = format!("{}/../deploy/zenoh/{file}", env!("CARGO_MANIFEST_DIR"));
            let content = std::fs::read_to_string(&path).expect("shipped config");
            assert_eq!(explain(&content), None, "{file}");
        }
    }
}
