//! Commands timed as a user would see them: under /usr/bin/time (when there is one), so the wall
//! time and the peak resident memory include reading the files.

use anyhow::{Context, bail};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// Wall seconds and peak resident MiB of a command, with stdout sent to `stdout_to`.
pub fn timed(cmd: Command, stdout_to: Option<&Path>) -> anyhow::Result<(f64, Option<f64>)> {
    let time = Path::new("/usr/bin/time");
    let t0 = Instant::now();
    let mut c = if time.exists() {
        let mut c = Command::new(time);
        c.arg("-f")
            .arg("%e %M")
            .arg(cmd.get_program())
            .args(cmd.get_args());
        for (k, v) in cmd.get_envs() {
            if let Some(v) = v {
                c.env(k, v);
            }
        }
        c
    } else {
        cmd
    };
    let out = c.output().context("run the benchmarked command")?;
    let wall = t0.elapsed().as_secs_f64();
    if !out.status.success() {
        bail!(
            "{:?} failed: {}",
            c.get_program(),
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
    }
    if let Some(p) = stdout_to {
        std::fs::write(p, &out.stdout)?;
    }
    let rss = peak_mib(&String::from_utf8_lossy(&out.stderr));
    Ok((wall, rss.filter(|_| time.exists())))
}

/// The peak resident MiB in a command's stderr under `/usr/bin/time -f "%e %M"`: the last word,
/// whatever came before it. A tool that leaves a progress bar without a newline (bsdf2ttree)
/// puts time's line on the bar's.
fn peak_mib(stderr: &str) -> Option<f64> {
    stderr
        .split_whitespace()
        .last()
        .and_then(|w| w.parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::peak_mib;

    #[test]
    fn the_peak_is_read_after_a_progress_bar_without_a_newline() {
        let stderr = "bsdf2ttree: Evaluating inside reflectance...\n----**|**/ 887.26 94656\n";
        assert_eq!(peak_mib(stderr), Some(94656.0 / 1024.0));
        assert_eq!(peak_mib("1.50 2048\n"), Some(2.0));
        assert_eq!(peak_mib("no figures here\n"), None);
    }
}
