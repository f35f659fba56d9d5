//! Admission of the planning requests: how many may work at once (`--concurrency-limit`)
//! and how much memory their work may hold at once (`--work-budget-bytes`), each taken now
//! or never (503 with Retry-After, never a queue).
//!
//! The permits travel with the work, not with the answer: a request whose timeout has
//! answered 503 still holds them until its computation on the blocking pool has really
//! stopped. (tower's concurrency limit releases its permit when the response future is
//! dropped, which the timeout does while the work goes on; hence this module.)

use std::sync::Arc;

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::errors::ApiError;

/// The memory budget counts in KiB, so that a u32 of permits covers 4 TiB.
const UNIT: usize = 1024;

/// The two pools requests are admitted from.
#[derive(Debug)]
pub struct Admission {
    work: Arc<Semaphore>,
    memory: Arc<Semaphore>,
    /// The permits each pool was made with.
    concurrency: usize,
    units: usize,
    budget_bytes: usize,
}

/// What an admitted request holds until its work ends: one of the concurrency limit's
/// permits, and its share of the memory budget once it is known ([`Ticket::reserve`]).
#[derive(Debug)]
pub struct Ticket {
    _work: OwnedSemaphorePermit,
    memory: Option<OwnedSemaphorePermit>,
    pool: Arc<Semaphore>,
    budget_bytes: usize,
}

impl Admission {
    pub fn new(concurrency: usize, budget_bytes: usize) -> Self {
        let units = budget_bytes.div_ceil(UNIT).min(Semaphore::MAX_PERMITS);
        let concurrency = concurrency.min(Semaphore::MAX_PERMITS);
        Self {
            work: Arc::new(Semaphore::new(concurrency)),
            memory: Arc::new(Semaphore::new(units)),
            concurrency,
            units,
            budget_bytes,
        }
    }

    /// A concurrency permit, now or a 503.
    pub fn admit(&self) -> Result<Ticket, ApiError> {
        let work = self
            .work
            .clone()
            .try_acquire_owned()
            .map_err(|_| ApiError::overloaded(1))?;
        Ok(Ticket {
            _work: work,
            memory: None,
            pool: self.memory.clone(),
            budget_bytes: self.budget_bytes,
        })
    }

    /// Requests working now, timed-out ones still working included (for the metrics).
    pub fn in_flight(&self) -> usize {
        self.concurrency
            .saturating_sub(self.work.available_permits())
    }

    /// Bytes of the work budget held now (for the metrics).
    pub fn budget_held_bytes(&self) -> usize {
        self.units.saturating_sub(self.memory.available_permits()) * UNIT
    }
}

impl Ticket {
    /// `bytes` of the memory budget for this request's work, now: 503 with Retry-After
    /// while other requests hold it, 422 when the request alone needs more than the whole
    /// budget (`field` is what to ask less of).
    pub fn reserve(&mut self, bytes: usize, field: &str) -> Result<(), ApiError> {
        if bytes > self.budget_bytes {
            return Err(ApiError::field(
                field,
                format!(
                    "this request's work would hold about {} MiB, more than this server's \
                     work budget of {} MiB (--work-budget-bytes): ask for fewer samples or \
                     points, or without this field",
                    bytes.div_ceil(1 << 20),
                    self.budget_bytes >> 20
                ),
            ));
        }
        let units = u32::try_from(bytes.div_ceil(UNIT)).unwrap_or(u32::MAX);
        let permit = self
            .pool
            .clone()
            .try_acquire_many_owned(units)
            .map_err(|_| busy())?;
        self.memory = Some(permit);
        Ok(())
    }
}

fn busy() -> ApiError {
    ApiError {
        detail: "the memory budget of the requests in flight is spent: retry after the \
                 time in `Retry-After`"
            .into(),
        ..ApiError::overloaded(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permits_are_held_by_tickets_and_refused_beyond_them() {
        let admission = Admission::new(2, 10 << 20);
        let mut a = admission.admit().unwrap();
        let b = admission.admit().unwrap();
        assert_eq!(admission.admit().unwrap_err().status, 503);
        assert_eq!(admission.in_flight(), 2);
        drop(b);
        let mut c = admission.admit().unwrap();
        a.reserve(6 << 20, "samples").unwrap();
        assert_eq!(admission.budget_held_bytes(), 6 << 20);
        let e = c.reserve(6 << 20, "samples").unwrap_err();
        assert_eq!((e.status.as_u16(), e.retry_after_s), (503, Some(1)));
        let e = c.reserve(11 << 20, "samples").unwrap_err();
        assert_eq!(e.status, 422);
        drop(a);
        c.reserve(6 << 20, "samples").unwrap();
    }
}
