//! A small seeded mutation fuzzer that runs as an ordinary test on stable Rust: mutate valid
//! seed inputs (bit and byte flips, truncations, insertions, deletions, duplicated ranges,
//! splices, "interesting" integers written over length fields, text tokens), feed each case
//! to a target, and fail on a panic or on an allocation out of proportion to the input.
//!
//! `SPARSEDICE_FUZZ_CASES=N` sets the cases per target (default: each target's own, sized
//! for CI); `SPARSEDICE_FUZZ_SEED=S` changes the stream. A failing case is written to
//! `target/fuzz-failures/<target>-<case>.bin` and named in the panic message, so it can be
//! turned into a regression test.
//!
//! The allocation check needs the test binary to install [`CountingAlloc`] as its global
//! allocator; it records the largest single request made by the current thread.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static PANIC_AT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// A global allocator that remembers, per thread, the largest single allocation since
/// [`take_largest_allocation`] was last called, and refuses (so the process aborts with the
/// size in its message, instead of swapping) any request above 4 GiB.
pub struct CountingAlloc;

const REFUSE_ABOVE: usize = 4 << 30;

fn note(size: usize) {
    // `try_with`: thread-local storage may already be gone while a thread exits.
    let _ = LARGEST.try_with(|l| {
        if size > l.get() {
            l.set(size);
        }
    });
}

// SAFETY: forwards to the system allocator; the bookkeeping allocates nothing.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REFUSE_ABOVE {
            return std::ptr::null_mut();
        }
        note(layout.size());
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REFUSE_ABOVE {
            return std::ptr::null_mut();
        }
        note(layout.size());
        // SAFETY: same contract as ours.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > REFUSE_ABOVE {
            return std::ptr::null_mut();
        }
        note(new_size);
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// The largest single allocation this thread made since the previous call (then reset).
pub fn take_largest_allocation() -> usize {
    LARGEST.with(|l| l.replace(0))
}

