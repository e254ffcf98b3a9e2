//! The job queue in two lanes, so that small jobs are not stuck behind large ones.
//!
//! - A job's cost is known when it is submitted: its estimated peak bytes (the admission
//!   estimate of [`crate::service::admission::estimate`], from its body's size and format or
//!   a field's header) times its smoothing steps (1 for the other jobs), [`job_cost`]. A job
//!   whose cost is at most [`SMALL_JOB_COST`] goes to the small lane, any other (and a job
//!   recovered from the store, whose input is not read before it runs) to the large lane.
//! - Every worker takes the small lane's oldest job first, and the large lane's only when the
//!   small lane is empty; with two workers or more, one of them is reserved for the small
//!   lane ([`reserves_small_worker`]): a small job never waits for a large job to finish.
//! - Each lane is first in, first out. The two lanes share one capacity
//!   (`--queue-capacity`): a full queue is refused at once, never waited on.

use std::collections::VecDeque;
use std::sync::Mutex;

use tokio::sync::Notify;

use super::Queued;
use crate::pipeline::{Input, Task};
use crate::service::admission::estimate::{field_peak_bytes, peak_bytes};

/// The largest cost (estimated peak bytes x steps) of a job of the small lane: 64 MiB, about a
/// curvature job on a 5 MB OBJ (some 50,000 vertices), or 10 smoothing steps on a 0.4 MB one.
pub const SMALL_JOB_COST: u64 = 64 * 1024 * 1024;

/// Which lane a job waits in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    Small,
    Large,
}

impl Lane {
    /// The lane's name in `beltrami_lane_queue_depth{lane}`.
    pub fn name(self) -> &'static str {
        match self {
            Lane::Small => "small",
            Lane::Large => "large",
        }
    }

    /// The lane of a job of cost `cost` ([`job_cost`]).
    pub fn of_cost(cost: u64) -> Self {
        if cost <= SMALL_JOB_COST {
            Lane::Small
        } else {
            Lane::Large
        }
    }
}

/// A job's cost: its estimated peak bytes times its smoothing steps (module docs).
pub fn job_cost(task: &Task, input: &Input) -> u64 {
    let (peak, steps) = peak_and_steps(task, input);
    peak.saturating_mul(steps.max(1))
}

/// What a promised job reserves of the result budget until it finishes: its estimated peak
/// bytes, of which its result is a part (for a mesh, a few hundred bytes per vertex).
pub fn result_reservation(task: &Task, input: &Input) -> usize {
    usize::try_from(peak_and_steps(task, input).0).unwrap_or(usize::MAX)
}

/// A job's estimated peak bytes and its steps (1 unless it smooths).
fn peak_and_steps(task: &Task, input: &Input) -> (u64, u64) {
    let body = input.body.len() as u64;
    let (peak, steps) = match task {
        Task::FieldCurvature(p) => (field_peak_bytes(p.input.format, &input.body, u64::MAX), 1),
        Task::FieldSmooth(p) => (
            field_peak_bytes(p.input.format, &input.body, u64::MAX),
            p.flow.steps as u64,
        ),
        Task::Smooth(p) => (
            Some(peak_bytes(task, Some(input.format), body)),
            u64::from(p.smooth.steps),
        ),
        Task::Curvature(_) | Task::Operators(_) => {
            (Some(peak_bytes(task, Some(input.format), body)), 1)
        }
    };
    // A field whose header cannot be read is refused by its reader at once: cheap.
    (peak.unwrap_or(body), steps)
}

/// Whether `workers` workers keep one for the small lane (at least two of them).
pub fn reserves_small_worker(workers: usize) -> bool {
    workers >= 2
}

/// The two lanes behind one mutex (held for queue operations only).
#[derive(Default)]
struct Queues {
    small: VecDeque<Queued>,
    large: VecDeque<Queued>,
}

impl Queues {
    fn len(&self) -> usize {
        self.small.len() + self.large.len()
    }

    fn lane(&mut self, lane: Lane) -> &mut VecDeque<Queued> {
        match lane {
            Lane::Small => &mut self.small,
            Lane::Large => &mut self.large,
        }
    }
}

/// The queue: two lanes, one capacity, workers woken when a job arrives.
pub(super) struct Lanes {
    queues: Mutex<Queues>,
    capacity: usize,
    /// Wakes the waiting workers when a job is queued (all of them: a worker reserved for the
    /// small lane does not take a large job).
    arrived: Notify,
    /// Wakes a recovered job waiting for room ([`Lanes::push_waiting`]) when a job is taken.
    room: Notify,
}

