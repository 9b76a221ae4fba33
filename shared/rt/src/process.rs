//! Process set-up shared by Detour's binaries: the log subscriber and the shutdown signal.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Lines the log writer holds for its thread, beyond which new lines are dropped rather than
/// block the caller. tracing-appender's default (128 000 lines) preallocates 4 MiB, a third of
/// the daemon's resident memory; the binaries throttle their repeated messages, so a burst of
/// this many lines is far beyond what they log.
pub const LOG_BUFFER_LINES: usize = 4096;

/// Installs the tracing subscriber: level from `RUST_LOG` (default `default_level`), written to
/// stderr through a non-blocking writer so a real-time loop never waits on the terminal or the
/// journal. Keep the returned guard alive until exit: dropping it flushes the log.
pub fn init_logging(default_level: &str) -> tracing_appender::non_blocking::WorkerGuard {
    let (writer, guard) = tracing_appender::non_blocking::NonBlockingBuilder::default()
        .buffered_lines_limit(LOG_BUFFER_LINES)
        .finish(std::io::stderr());
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .with_target(false)
        .with_ansi(ansi)
        .init();
    guard
}

/// A flag that SIGINT and SIGTERM set.
pub fn shutdown_on_signals() -> Result<Arc<AtomicBool>, ctrlc::Error> {
    let flag = Arc::new(AtomicBool::new(false));
    let handler_flag = Arc::clone(&flag);
    ctrlc::set_handler(move || handler_flag.store(true, Ordering::Relaxed))?;
    Ok(flag)
}
