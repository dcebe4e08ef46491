//! The log of every binary: human-readable lines on stderr, filtered by
//! `RUST_LOG` (an `EnvFilter` directive), else by the binary's default
//! level; colours only on a terminal, so that log files stay plain text.

use tracing_subscriber::fmt::MakeWriter;
use tracing_subscriber::layer::{Layer, SubscriberExt};
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::EnvFilter;

/// The default level of a long-running process: its start, stop and warnings.
pub const PROCESS_DEFAULT: &str = "info";
/// The default level of a tool whose stdout is its result: warnings only.
pub const TOOL_DEFAULT: &str = "warn";

/// `RUST_LOG` if it is set and parses, else `default`.
pub fn env_filter(default: &str) -> EnvFilter {
    EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default))
}

/// The stderr log as a layer, filtered on its own: a layer beside it (the
/// planner's audit) still sees every event.
pub fn stderr_layer<S>(default: &str) -> impl Layer<S> + Send + Sync + 'static
where
    S: tracing::Subscriber + for<'a> LookupSpan<'a>,
{
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    layer_to(std::io::stderr, ansi, env_filter(default))
}

fn layer_to<S, W>(writer: W, ansi: bool, filter: EnvFilter) -> impl Layer<S> + Send + Sync + 'static
where
    S: tracing::Subscriber + for<'a> LookupSpan<'a>,
    W: for<'w> MakeWriter<'w> + Send + Sync + 'static,
{
    tracing_subscriber::fmt::layer()
        .with_writer(writer)
        .with_ansi(ansi)
        .with_filter(filter)
}

/// Installs the stderr log as the process's global subscriber.
pub fn init(default: &str) {
    init_with(default, tracing_subscriber::layer::Identity::new());
}

/// Installs the stderr log and `extra` (which `RUST_LOG` does not filter).
pub fn init_with<L>(default: &str, extra: L)
where
    L: Layer<tracing_subscriber::Registry> + Send + Sync + 'static,
{
    tracing_subscriber::registry()
        .with(extra)
        .with(stderr_layer(default))
        .init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// A writer into a shared buffer.
    #[derive(Clone, Default)]
    struct Buffer(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Buffer {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl<'w> MakeWriter<'w> for Buffer {
        type Writer = Buffer;
        fn make_writer(&'w self) -> Self::Writer {
            self.clone()
        }
    }

    /// Counts the events it sees.
    #[derive(Clone, Default)]
    struct Counter(Arc<Mutex<usize>>);

    impl<S: tracing::Subscriber> Layer<S> for Counter {
        fn on_event(&self, _: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
            *self.0.lock().unwrap() += 1;
        }
    }

    #[test]
    fn the_filter_is_the_logs_own_and_a_layer_beside_it_sees_every_event() {
        let buffer = Buffer::default();
        let counter = Counter::default();
        let subscriber = tracing_subscriber::registry()
            .with(counter.clone())
            .with(layer_to(
                buffer.clone(),
                false,
                EnvFilter::new(TOOL_DEFAULT),
            ));
        tracing::subscriber::with_default(subscriber, || {
            tracing::info!("below the level");
            tracing::warn!("at the level");
        });
        let text = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
        assert!(text.contains("at the level"), "{text}");
        assert!(!text.contains("below the level"), "{text}");
        // Plain text without a terminal: no escape sequences.
        assert!(!text.contains('\u{1b}'), "{text:?}");
        assert_eq!(*counter.0.lock().unwrap(), 2);
    }
}
