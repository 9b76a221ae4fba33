//! Detour's platform layer: the only crate that calls libc (and so the only one that may use
//! `unsafe`; every block carries a `// SAFETY:` comment, which clippy enforces). Each call is
//! wrapped once into a safe function returning `io::Result`.
//!
//! # Layout
//! - this module: CLOCK_MONOTONIC, absolute sleeps, scheduling policy, CPU affinity, timer
//!   slack, memory locking, stack prefaulting;
//! - [`process`]: process set-up shared by the binaries (logging, SIGINT/SIGTERM).
//! - [`child`]: a child process that is always stopped and reaped ([`child::Reaped`]).
//! - [`heap`]: a counting allocator for tests that prove a path allocation-free.

use std::io;

pub mod child;
pub mod heap;
pub mod process;

/// Nanoseconds on CLOCK_MONOTONIC: the clock of every timestamp in the IPC contract.
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns` (TIMER_ABSTIME), so that a
/// periodic loop keeps its phase however long each cycle took. Returns at once for a past
/// deadline; retries after signals.
pub fn sleep_until_ns(deadline_ns: u64) -> io::Result<()> {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut())
        };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            errno => return Err(io::Error::from_raw_os_error(errno)),
        }
    }
}

/// Sleeps until `fd` is readable or the absolute CLOCK_MONOTONIC time `deadline_ns`, whichever
/// comes first (`ppoll`, whose timeout the kernel keeps to the nanosecond on an hrtimer, within
/// the thread's timer slack); returns whether `fd` is readable. Retries after signals.
pub fn wait_readable_until_ns(fd: std::os::fd::BorrowedFd<'_>, deadline_ns: u64) -> io::Result<bool> {
    use std::os::fd::AsRawFd;
    let mut poll = libc::pollfd { fd: fd.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    loop {
        let left = deadline_ns.saturating_sub(monotonic_now_ns());
        if left == 0 {
            return Ok(false);
        }
        let ts = libc::timespec {
            tv_sec: (left / 1_000_000_000) as libc::time_t,
            tv_nsec: (left % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: `poll` is one valid pollfd whose descriptor `fd` keeps open for the call;
        // `ts` is a valid timespec; a null signal mask leaves the thread's mask as it is.
        let rc = unsafe { libc::ppoll(&mut poll, 1, &ts, std::ptr::null()) };
        match rc {
            1.. => return Ok(true),
            0 => continue, // the timeout: ends at the check above once the clock has passed it
            _ => match io::Error::last_os_error() {
                e if e.kind() == io::ErrorKind::Interrupted => continue,
                e => return Err(e),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waiting_for_a_descriptor_ends_when_it_is_readable_or_at_the_deadline() {
        use std::io::Write;
        use std::os::fd::AsFd;
        let (reader, mut writer) = std::io::pipe().unwrap();
        let now = monotonic_now_ns();
        assert!(!wait_readable_until_ns(reader.as_fd(), now + 1_000_000).unwrap());
        assert!(monotonic_now_ns() >= now + 1_000_000, "not before the deadline");
        writer.write_all(b"x").unwrap();
        assert!(wait_readable_until_ns(reader.as_fd(), monotonic_now_ns() + 60_000_000_000).unwrap());
    }

    #[test]
    fn sleeping_until_a_past_deadline_returns_at_once_and_the_clock_advances() {
        let before = monotonic_now_ns();
        sleep_until_ns(before.saturating_sub(1_000_000)).unwrap();
        sleep_until_ns(monotonic_now_ns() + 1_000_000).unwrap();
        assert!(monotonic_now_ns() >= before + 1_000_000);
    }

    #[test]
    fn cpu_lists_name_ids_and_ranges() {
        assert_eq!(parse_cpu_list("0-2,5\n"), vec![0, 1, 2, 5]);
        assert_eq!(parse_cpu_list("3"), vec![3]);
        assert!(parse_cpu_list("\n").is_empty());
    }

    #[test]
    fn the_cpus_this_thread_runs_on_are_usable() {
        let usable = usable_cpus().unwrap();
        assert!(!usable.is_empty());
        set_cpu_affinity(&usable[..1]).unwrap();
    }
}

/// The calling thread's scheduling policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SchedulingPolicy {
    /// SCHED_OTHER.
    Normal,
    /// SCHED_FIFO at a priority of 1–99.
    Fifo(u8),
}

/// Sets the scheduling policy of the calling thread (and so of the loop, which runs on it).
pub fn set_scheduling(policy: SchedulingPolicy) -> io::Result<()> {
    let (kind, priority) = match policy {
        SchedulingPolicy::Normal => (libc::SCHED_OTHER, 0),
        SchedulingPolicy::Fifo(p) => (libc::SCHED_FIFO, i32::from(p)),
    };
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: `param` is a valid sched_param; pid 0 means the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, kind, &param) };
    if rc == 0 { Ok(()) } else { Err(io::Error::last_os_error()) }
}

/// Pins the calling thread to the given CPUs.
pub fn set_cpu_affinity(cpus: &[usize]) -> io::Result<()> {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &cpu in cpus {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, format!("CPU {cpu} is out of range")));
        }
        // SAFETY: `cpu` is below CPU_SETSIZE, checked above.
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    // SAFETY: `set` is a valid cpu_set_t of the size passed; pid 0 means the calling thread.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 { Ok(()) } else { Err(io::Error::last_os_error()) }
}

/// The CPU ids this process may pin a thread to: its inherited affinity mask
/// (`sched_getaffinity`, which systemd's `CPUAffinity=` and cgroups narrow) and the CPUs the
/// kernel isolated from the scheduler (`isolcpus=`, `/sys/devices/system/cpu/isolated`): an
/// isolated CPU is outside every default mask, yet exactly the one a real-time loop is pinned
/// to. Ids, not a count: CPUs 0, 1 and 3 may be usable while 2 is not.
pub fn usable_cpus() -> io::Result<Vec<usize>> {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a valid, writable cpu_set_t of the size passed; pid 0 is this thread.
    let rc = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: every index is below CPU_SETSIZE and `set` was filled by the kernel.
    let mut cpus: Vec<usize> =
        (0..libc::CPU_SETSIZE as usize).filter(|&cpu| unsafe { libc::CPU_ISSET(cpu, &set) }).collect();
    let read = |path: &str| std::fs::read_to_string(path).map(|s| parse_cpu_list(&s)).unwrap_or_default();
    let online = read("/sys/devices/system/cpu/online");
    cpus.extend(read("/sys/devices/system/cpu/isolated").into_iter().filter(|c| online.contains(c)));
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

/// A kernel CPU list such as `0-2,5` (sysfs, `isolcpus=`): the ids it names; junk is skipped.
pub fn parse_cpu_list(text: &str) -> Vec<usize> {
    let range = |part: &str| -> Option<std::ops::RangeInclusive<usize>> {
        let (lo, hi) = part.split_once('-').unwrap_or((part, part));
        Some(lo.trim().parse().ok()?..=hi.trim().parse().ok()?)
    };
    text.trim().split(',').filter_map(range).flatten().collect()
}

/// The soft stack-size limit of the process (`ulimit -s`, RLIMIT_STACK), bytes; `None` when
/// unlimited. It bounds the main thread's stack, which the daemon's loop runs on.
pub fn stack_limit_bytes() -> io::Result<Option<u64>> {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: `limit` is a valid, writable rlimit.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_STACK, &mut limit) };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok((limit.rlim_cur != libc::RLIM_INFINITY).then_some(limit.rlim_cur))
}

/// Sets the calling thread's timer slack: how late the kernel may fire its timers to batch
/// wake-ups (50 µs by default for SCHED_OTHER threads; SCHED_FIFO threads have none).
pub fn set_timer_slack_ns(ns: u64) -> io::Result<()> {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument; the others are ignored.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc == 0 { Ok(()) } else { Err(io::Error::last_os_error()) }
}

/// Locks all current and future pages of the process into RAM (no page faults in the loop).
pub fn lock_all_memory() -> io::Result<()> {
    // SAFETY: mlockall takes only flags.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 { Ok(()) } else { Err(io::Error::last_os_error()) }
}

/// Touches `bytes` of the calling thread's stack so those pages are mapped before the loop
/// starts (with `lock_all_memory`, they then stay resident).
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 64 * 1024;
    /// One stack frame of CHUNK bytes per level, so the frames reach `levels · CHUNK` deep.
    #[inline(never)]
    fn touch(levels: usize) {
        let mut chunk = [0u8; CHUNK];
        for i in (0..CHUNK).step_by(4096) {
            // SAFETY: `i` is within `chunk`; volatile so the write is not elided.
            unsafe { std::ptr::write_volatile(chunk.as_mut_ptr().add(i), 1) };
        }
        if levels > 1 {
            touch(levels - 1);
        }
        std::hint::black_box(&chunk);
    }
    if bytes > 0 {
        touch(bytes.div_ceil(CHUNK));
    }
}