/// Cases per target: `SPARSEDICE_FUZZ_CASES`, else `default`.
pub fn cases(default: usize) -> usize {
    std::env::var("SPARSEDICE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn base_seed() -> u64 {
    std::env::var("SPARSEDICE_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x5EED_F022)
}

/// Integers that break length and count fields.
const INTERESTING: [u64; 16] = [
    0,
    1,
    2,
    0x7f,
    0x80,
    0xff,
    0x7fff,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    1 << 32,
    1 << 40,
    (1 << 62) - 1,
    0x7fff_ffff_ffff_ffff,
    u64::MAX,
];

/// Seeded mutations of byte strings and texts.
pub struct Mutator {
    rng: Pcg64,
}

impl Mutator {
    pub fn new(target: &str) -> Mutator {
        let h = target.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
        });
        Mutator {
            rng: Pcg64::seed_from_u64(base_seed() ^ h),
        }
    }

    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            self.rng.random_range(0..n)
        }
    }

    fn pos(&mut self, len: usize) -> usize {
        self.below(len + 1)
    }

    /// `1..=4` stacked byte-level mutations of `input` (`other`: a second seed to splice).
    pub fn bytes(&mut self, input: &[u8], other: &[u8]) -> Vec<u8> {
        let mut v = input.to_vec();
        for _ in 0..1 + self.below(4) {
            self.mutate_once(&mut v, other);
        }
        v
    }

    fn mutate_once(&mut self, v: &mut Vec<u8>, other: &[u8]) {
        let len = v.len();
        match self.below(11) {
            // flip one bit
            0 if len > 0 => {
                let i = self.below(len);
                v[i] ^= 1 << self.below(8);
            }
            // random byte
            1 if len > 0 => {
                let i = self.below(len);
                v[i] = self.rng.random();
            }
            // truncate
            2 => {
                let n = self.pos(len);
                v.truncate(n);
            }
            // insert random bytes
            3 => {
                let at = self.pos(len);
                let n = 1 + self.below(16);
                let ins: Vec<u8> = (0..n).map(|_| self.rng.random()).collect();
                v.splice(at..at, ins);
            }
            // delete a range
            4 if len > 0 => {
                let a = self.below(len);
                let b = (a + 1 + self.below(64)).min(len);
                v.drain(a..b);
            }
            // duplicate a range
            5 if len > 0 => {
                let a = self.below(len);
                let b = (a + 1 + self.below(256)).min(len);
                let chunk = v[a..b].to_vec();
                let at = self.pos(len);
                v.splice(at..at, chunk);
            }
            // an interesting integer, 1/2/4/8 bytes, little or big endian
            6 | 7 if len > 0 => {
                let w = [1usize, 2, 4, 8][self.below(4)].min(len);
                let at = self.below(len - w + 1);
                let x = INTERESTING[self.below(INTERESTING.len())];
                let bytes = if self.below(4) == 0 {
                    x.to_be_bytes()[8 - w..].to_vec()
                } else {
                    x.to_le_bytes()[..w].to_vec()
                };
                v[at..at + w].copy_from_slice(&bytes);
            }
            // length-field inflation: a small nonzero u32/u64 LE (a length, a count) made big
            8 if len >= 8 => {
                let w = if self.below(2) == 0 { 4 } else { 8 };
                let starts: Vec<usize> = (0..=len - w)
                    .filter(|&i| {
                        let mut b = [0u8; 8];
                        b[..w].copy_from_slice(&v[i..i + w]);
                        let x = u64::from_le_bytes(b);
                        x > 0 && x < 1 << 20
                    })
                    .collect();
                if !starts.is_empty() {
                    let i = starts[self.below(starts.len())];
                    let mut b = [0u8; 8];
                    b[..w].copy_from_slice(&v[i..i + w]);
                    let x = u64::from_le_bytes(b);
                    let big = match self.below(4) {
                        0 => x.saturating_mul(1 << 16),
                        1 => x + 1 + self.below(16) as u64,
                        2 => x.saturating_mul(len as u64),
                        _ => INTERESTING[8 + self.below(8)],
                    };
                    v[i..i + w].copy_from_slice(&big.to_le_bytes()[..w]);
                }
            }
            // splice in a range of the other seed
            9 if !other.is_empty() => {
                let a = self.below(other.len());
                let b = (a + 1 + self.below(512)).min(other.len());
                let at = self.pos(len);
                let end = (at + (b - a)).min(len);
                v.splice(at..end, other[a..b].iter().copied());
            }
            // swap two bytes
            _ if len > 1 => {
                let (i, j) = (self.below(len), self.below(len));
                v.swap(i, j);
            }
            _ => v.push(self.rng.random()),
        }
    }

    /// `1..=4` stacked mutations of a text: `tokens` inserted or written over a word, words
    /// deleted or duplicated, lines swapped, and now and then a byte-level mutation (decoded
    /// lossily, so the result is still a `String`).
    pub fn text(&mut self, input: &str, tokens: &[&str]) -> String {
        let mut s = input.to_string();
        for _ in 0..1 + self.below(4) {
            let cuts: Vec<usize> = (0..=s.len()).filter(|&i| s.is_char_boundary(i)).collect();
            let at = cuts[self.below(cuts.len())];
            match self.below(8) {
                0 | 1 => {
                    let t = tokens[self.below(tokens.len())];
                    s.insert_str(at, t);
                }
                2 | 3 => {
                    // a token over the word at `at`
                    let end = s[at..]
                        .find(|c: char| c.is_whitespace() || ",:{}[]()\"'".contains(c))
                        .map_or(s.len(), |k| at + k.max(1).min(s.len() - at));
                    let t = tokens[self.below(tokens.len())];
                    s.replace_range(at..end, t);
                }
                4 => {
                    let b = cuts[(cuts.iter().position(|&c| c == at).unwrap_or(0)
                        + 1
                        + self.below(24))
                    .min(cuts.len() - 1)];
                    s.replace_range(at..b, "");
                }
                5 => {
                    let b = cuts[(cuts.iter().position(|&c| c == at).unwrap_or(0)
                        + 1
                        + self.below(80))
                    .min(cuts.len() - 1)];
                    let chunk = s[at..b].to_string();
                    s.insert_str(b, &chunk);
                }
                6 => {
                    let mut lines: Vec<&str> = s.lines().collect();
                    if lines.len() > 1 {
                        let (i, j) = (self.below(lines.len()), self.below(lines.len()));
                        lines.swap(i, j);
                    }
                    s = lines.join("\n");
                }
                _ => {
                    let b = self.bytes(s.as_bytes(), &[]);
                    s = String::from_utf8_lossy(&b).into_owned();
                }
            }
        }
        s
    }
}

