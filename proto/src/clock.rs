//! The calling thread's on-CPU time, for the benchmarks that report per-core figures on a
//! shared machine (other jobs on the core inflate wall time, not this).

/// On-CPU nanoseconds of the calling thread: Linux `CLOCK_THREAD_CPUTIME_ID`, which brings the
/// scheduler's count up to date when read (`/proc/thread-self/schedstat` of a running thread
/// lags by up to a scheduler tick). `None` elsewhere, or if the call fails.
#[cfg(target_os = "linux")]
#[allow(
    unsafe_code,
    reason = "clock_gettime(2) of the thread CPU clock has no std API"
)]
pub fn thread_cpu_ns() -> Option<u64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant Linux knows.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
}

/// On-CPU nanoseconds of the calling thread: not available on this system.
#[cfg(not(target_os = "linux"))]
pub fn thread_cpu_ns() -> Option<u64> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_os = "linux")]
    #[test]
    fn counts_this_threads_work() {
        let a = thread_cpu_ns().expect("Linux has the thread CPU clock");
        let mut x = 0u64;
        for i in 0..2_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        let b = thread_cpu_ns().expect("Linux has the thread CPU clock");
        assert!(b > a, "{a} -> {b} after a busy loop ({x})");
    }
}
