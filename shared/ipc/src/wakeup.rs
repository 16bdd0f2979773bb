//! Wake-ups that are not sockets: a POSIX named semaphore (a futex in
//! shared memory) for each input a stage sleeps on (`imu` for heading,
//! `steps` for navigation).
//!
//! iceoryx2 0.10's default event is a Unix datagram: every hop costs the
//! writer a `sendto` and the reader an `epoll_wait`, an `fcntl` and a
//! `recvfrom`, and a wake-up through a datagram is slower than through a
//! futex (`docs/benchmark.md`). Its semaphore event waits with a timeout
//! by polling (`sched_yield`, then naps of 100 µs and 10 ms), useless for
//! a stage that must also beat its heartbeat. A named semaphore with the
//! realtime clock waits in the kernel (`sem_timedwait`: one futex call)
//! and a post is one more when somebody sleeps, none otherwise.
//!
//! The domain says which (`[ipc] wakeup`, the same for every process of a
//! system): with `futex` the reader opens (or creates) the semaphore and
//! sleeps on it, and the writers post it; with `event` there is none and
//! the reader sleeps on its WaitSet. Writers always notify the iceoryx2
//! event as well, for tools; a listener nobody drains costs the notifier
//! no system call after its first wake-up, so a reader sleeping on the
//! semaphore makes the event free.
//!
//! The realtime clock: `sem_timedwait` measures its timeout against the
//! wall clock, so a wall-clock step back while a stage waits with no input
//! lengthens that one wait by the step (its heartbeat is that much late).
//! While input flows, posts wake it whatever the clock does.

use crate::IpcError;
use iceoryx2::prelude::{FileName, SemanticString};
use iceoryx2_bb_posix::clock::ClockType;
use iceoryx2_bb_posix::creation_mode::CreationMode;
use iceoryx2_bb_posix::semaphore::{
    NamedSemaphore, NamedSemaphoreBuilder, NamedSemaphoreCreationError, SemaphoreInterface,
};
use iceoryx2_bb_posix::signal::SignalHandler;
use std::time::Duration;

/// How a stage sleeps on its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WakeupMode {
    /// On a named semaphore (a futex) that the input's writer posts.
    #[default]
    Futex,
    /// On its WaitSet, woken by the input's iceoryx2 event.
    Event,
}

impl WakeupMode {
    /// The configuration's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Futex => "futex",
            Self::Event => "event",
        }
    }
}

/// The semaphore's name: the domain, the service prefix and the topic,
/// as one file name (`/dev/shm/sem.<name>`).
pub fn semaphore_name(domain: &str, service: &str) -> String {
    let clean: String = format!("pns.{domain}.{service}.wake")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    clean
}

/// What a wait on the semaphore ended with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woken {
    /// A writer posted.
    Posted,
    /// The timeout passed.
    TimedOut,
    /// SIGINT or SIGTERM.
    Terminated,
}

/// One named semaphore: the reader sleeps on it, the writers post it.
#[derive(Debug)]
pub struct Wakeup {
    semaphore: NamedSemaphore,
}

impl Wakeup {
    fn builder(name: &str) -> Result<NamedSemaphoreBuilder, IpcError> {
        let file = FileName::new(name.as_bytes()).map_err(|e| IpcError::Config {
            origin: "wake-up semaphore".to_owned(),
            reason: format!("{name:?} is not a valid semaphore name ({e:?})"),
        })?;
        Ok(NamedSemaphoreBuilder::new(&file).clock_type(ClockType::Realtime))
    }

    fn failed(name: &str, e: impl std::fmt::Debug) -> IpcError {
        IpcError::Service {
            service: name.to_owned(),
            op: "open wake-up semaphore",
            reason: format!("{e:?}"),
        }
    }

