//! A ring of timestamped entries that one writer appends to and any number of readers read
//! without locks, without waiting for the writer and without allocating.
//!
//! The ring is kept twice (a double-buffered seqlock): an append writes the slot that readers are
//! not directed to (the entry before it, which that slot missed, and the new one), then points
//! readers at it. A reader copies what it needs from the slot it was pointed at and checks the
//! slot's sequence number afterwards; it retries only if the writer came back to that very slot
//! meanwhile (two appends during one read). A writer that is descheduled mid-append therefore
//! never holds readers up: they keep reading the other, complete slot. Every shared word is an
//! atomic (f32/f64 bits), so a torn read is detected, never undefined behaviour.

use std::sync::atomic::{fence, AtomicU32, AtomicU64, Ordering};

struct Slot {
    seq: AtomicU64,
    /// Entries appended before this slot was last completed.
    count: AtomicU64,
    times: Box<[AtomicU64]>,
    data: Box<[AtomicU32]>,
}

/// The shared ring (readers hold `&Ring`; the single writer holds a [`RingWriter`]).
pub(crate) struct Ring {
    cap: usize,
    width: usize,
    slots: [Slot; 2],
    /// Entries appended so far; readers read slot `published % 2`.
    published: AtomicU64,
}

/// What a reader sees: the newest `len()` entries, oldest first.
pub(crate) struct View<'a> {
    ring: &'a Ring,
    slot: &'a Slot,
    count: u64,
}

impl View<'_> {
    /// Entries visible (at most the capacity).
    pub(crate) fn len(&self) -> usize {
        (self.count as usize).min(self.ring.cap)
    }

    fn pos(&self, i: usize) -> usize {
        ((self.count as usize - self.len() + i) % self.ring.cap).min(self.ring.cap - 1)
    }

    /// Time of entry `i` (0 = oldest visible).
    pub(crate) fn time(&self, i: usize) -> f64 {
        f64::from_bits(self.slot.times[self.pos(i)].load(Ordering::Relaxed))
    }

    /// Copies entry `i` into `out` (up to the entry width).
    pub(crate) fn read(&self, i: usize, out: &mut [f32]) {
        let base = self.pos(i) * self.ring.width;
        for (k, o) in out.iter_mut().take(self.ring.width).enumerate() {
            *o = f32::from_bits(self.slot.data[base + k].load(Ordering::Relaxed));
        }
    }

    /// The number of visible entries with time ≤ `t` (entries are appended in time order).
    pub(crate) fn partition(&self, t: f64) -> usize {
        let (mut lo, mut hi) = (0, self.len());
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.time(mid) <= t {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    }
}

/// Reads attempted before [`Ring::read`] gives up (only reachable if the writer appends twice
/// during every one of them).
const MAX_TRIES: usize = 64;

impl Ring {
    pub(crate) fn new(cap: usize, width: usize) -> Self {
        let cap = cap.max(1);
        let slot = || Slot {
            seq: AtomicU64::new(0),
            count: AtomicU64::new(0),
            times: (0..cap).map(|_| AtomicU64::new(0)).collect(),
            data: (0..cap * width).map(|_| AtomicU32::new(0)).collect(),
        };
        Self { cap, width, slots: [slot(), slot()], published: AtomicU64::new(0) }
    }

    /// Runs `f` on a consistent view; `f` may run more than once (it must only copy into its
    /// own buffers). `None` if no consistent view was had in [`MAX_TRIES`] attempts.
    pub(crate) fn read<R>(&self, mut f: impl FnMut(&View<'_>) -> R) -> Option<R> {
        for _ in 0..MAX_TRIES {
            let c = self.published.load(Ordering::Acquire);
            let slot = &self.slots[(c % 2) as usize];
            let s1 = slot.seq.load(Ordering::Acquire);
            if s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let count = slot.count.load(Ordering::Relaxed);
            let r = f(&View { ring: self, slot, count });
            fence(Ordering::Acquire);
            if slot.seq.load(Ordering::Relaxed) == s1 {
                return Some(r);
            }
        }
        None
    }
}

/// The single writer of a [`Ring`] (keeps the last entry, which the other slot still lacks).
pub(crate) struct RingWriter {
    last: Vec<f32>,
    last_time: f64,
}

impl RingWriter {
    pub(crate) fn new(ring: &Ring) -> Self {
        Self { last: vec![0.0; ring.width], last_time: 0.0 }
    }

    /// Appends one entry (`values.len()` must be the ring's width). Allocation-free.
    pub(crate) fn push(&mut self, ring: &Ring, time: f64, values: &[f32]) {
        debug_assert_eq!(values.len(), ring.width);
        let n = ring.published.load(Ordering::Relaxed);
        let slot = &ring.slots[((n + 1) % 2) as usize];
        let s = slot.seq.load(Ordering::Relaxed);
        slot.seq.store(s + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        let write = |idx: u64, t: f64, v: &[f32]| {
            let pos = (idx % ring.cap as u64) as usize;
            slot.times[pos].store(t.to_bits(), Ordering::Relaxed);
            for (k, x) in v.iter().take(ring.width).enumerate() {
                slot.data[pos * ring.width + k].store(x.to_bits(), Ordering::Relaxed);
            }
        };
        if n >= 1 {
            write(n - 1, self.last_time, &self.last);
        }
        write(n, time, values);
        slot.count.store(n + 1, Ordering::Relaxed);
        slot.seq.store(s + 2, Ordering::Release);
        ring.published.store(n + 1, Ordering::Release);
        self.last.copy_from_slice(&values[..ring.width]);
        self.last_time = time;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn readers_see_whole_entries_in_order() {
        let ring = Arc::new(Ring::new(8, 3));
        let mut w = RingWriter::new(&ring);
        assert_eq!(ring.read(|v| v.len()), Some(0));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let readers: Vec<_> = (0..2)
            .map(|_| {
                let (ring, stop) = (ring.clone(), stop.clone());
                std::thread::spawn(move || {
                    let mut reads = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        let ok = ring
                            .read(|v| {
                                let mut buf = [0.0f32; 3];
                                let mut ok = true;
                                for i in 0..v.len() {
                                    v.read(i, &mut buf);
                                    let t = v.time(i);
                                    ok &= buf == [t as f32, t as f32 * 2.0, t as f32 * 3.0];
                                    if i > 0 {
                                        ok &= v.time(i - 1) + 1.0 == t;
                                    }
                                }
                                ok
                            })
                            .unwrap_or(true);
                        assert!(ok, "a torn or out-of-order entry was returned as consistent");
                        reads += 1;
                    }
                    reads
                })
            })
            .collect();
        for i in 0..200_000u32 {
            let t = f64::from(i);
            w.push(&ring, t, &[t as f32, t as f32 * 2.0, t as f32 * 3.0]);
        }
        stop.store(true, Ordering::Relaxed);
        for r in readers {
            assert!(r.join().unwrap() > 0);
        }
        let newest = ring.read(|v| (v.len(), v.time(v.len() - 1), v.partition(199_995.5))).unwrap();
        assert_eq!(newest, (8, 199_999.0, 4));
    }
}
