//! The time after which a long computation gives up: a request's timeout, carried into
//! the core so that work nobody waits for any more stops instead of running on.

use std::time::Instant;

use super::error::{GeometryError, Result};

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

    /// [`GeometryError::DeadlinePassed`] once the deadline has passed.
    pub fn check(&self) -> Result<()> {
        match self.0 {
            Some(when) if Instant::now() >= when => Err(GeometryError::DeadlinePassed),
            _ => Ok(()),
        }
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
