//! The loop's notices for the user: what happened that was not (yet) a fault, in order.
//!
//! A line is said once in a row; a notice whose count runs up cycle after cycle while its
//! condition lasts (a tendon slack, a servo silent) keeps one line per servo, holding its
//! longest run, rather than a line for each cycle of each run.

use crate::control::fault::Notice;

/// The notices of one run (or one step of it), one line each, in order.
#[derive(Debug, Default)]
pub struct Notices {
    lines: Vec<String>,
    /// (what runs, servo ID, longest count, its line).
    runs: Vec<(&'static str, u8, u32, usize)>,
}

impl Notices {
    /// Adds `text` unless it is the last line already.
    pub fn push(&mut self, text: String) {
        if self.lines.last() != Some(&text) {
            self.lines.push(text);
        }
    }

    /// Adds the fault policy's notice `n`.
    pub fn push_notice(&mut self, n: &Notice) {
        let Some((what, id, count)) = n.running() else { return self.push(n.to_string()) };
        match self.runs.iter_mut().find(|r| r.0 == what && r.1 == id) {
            Some(run) if count > run.2 => {
                run.2 = count;
                self.lines[run.3] = n.to_string();
            }
            Some(_) => {}
            None => {
                self.runs.push((what, id, count, self.lines.len()));
                self.lines.push(n.to_string());
            }
        }
    }

    /// Forgets every line.
    pub fn clear(&mut self) {
        self.lines.clear();
        self.runs.clear();
    }

    /// The lines so far; none are left.
    pub fn take(&mut self) -> Vec<String> {
        self.runs.clear();
        std::mem::take(&mut self.lines)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_running_count_keeps_one_line_per_servo_with_its_longest_run() {
        let mut n = Notices::default();
        for cycles in [1, 2, 3, 1, 2] {
            n.push_notice(&Notice::Slack { id: 5, cycles });
        }
        n.push_notice(&Notice::NoReply { id: 5, missed_cycles: 1 });
        n.push("state read: no reply".to_string());
        n.push("state read: no reply".to_string());
        n.push_notice(&Notice::Slack { id: 2, cycles: 1 });
        n.push_notice(&Notice::Slack { id: 5, cycles: 4 });
        n.push_notice(&Notice::Cooled { id: 5, temperature_c: 60.0 });
        assert_eq!(
            n.take(),
            vec![
                Notice::Slack { id: 5, cycles: 4 }.to_string(),
                Notice::NoReply { id: 5, missed_cycles: 1 }.to_string(),
                "state read: no reply".to_string(),
                Notice::Slack { id: 2, cycles: 1 }.to_string(),
                Notice::Cooled { id: 5, temperature_c: 60.0 }.to_string(),
            ]
        );
        // Taken: the next run starts afresh.
        n.push_notice(&Notice::Slack { id: 5, cycles: 1 });
        assert_eq!(n.take(), vec![Notice::Slack { id: 5, cycles: 1 }.to_string()]);
    }
}
