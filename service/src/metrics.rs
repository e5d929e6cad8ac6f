//! `/metrics` in the Prometheus text format. Job counts and encode times come from the queue's
//! database, so every front of a scaled-out service reports the same figures (while the
//! database is down, the last figures read, beside `crb_database_up 0`); byte counters are
//! this process's own (they reset when it restarts, as Prometheus counters may).

use std::fmt::Write as _;

use crate::job::JobState;

/// Upper bounds of the encode-seconds histogram's buckets.
const SECONDS_BUCKETS: [f64; 10] = [0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0, 1800.0, 3600.0];

/// The figures read from the queue's database, kept to answer scrapes while it is down.
#[derive(Clone, Debug, Default)]
pub struct JobFigures {
    /// Jobs per state, in [`JobState::ALL`] order.
    pub counts: [u64; 4],
    /// Done jobs that took at most each bucket's upper bound of encode seconds (cumulative).
    pub seconds_buckets: [u64; SECONDS_BUCKETS.len()],
    /// Done jobs.
    pub seconds_count: u64,
    /// Encode seconds of the done jobs, summed.
    pub seconds_sum: f64,
    /// Total size of the done jobs' results.
    pub result_bytes: u64,
}

impl JobFigures {
    /// The figures of jobs per state `counts`, the done jobs' `encode_seconds`, and the total
    /// size of their results.
    pub fn new(counts: [u64; 4], encode_seconds: &[f64], result_bytes: u64) -> JobFigures {
        JobFigures {
            counts,
            seconds_buckets: SECONDS_BUCKETS.map(|le| encode_seconds.iter().filter(|&&x| x <= le).count() as u64),
            seconds_count: encode_seconds.len() as u64,
            seconds_sum: encode_seconds.iter().sum(),
            result_bytes,
        }
    }
}

/// The figures a scrape shows.
pub struct Snapshot {
    /// Whether the job database answered its last probe.
    pub database_up: bool,
    /// From the database; `None` before it was first read.
    pub jobs: Option<JobFigures>,
    /// Upload bytes this process received.
    pub upload_bytes: u64,
    /// Result bytes this process sent.
    pub served_bytes: u64,
}

/// The scrape's text.
pub fn render(s: &Snapshot) -> String {
    let mut out = String::new();
    describe(&mut out, "crb_database_up", "gauge", "Whether the job database answered this process's last probe (1) or not (0).");
    let _ = writeln!(out, "crb_database_up {}", u8::from(s.database_up));
    if let Some(jobs) = &s.jobs {
        describe(&mut out, "crb_jobs", "gauge", "Jobs by state.");
        for (state, n) in JobState::ALL.iter().zip(jobs.counts) {
            let _ = writeln!(out, "crb_jobs{{state=\"{}\"}} {n}", state.name());
        }
        describe(&mut out, "crb_queue_depth", "gauge", "Jobs waiting for a worker.");
        let _ = writeln!(out, "crb_queue_depth {}", jobs.counts[0]);
        describe(&mut out, "crb_encode_seconds", "histogram", "Encode time of the done jobs.");
        for (le, n) in SECONDS_BUCKETS.iter().zip(jobs.seconds_buckets) {
            let _ = writeln!(out, "crb_encode_seconds_bucket{{le=\"{le}\"}} {n}");
        }
        let _ = writeln!(out, "crb_encode_seconds_bucket{{le=\"+Inf\"}} {}", jobs.seconds_count);
        let _ = writeln!(out, "crb_encode_seconds_sum {}", jobs.seconds_sum);
        let _ = writeln!(out, "crb_encode_seconds_count {}", jobs.seconds_count);
        describe(&mut out, "crb_result_bytes_total", "counter", "Bytes of the done jobs' results.");
        let _ = writeln!(out, "crb_result_bytes_total {}", jobs.result_bytes);
    }
    for (name, help, value) in [
        ("crb_upload_bytes_total", "Scene bytes received by this process.", s.upload_bytes),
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
        let jobs = JobFigures::new([2, 1, 3, 0], &[0.2, 3.0, 4000.0], 10);
        let text = render(&Snapshot { database_up: true, jobs: Some(jobs), upload_bytes: 20, served_bytes: 30 });
        for line in [
            "crb_database_up 1",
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

    #[test]
    fn a_database_never_read_shows_only_its_state_and_this_process_counters() {
        let text = render(&Snapshot { database_up: false, jobs: None, upload_bytes: 1, served_bytes: 2 });
        assert!(text.lines().any(|l| l == "crb_database_up 0"), "{text}");
        assert!(!text.contains("crb_jobs"), "{text}");
        assert!(text.lines().any(|l| l == "crb_served_bytes_total 2"), "{text}");
    }
}
