//! The time after which a long computation gives up: a request's timeout, carried into
//! the core so that work nobody waits for any more stops instead of running on.

use std::time::Instant;

use crate::geometry::error::{GeometryError, Result};

/// A moment to give up at, or none.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Deadline(Option<Instant>);

impl Deadline {
    /// No deadline: run to the end.
    pub const NONE: Self = Self(None);

    /// Give up at `when`.
    pub fn at(when: Instant) -> Self {
        Self(Some(when))
    }

    /// Whether the deadline has passed: for loops that stop early and leave the error
    /// to their caller's [`Deadline::check`].
    pub fn passed(&self) -> bool {
        self.0.is_some_and(|when| Instant::now() >= when)
    }

    /// [`GeometryError::DeadlinePassed`] once the deadline has passed.
    pub fn check(&self) -> Result<()> {
        if self.passed() {
            Err(GeometryError::DeadlinePassed)
        } else {
            Ok(())
        }
    }

    /// The time left, when there is a deadline (zero once it has passed).
    pub fn remaining(&self) -> Option<std::time::Duration> {
        self.0
            .map(|when| when.saturating_duration_since(Instant::now()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_passed_deadline_stops() {
        assert_eq!(Deadline::NONE.check(), Ok(()));
        let later = Instant::now() + std::time::Duration::from_secs(3600);
        assert_eq!(Deadline::at(later).check(), Ok(()));
        assert_eq!(
            Deadline::at(Instant::now()).check(),
            Err(GeometryError::DeadlinePassed)
        );
    }
}
