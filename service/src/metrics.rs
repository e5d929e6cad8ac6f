//! `/metrics` in the Prometheus text format. Job counts and encode times come from the queue's
//! database, so every front of a scaled-out service reports the same figures; byte counters
//! are this process's own (they reset when it restarts, as Prometheus counters may).

use std::fmt::Write as _;

use crate::job::JobState;

/// Upper bounds of the encode-seconds histogram's buckets.
const SECONDS_BUCKETS: [f64; 10] = [0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0, 1800.0, 3600.0];

/// The figures a scrape shows.
pub struct Snapshot {
    /// Jobs per state, in [`JobState::ALL`] order.
    pub counts: [u64; 4],
    /// Encode seconds of every done job.
    pub encode_seconds: Vec<f64>,
    /// Total size of the done jobs' results.
    pub result_bytes: u64,
    /// Upload bytes this process received.
    pub upload_bytes: u64,
    /// Result bytes this process sent.
    pub served_bytes: u64,
}

/// The scrape's text.
pub fn render(s: &Snapshot) -> String {
    let mut out = String::new();
    describe(&mut out, "crb_jobs", "gauge", "Jobs by state.");
    for (state, n) in JobState::ALL.iter().zip(s.counts) {
        let _ = writeln!(out, "crb_jobs{{state=\"{}\"}} {n}", state.name());
    }
    describe(&mut out, "crb_queue_depth", "gauge", "Jobs waiting for a worker.");
    let _ = writeln!(out, "crb_queue_depth {}", s.counts[0]);
    describe(&mut out, "crb_encode_seconds", "histogram", "Encode time of the done jobs.");
    for le in SECONDS_BUCKETS {
        let n = s.encode_seconds.iter().filter(|&&x| x <= le).count();
        let _ = writeln!(out, "crb_encode_seconds_bucket{{le=\"{le}\"}} {n}");
    }
    let _ = writeln!(out, "crb_encode_seconds_bucket{{le=\"+Inf\"}} {}", s.encode_seconds.len());
    let _ = writeln!(out, "crb_encode_seconds_sum {}", s.encode_seconds.iter().fold(0.0, |a, b| a + b));
    let _ = writeln!(out, "crb_encode_seconds_count {}", s.encode_seconds.len());
    for (name, help, value) in [
        ("crb_upload_bytes_total", "Scene bytes received by this process.", s.upload_bytes),
        ("crb_result_bytes_total", "Bytes of the done jobs' results.", s.result_bytes),
        ("crb_served_bytes_total", "Result bytes sent by this process.", s.served_bytes),
    ] {
        describe(&mut out, name, "counter", help);
        let _ = writeln!(out, "{name} {value}");
    }
    out
}

fn describe(out: &mut String, name: &str, kind: &str, help: &str) {
    let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_histogram_is_cumulative() {
        let text = render(&Snapshot { counts: [2, 1, 3, 0], encode_seconds: vec![0.2, 3.0, 4000.0], result_bytes: 10, upload_bytes: 20, served_bytes: 30 });
        for line in [
            "crb_jobs{state=\"queued\"} 2",
            "crb_jobs{state=\"failed\"} 0",
            "crb_queue_depth 2",
            "crb_encode_seconds_bucket{le=\"0.5\"} 1",
            "crb_encode_seconds_bucket{le=\"5\"} 2",
            "crb_encode_seconds_bucket{le=\"3600\"} 2",
            "crb_encode_seconds_bucket{le=\"+Inf\"} 3",
            "crb_encode_seconds_count 3",
            "crb_upload_bytes_total 20",
            "crb_served_bytes_total 30",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} in\n{text}");
        }
    }
}
