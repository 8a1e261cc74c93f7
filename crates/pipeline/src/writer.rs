//! The simulate stage's file writer: a thread that writes the particle frames,
//! checkpoints and `run.json` in the order they were handed to it, while the simulation
//! goes on with the next frame's steps.
//!
//! Each write is still atomic (`ooze_io::write_atomic`: temp file, fsync, rename, folder
//! fsync), and the files appear on disk in the same order as when the simulation thread
//! wrote them itself, so a run killed at any moment leaves what it left before: a prefix
//! of the writes. Only the waits move: the fsyncs (about 4 a frame, milliseconds each on a
//! busy disk) no longer stop the steps (docs/tradeoff.md, "Fifth round").
//!
//! After a failed write the thread writes nothing more (a checkpoint or run.json must not
//! name a frame that is not on disk); the error comes back from the next
//! [`Writer::submit`] or from [`Writer::finish`].

use anyhow::{anyhow, Result};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// One unit of writing (a frame's files, a checkpoint, run.json).
pub(crate) type Job = Box<dyn FnOnce() -> Result<()> + Send>;

/// Jobs waiting behind the one being written: the simulation thread blocks when it is
/// this far ahead, which bounds the snapshots held in memory (at 1M particles a frame's
/// snapshot and checkpoint state are ~0.1 GB).
const QUEUE: usize = 2;

/// The writer thread and the channel to it.
pub(crate) struct Writer {
    tx: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<Result<()>>>,
}

impl Writer {
    /// Starts the writer thread.
    pub(crate) fn start() -> Result<Writer> {
        let (tx, rx) = sync_channel::<Job>(QUEUE);
        let thread = std::thread::Builder::new()
            .name("ooze-writer".into())
            .spawn(move || {
                for job in rx {
                    job()?;
                }
                Ok(())
            })
            .map_err(|e| anyhow!("cannot start the file writer thread: {e}"))?;
        Ok(Writer {
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    /// Queues `job` after the ones before it; Err with the first failed write's error if
    /// one has failed (then `job` is dropped unwritten).
    pub(crate) fn submit(&mut self, job: Job) -> Result<()> {
        let sent = match &self.tx {
            Some(tx) => tx.send(job).is_ok(),
            None => false,
        };
        if sent {
            Ok(())
        } else {
            // The thread has stopped: on an error (the only way it stops early).
            self.finish()?;
            Err(anyhow!("the file writer stopped"))
        }
    }

    /// Waits until every queued job is written; Err with the first failed write's error.
    pub(crate) fn finish(&mut self) -> Result<()> {
        self.tx = None;
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow!("the file writer thread panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for Writer {
    /// Writes what is queued (an early return of the simulate stage must not lose the
    /// frames before it).
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[test]
    fn jobs_run_in_order_and_finish_waits_for_them() {
        let log = Arc::new(Mutex::new(Vec::new()));
        let mut w = Writer::start().unwrap();
        for i in 0..20 {
            let log = log.clone();
            w.submit(Box::new(move || {
                std::thread::sleep(std::time::Duration::from_millis(1));
                log.lock().unwrap().push(i);
                Ok(())
            }))
            .unwrap();
        }
        w.finish().unwrap();
        assert_eq!(*log.lock().unwrap(), (0..20).collect::<Vec<_>>());
    }

    #[test]
    fn nothing_runs_after_a_failed_job_and_its_error_comes_back() {
        let log = Arc::new(Mutex::new(Vec::new()));
        let mut w = Writer::start().unwrap();
        let mut first_err = None;
        for i in 0..10 {
            let log = log.clone();
            let r = w.submit(Box::new(move || {
                log.lock().unwrap().push(i);
                anyhow::ensure!(i != 3, "cannot write frame {i}");
                Ok(())
            }));
            if let Err(e) = r {
                first_err = Some(e);
                break;
            }
        }
        let err = match first_err {
            Some(e) => e,
            None => w.finish().unwrap_err(),
        };
        assert_eq!(err.to_string(), "cannot write frame 3");
        assert_eq!(*log.lock().unwrap(), vec![0, 1, 2, 3]);
    }
}