/// What one fuzz target did with its cases.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub cases: usize,
    /// Cases the target accepted (a valid value).
    pub accepted: usize,
    /// Largest single allocation over all cases.
    pub largest_alloc: usize,
}

/// Run `n` cases: `make(mutator, case)` builds an input, `target(&input)` parses it and
/// returns whether it was accepted. A panic, or a single allocation above `alloc_cap` bytes,
/// fails the test naming the case (its input saved under `target/fuzz-failures/`).
pub fn run<I: AsRef<[u8]>>(
    name: &str,
    n: usize,
    alloc_cap: usize,
    mut make: impl FnMut(&mut Mutator, usize) -> I,
    mut target: impl FnMut(&I) -> bool,
) -> Report {
    let mut m = Mutator::new(name);
    let mut report = Report {
        cases: n,
        ..Report::default()
    };
    // Triage mode (`SPARSEDICE_FUZZ_KEEP_GOING=1`): run every case, then list the distinct
    // panic locations (first case, count) instead of stopping at the first.
    let keep_going = std::env::var_os("SPARSEDICE_FUZZ_KEEP_GOING").is_some();
    let mut distinct: Vec<(String, usize, usize)> = Vec::new();
    if keep_going {
        std::panic::set_hook(Box::new(|info| {
            let loc = info
                .location()
                .map_or("?".to_string(), |l| format!("{}:{}", l.file(), l.line()));
            PANIC_AT.with(|p| *p.borrow_mut() = loc);
        }));
    }
    let t0 = std::time::Instant::now();
    for case in 0..n {
        let input = make(&mut m, case);
        take_largest_allocation();
        let result = catch_unwind(AssertUnwindSafe(|| target(&input)));
        let largest = take_largest_allocation();
        report.largest_alloc = report.largest_alloc.max(largest);
        let failure = match result {
            Err(p) => Some(format!(
                "panicked: {}",
                p.downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| p.downcast_ref::<&str>().copied())
                    .unwrap_or("?")
            )),
            Ok(_) if largest > alloc_cap => Some(format!(
                "allocated {largest} bytes at once (cap {alloc_cap}) for a {}-byte input",
                input.as_ref().len()
            )),
            Ok(accepted) => {
                report.accepted += usize::from(accepted);
                None
            }
        };
        if let (true, Some(why)) = (keep_going, &failure) {
            let at = PANIC_AT.with(|p| p.borrow().clone());
            let key = format!("{at}: {}", why.split(':').next().unwrap_or(""));
            match distinct.iter_mut().find(|d| d.0 == key) {
                Some(d) => d.2 += 1,
                None => distinct.push((key, case, 1)),
            }
            continue;
        }
        if let Some(why) = failure {
            let dir = crate::repo_root().join("target/fuzz-failures");
            let _ = std::fs::create_dir_all(&dir);
            let file = dir.join(format!("{name}-{case}.bin"));
            let _ = std::fs::write(&file, input.as_ref());
            panic!(
                "fuzz target {name}, case {case}: {why}; input saved to {}",
                file.display()
            );
        }
    }
    eprintln!(
        "fuzz {name}: {} cases, {} accepted, largest allocation {} bytes, {:.2} s",
        report.cases,
        report.accepted,
        report.largest_alloc,
        t0.elapsed().as_secs_f64()
    );
    if !distinct.is_empty() {
        for (key, first, count) in &distinct {
            eprintln!("fuzz {name}: {count} cases (first: case {first}) panicked at {key}");
        }
        panic!("fuzz target {name}: {} distinct panics", distinct.len());
    }
    report
}

/// Where a target's scratch files go: the file's path and its scratch directory (removed when
/// dropped, so keep it while the file is in use).
pub fn scratch_file(name: &str) -> (crate::Scratch, PathBuf) {
    let dir = crate::scratch(&format!("fuzz-{name}"));
    let file = dir.join("input");
    (dir, file)
}