impl Lanes {
    pub(super) fn new(capacity: usize) -> Self {
        Self {
            queues: Mutex::default(),
            capacity: capacity.max(1),
            arrived: Notify::new(),
            room: Notify::new(),
        }
    }

    fn queues(&self) -> std::sync::MutexGuard<'_, Queues> {
        self.queues.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues `job` in `lane`; gives it back when the queue is full.
    pub(super) fn try_push(&self, job: Queued, lane: Lane) -> Result<(), Box<Queued>> {
        let mut queues = self.queues();
        if queues.len() >= self.capacity {
            return Err(Box::new(job));
        }
        queues.lane(lane).push_back(job);
        let depth = queues.lane(lane).len();
        drop(queues);
        count_depth(lane, depth);
        self.arrived.notify_waiters();
        Ok(())
    }

    /// Queues `job` in `lane`, waiting for room (jobs recovered at start may outnumber the
    /// capacity).
    pub(super) async fn push_waiting(&self, mut job: Queued, lane: Lane) {
        loop {
            let room = self.room.notified();
            tokio::pin!(room);
            room.as_mut().enable();
            match self.try_push(job, lane) {
                Ok(()) => return,
                Err(back) => job = *back,
            }
            room.await;
        }
    }

    /// The next job for a worker: the small lane's oldest, else (unless `small_only`) the
    /// large lane's; waits for one.
    pub(super) async fn next(&self, small_only: bool) -> Queued {
        loop {
            let arrived = self.arrived.notified();
            tokio::pin!(arrived);
            arrived.as_mut().enable();
            if let Some(job) = self.take(small_only) {
                return job;
            }
            arrived.await;
        }
    }

    /// The next job for a worker, as [`Lanes::next`] chooses it, if one is queued now.
    pub(super) fn take(&self, small_only: bool) -> Option<Queued> {
        let mut queues = self.queues();
        let lane = if !queues.small.is_empty() {
            Lane::Small
        } else if !small_only && !queues.large.is_empty() {
            Lane::Large
        } else {
            return None;
        };
        let job = queues.lane(lane).pop_front();
        let depth = queues.lane(lane).len();
        drop(queues);
        count_depth(lane, depth);
        self.room.notify_waiters();
        job
    }
}

/// Sets `beltrami_lane_queue_depth{lane}`.
fn count_depth(lane: Lane, depth: usize) {
    metrics::gauge!("beltrami_lane_queue_depth", "lane" => lane.name()).set(depth as f64);
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::formats::MeshFormat;
    use crate::pipeline::{Control, Hold, SmoothJobParams};

    fn queued(id: &str) -> Queued {
        Queued {
            id: id.to_string(),
            input: None,
            params: Task::Curvature(Default::default()),
            control: Arc::new(Control::default()),
        }
    }

    #[tokio::test]
    async fn small_jobs_go_first_and_the_reserved_worker_takes_only_them() {
        let lanes = Lanes::new(3);
        lanes.try_push(queued("large"), Lane::Large).unwrap();
        assert!(
            lanes.take(true).is_none(),
            "the reserved worker leaves a large job"
        );
        lanes.try_push(queued("small-1"), Lane::Small).unwrap();
        lanes.try_push(queued("small-2"), Lane::Small).unwrap();
        let over = lanes.try_push(queued("over"), Lane::Small);
        assert!(over.is_err(), "the lanes share one capacity");
        assert_eq!(lanes.next(false).await.id, "small-1");
        assert_eq!(lanes.next(true).await.id, "small-2");
        assert_eq!(lanes.next(false).await.id, "large");
        assert!(lanes.take(false).is_none());
    }

    #[test]
    fn a_job_costs_its_estimated_peak_times_its_steps() {
        let input = Input {
            body: vec![b' '; 1000].into(),
            format: MeshFormat::Obj,
            resources: Arc::default(),
            hold: Hold::default(),
        };
        let curvature = Task::Curvature(Default::default());
        let peak = peak_bytes(&curvature, Some(MeshFormat::Obj), 1000);
        assert_eq!(job_cost(&curvature, &input), peak);
        let mut smooth = SmoothJobParams::default();
        smooth.smooth.steps = 10;
        let smooth = Task::Smooth(smooth);
        let peak = peak_bytes(&smooth, Some(MeshFormat::Obj), 1000);
        assert_eq!(job_cost(&smooth, &input), 10 * peak);
        assert_eq!(Lane::of_cost(SMALL_JOB_COST), Lane::Small);
        assert_eq!(Lane::of_cost(SMALL_JOB_COST + 1), Lane::Large);
        assert!(!reserves_small_worker(1));
        assert!(reserves_small_worker(2));
    }
}
