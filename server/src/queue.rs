//! Which queued job a free worker takes: fair share between users first (the
//! user with the fewest running jobs), then priority (high first), then
//! submission order. So one user's many jobs never hold every worker while
//! another user's job waits, and priority orders a user's own jobs and breaks
//! ties between users who run as many jobs.
//!
//! Priorities are bounded ([`MIN_PRIORITY`]…[`MAX_PRIORITY`]); above
//! [`NORMAL_PRIORITY`] is for admins.
use std::collections::HashMap;

pub const MIN_PRIORITY: i32 = -10;
pub const NORMAL_PRIORITY: i32 = 0;
pub const MAX_PRIORITY: i32 = 10;

/// Why a `?priority` is refused.
#[derive(Debug, PartialEq, Eq)]
pub enum PriorityError {
    /// Outside [`MIN_PRIORITY`]…[`MAX_PRIORITY`].
    OutOfRange(i64),
    /// Above normal, asked by a user who is not an admin.
    AdminOnly(i64),
}

impl std::fmt::Display for PriorityError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PriorityError::OutOfRange(p) => write!(
                f,
                "priority must be an integer in [{MIN_PRIORITY}, {MAX_PRIORITY}], got {p}"
            ),
            PriorityError::AdminOnly(p) => write!(
                f,
                "priority {p} is above normal ({NORMAL_PRIORITY}); only admins may raise a job's priority"
            ),
        }
    }
}

/// The priority a caller may give a job.
pub fn check_priority(p: i64, admin: bool) -> Result<i32, PriorityError> {
    if !(MIN_PRIORITY as i64..=MAX_PRIORITY as i64).contains(&p) {
        return Err(PriorityError::OutOfRange(p));
    }
    if p > NORMAL_PRIORITY as i64 && !admin {
        return Err(PriorityError::AdminOnly(p));
    }
    Ok(p as i32)
}

#[derive(Clone, Debug)]
struct Waiting {
    id: u64,
    priority: i32,
    owner: String,
}

/// The queued jobs and how many jobs each user has running.
#[derive(Debug, Default)]
pub struct FairQueue {
    waiting: Vec<Waiting>,
    running: HashMap<String, u32>,
}

impl FairQueue {
    pub fn push(&mut self, id: u64, priority: i32, owner: &str) {
        self.waiting.push(Waiting {
            id,
            priority,
            owner: owner.to_string(),
        });
    }

    /// Take the next job (fewest running of its owner, then priority, then
    /// FIFO) and count it as running for its owner.
    pub fn pop(&mut self) -> Option<(u64, String)> {
        let running = |o: &str| self.running.get(o).copied().unwrap_or(0);
        let (k, _) = self
            .waiting
            .iter()
            .enumerate()
            .min_by_key(|(_, w)| (running(&w.owner), -(w.priority as i64), w.id))?;
        let w = self.waiting.swap_remove(k);
        *self.running.entry(w.owner.clone()).or_insert(0) += 1;
        Some((w.id, w.owner))
    }

    /// A job taken by [`pop`](Self::pop) stopped running.
    pub fn done(&mut self, owner: &str) {
        if let Some(n) = self.running.get_mut(owner) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                self.running.remove(owner);
            }
        }
    }

    /// Forget a queued job (cancelled or deleted before it ran).
    pub fn remove(&mut self, id: u64) {
        self.waiting.retain(|w| w.id != id);
    }

    pub fn len(&self) -> usize {
        self.waiting.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One user's 16 jobs do not hold both workers while another user's job
    /// waits: with ada running one, bob's job is next although submitted last.
    #[test]
    fn fewest_running_first_then_priority_then_fifo() {
        let mut q = FairQueue::default();
        for id in 1..=16 {
            q.push(id, 0, "ada");
        }
        q.push(17, -5, "bob");
        assert_eq!(q.pop(), Some((1, "ada".into())));
        assert_eq!(q.pop(), Some((17, "bob".into())), "bob runs none yet");
        assert_eq!(q.pop(), Some((2, "ada".into())));
        q.done("bob");
        q.push(18, 0, "bob");
        q.push(19, 3, "bob");
        assert_eq!(q.pop(), Some((19, "bob".into())), "priority within a user");
        assert_eq!(q.pop(), Some((18, "bob".into())), "ada runs 2, bob 1");
        q.remove(3);
        assert_eq!(q.pop(), Some((4, "ada".into())));
        assert_eq!(q.len(), 12);
    }

    #[test]
    fn priority_bounds_and_admin_only_above_normal() {
        assert_eq!(check_priority(0, false), Ok(0));
        assert_eq!(check_priority(-10, false), Ok(-10));
        assert_eq!(check_priority(10, true), Ok(10));
        assert_eq!(check_priority(1, false), Err(PriorityError::AdminOnly(1)));
        assert_eq!(
            check_priority(2147483647, true),
            Err(PriorityError::OutOfRange(2147483647))
        );
        assert_eq!(
            check_priority(-11, true),
            Err(PriorityError::OutOfRange(-11))
        );
        assert!(check_priority(11, true)
            .unwrap_err()
            .to_string()
            .contains("[-10, 10]"));
    }
}
