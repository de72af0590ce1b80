//! The vision stage on its own thread. A pair's evidence may act only once the frame's processing
//! latency has passed (the robot file's `perception.latency_s`, one camera frame by default), so
//! the stack hands each pair to this thread when it arrives and takes the result back when it is
//! due: meanwhile the loop goes on (the physics, the localiser, the navigator, the render of the
//! next pair) on the other core. The thread sees only what the stack hands it, in order, and
//! the stack takes the results in the same order at ticks fixed by the frames' steps and the
//! latency, never by how fast the thread was: a run is the same, bit for bit, whether the
//! thread finished early or the stack waited for it.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use super::vision::{Evidence, FrameMotion, Vision, VisionFrame};
use crate::math::Pose2;
use crate::observation::StereoImages;

/// One pair to process, with what the stack knew when it arrived.
struct Job {
    images: StereoImages,
    pose: Pose2,
    localised: bool,
    motion: FrameMotion,
}

/// What one pair gave: None for a pair the vision could not take (a malformed one).
pub(super) type Output = Option<(VisionFrame, Option<Evidence>)>;

/// The vision thread and its two queues.
pub(super) struct VisionWorker {
    jobs: Option<Sender<Job>>,
    results: Receiver<Output>,
    thread: Option<JoinHandle<()>>,
}

impl VisionWorker {
    /// Start the thread that owns `vision`.
    pub(super) fn start(mut vision: Vision) -> VisionWorker {
        let (jobs, inbox) = channel::<Job>();
        let (outbox, results) = channel::<Output>();
        let thread = std::thread::Builder::new()
            .name("agv-vision".into())
            .spawn(move || {
                for j in inbox {
                    let out = vision.process(&j.images, &j.pose, j.localised, j.motion);
                    if outbox.send(out).is_err() {
                        break;
                    }
                }
            })
            .unwrap_or_else(|e| panic!("cannot start the vision thread: {e}"));
        VisionWorker {
            jobs: Some(jobs),
            results,
            thread: Some(thread),
        }
    }

    /// Hand the thread a pair; it is processed after those handed before it.
    pub(super) fn submit(
        &mut self,
        images: StereoImages,
        pose: Pose2,
        localised: bool,
        motion: FrameMotion,
    ) {
        let job = Job {
            images,
            pose,
            localised,
            motion,
        };
        let sent = self.jobs.as_ref().map(|tx| tx.send(job));
        if !matches!(sent, Some(Ok(()))) {
            self.rethrow();
        }
    }

    /// The result of the oldest pair handed over and not yet taken back, waiting for it.
    pub(super) fn take(&mut self) -> Output {
        match self.results.recv() {
            Ok(out) => out,
            Err(_) => self.rethrow(),
        }
    }

    /// The thread has stopped (it panicked): carry its panic on into the stack's own thread, as
    /// if the vision had run there.
    fn rethrow(&mut self) -> ! {
        self.jobs = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            _ => panic!("the vision thread stopped"),
        }
    }
}

impl Drop for VisionWorker {
    fn drop(&mut self) {
        // Closing the queue ends the thread once it has done the pairs still in it.
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