    /// The reader's side: opens the semaphore, creating it when it does
    /// not exist (then it is removed when this one is dropped).
    pub fn reader(name: &str) -> Result<Self, IpcError> {
        // Not `CreationMode::OpenOrCreate`: in iceoryx2-bb-posix 0.10 it
        // returns an invalid handle when the semaphore does not exist.
        for _ in 0..3 {
            if let Some(existing) = Self::writer(name) {
                return Ok(existing);
            }
            match Self::builder(name)?
                .creation_mode(CreationMode::CreateExclusive)
                .create()
            {
                Ok(semaphore) => return Ok(Self { semaphore }),
                // Another reader made it meanwhile: open that one.
                Err(NamedSemaphoreCreationError::AlreadyExists) => continue,
                Err(e) => return Err(Self::failed(name, e)),
            }
        }
        Err(Self::failed(
            name,
            "created and removed under us, three times",
        ))
    }

    /// A fresh semaphore, removed when this one is dropped: what the
    /// supervisor holds for the run, so that a stage that dies does not
    /// leave its semaphore behind.
    pub fn owned(name: &str) -> Result<Self, IpcError> {
        let semaphore = Self::builder(name)?
            .creation_mode(CreationMode::PurgeAndCreate)
            .create()
            .map_err(|e| Self::failed(name, e))?;
        Ok(Self { semaphore })
    }

    /// The writer's side: the semaphore if its reader made one.
    pub fn writer(name: &str) -> Option<Self> {
        let semaphore = Self::builder(name).ok()?.open_existing().ok()?;
        Some(Self { semaphore })
    }

    /// Wakes the reader (a system call only when it sleeps).
    pub fn post(&self) {
        // An overflow (2^31 posts nobody took) still leaves it awake.
        let _ = self.semaphore.post();
    }

    /// Sleeps until a post, a termination request or `timeout`; consumes
    /// every post pending (one wake-up for however many samples).
    pub fn wait(&self, timeout: Duration) -> Woken {
        if SignalHandler::termination_requested() {
            return Woken::Terminated;
        }
        let posted = match self.semaphore.timed_wait(timeout) {
            Ok(posted) => posted,
            // EINTR: a signal. Only SIGINT and SIGTERM mean stop.
            Err(_) => {
                if SignalHandler::termination_requested() {
                    return Woken::Terminated;
                }
                false
            }
        };
        if !posted {
            return Woken::TimedOut;
        }
        while matches!(self.semaphore.try_wait(), Ok(true)) {}
        Woken::Posted
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::time::Instant;

    fn name(test: &str) -> String {
        semaphore_name("pnstest", &format!("{}/{test}", std::process::id()))
    }

    #[test]
    fn names_are_single_file_names() {
        assert_eq!(
            semaphore_name("iox2_", "walk/imu"),
            "pns.iox2_.walk_imu.wake"
        );
    }

    #[test]
    fn a_post_wakes_the_reader_once_for_all_pending_posts() {
        let name = name("post");
        let reader = Wakeup::reader(&name).unwrap();
        let writer = Wakeup::writer(&name).unwrap();
        writer.post();
        writer.post();
        assert_eq!(reader.wait(Duration::from_secs(1)), Woken::Posted);
        let start = Instant::now();
        assert_eq!(reader.wait(Duration::from_millis(20)), Woken::TimedOut);
        assert!(start.elapsed() >= Duration::from_millis(19));
        let poster = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(5));
            writer.post();
        });
        assert_eq!(reader.wait(Duration::from_secs(5)), Woken::Posted);
        poster.join().unwrap();
    }

    #[test]
    fn the_reader_that_made_it_removes_it_and_a_writer_finds_none() {
        let name = name("gone");
        assert!(Wakeup::writer(&name).is_none());
        let reader = Wakeup::reader(&name).unwrap();
        assert!(Wakeup::writer(&name).is_some());
        drop(reader);
        assert!(Wakeup::writer(&name).is_none());
        // A reader opening the supervisor's semaphore does not remove it.
        let owned = Wakeup::owned(&name).unwrap();
        drop(Wakeup::reader(&name).unwrap());
        assert!(Wakeup::writer(&name).is_some());
        drop(owned);
        assert!(Wakeup::writer(&name).is_none());
    }
}
