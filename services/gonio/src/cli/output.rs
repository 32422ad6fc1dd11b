//! How a command answers: lines for people, or under `--json` one JSON document on stdout for
//! scripts and nothing else there (progress bars, logs and errors go to stderr).

use serde::Serialize;

#[derive(Debug, Clone, Copy, Default)]
pub struct Output {
    json: bool,
}

impl Output {
    pub fn new(json: bool) -> Self {
        Output { json }
    }

    pub fn is_json(self) -> bool {
        self.json
    }

    /// Under `--json`, prints `document`: the command's whole answer.
    pub fn document<T: Serialize + ?Sized>(self, document: &T) -> anyhow::Result<()> {
        if self.json {
            println!("{}", serde_json::to_string_pretty(document)?);
        }
        Ok(())
    }

    /// Under `--json`, one event of a long-running command (serve, worker) as a line of JSON.
    pub fn event(self, event: &serde_json::Value) {
        use std::io::Write as _;
        if self.json {
            let mut stdout = std::io::stdout().lock();
            // A closed stdout must not stop a service: its lines are for whoever watches.
            let _ = writeln!(stdout, "{event}");
            let _ = stdout.flush();
        }
    }
}

/// A line for people: printed unless the command answers in JSON.
macro_rules! say {
    ($out:expr, $($arg:tt)*) => {
        if !$out.is_json() {
            println!($($arg)*);
        }
    };
}
pub(crate) use say;
