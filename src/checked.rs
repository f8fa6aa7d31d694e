//! Arrays already checked in full, so that the kernels one analysis runs on the same record
//! (about a dozen, each of which checks its input for NaN, inf and non-positive interval
//! times and takes its scale) do not each read the whole record again.
//!
//! A caller registers a slice it will pass to kernels and keep alive and unchanged until it
//! unregisters it (the binding layer's `CheckedArrays` holds the arrays and unregisters
//! when closed or dropped). `known` then gives the facts of a slice with exactly that
//! address and length; everything else (any other slice, a registration that has ended)
//! is scanned as before. The facts are exact (the least, the greatest value), so every
//! check and scale read from them equals its own scan's.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Slices shorter than this are scanned: the scan costs less than the lookup.
pub const MIN_LEN: usize = 1 << 12;

/// Values a thread checks at a time when registering.
const PART: usize = 1 << 17;

/// What a full pass over finite values found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facts {
    /// The least value.
    pub min: f64,
    /// The greatest value.
    pub max: f64,
}

impl Facts {
    /// The largest `|value|` (`+0` for an all-zero slice, as `scale::finite_max_abs`).
    pub fn max_abs(&self) -> f64 {
        (-self.min).max(self.max).abs()
    }
}

simd_dispatch! {
    /// The facts of `values` in one vectorised pass, or None when a value is NaN or
    /// infinite (or there is none).
    pub fn facts_of(values: &[f64]) -> Option<Facts> {
        if values.is_empty() {
            return None;
        }
        // (eight running extremes by compare and select, x86's minpd and maxpd: the values are
        // finite, so no NaN rule is needed)
        let (mut low, mut top) = ([f64::INFINITY; 8], [f64::NEG_INFINITY; 8]);
        for block in values.chunks(512) {
            let passing: usize = block.iter().map(|&v| (v.abs() < f64::INFINITY) as usize).sum();
            if passing != block.len() {
                return None;
            }
            let eights = block.chunks_exact(8);
            for &v in eights.remainder() {
                low[0] = if v < low[0] { v } else { low[0] };
                top[0] = if v > top[0] { v } else { top[0] };
            }
            for e in eights {
                for k in 0..8 {
                    low[k] = if e[k] < low[k] { e[k] } else { low[k] };
                    top[k] = if e[k] > top[k] { e[k] } else { top[k] };
                }
            }
        }
        Some(Facts {
            min: low.iter().fold(f64::INFINITY, |m, &v| m.min(v)),
            max: top.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v)),
        })
    }
}

struct Entry {
    id: u64,
    address: usize,
    len: usize,
    facts: Facts,
}

static ENTRIES: Mutex<Vec<Entry>> = Mutex::new(Vec::new());
/// `ENTRIES.len()`, read without the lock: 0 (no analysis running) costs one load.
static COUNT: AtomicUsize = AtomicUsize::new(0);
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

fn entries() -> std::sync::MutexGuard<'static, Vec<Entry>> {
    // (a panic elsewhere while it was held leaves the list itself whole)
    ENTRIES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Registers `values` when it is at least `MIN_LEN` long and every value is finite: the
/// returned id ends the registration (`unregister`), and until then the caller keeps the
/// memory alive and unchanged. None (nothing registered) otherwise.
pub fn register(values: &[f64]) -> Option<(u64, Facts)> {
    if values.len() < MIN_LEN {
        return None;
    }
    // (in parts over the threads for a long record: the extremes of the parts' extremes)
    let parts = crate::par::map(values.len().div_ceil(PART), |c| {
        facts_of(&values[c * PART..((c + 1) * PART).min(values.len())])
    });
    let facts = parts.into_iter().try_fold(
        Facts {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        },
        |all, part| {
            part.map(|p| Facts {
                min: all.min.min(p.min),
                max: all.max.max(p.max),
            })
        },
    )?;
    let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
    let mut list = entries();
    list.push(Entry {
        id,
        address: values.as_ptr() as usize,
        len: values.len(),
        facts,
    });
    COUNT.store(list.len(), Ordering::Release);
    Some((id, facts))
}

/// Ends the registration `id` (no effect when it has ended).
pub fn unregister(id: u64) {
    let mut list = entries();
    list.retain(|e| e.id != id);
    COUNT.store(list.len(), Ordering::Release);
}

/// How many registrations are open (a test that an analysis leaves none behind).
pub fn count() -> usize {
    COUNT.load(Ordering::Acquire)
}

/// The facts of a registered slice (this address and length), if it is one.
pub fn known(values: &[f64]) -> Option<Facts> {
    if values.len() < MIN_LEN || COUNT.load(Ordering::Acquire) == 0 {
        return None;
    }
    let (address, len) = (values.as_ptr() as usize, values.len());
    entries()
        .iter()
        .find(|e| e.address == address && e.len == len)
        .map(|e| e.facts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn facts_are_the_folds() {
        for len in [1usize, 3, 4, 5, 511, 512, 513, 2049] {
            let v: Vec<f64> = (0..len).map(|i| ((i * 7919) % 101) as f64 - 50.5).collect();
            let f = facts_of(&v).unwrap();
            assert_eq!(f.min, v.iter().fold(f64::INFINITY, |m, &x| m.min(x)));
            assert_eq!(f.max, v.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x)));
            assert_eq!(
                Some(f.max_abs()),
                crate::scale::finite_max_abs_scan(&v),
                "{len}"
            );
        }
        assert_eq!(facts_of(&[]), None);
        assert_eq!(facts_of(&[1.0, f64::NAN]), None);
        assert_eq!(facts_of(&[f64::NEG_INFINITY, 1.0]), None);
        assert_eq!(facts_of(&[-0.0, 0.0]).unwrap().max_abs().to_bits(), 0);
    }

    #[test]
    fn only_a_registered_slice_is_known_and_only_while_registered() {
        let v: Vec<f64> = (0..MIN_LEN + 7).map(|i| i as f64 + 0.5).collect();
        let w = v.clone();
        let (id, facts) = register(&v).unwrap();
        assert_eq!(
            facts,
            Facts {
                min: 0.5,
                max: (MIN_LEN + 6) as f64 + 0.5
            }
        );
        assert_eq!(known(&v), Some(facts));
        // the same values elsewhere, a shorter view, a later start: scanned
        assert_eq!(known(&w), None);
        assert_eq!(known(&v[..v.len() - 1]), None);
        assert_eq!(known(&v[1..]), None);
        unregister(id);
        assert_eq!(known(&v), None);
        unregister(id);
        // too short, or not finite: not registered
        assert!(register(&v[..MIN_LEN - 1]).is_none());
        let mut bad = v.clone();
        bad[MIN_LEN] = f64::INFINITY;
        assert!(register(&bad).is_none());
        assert_eq!(known(&bad), None);
    }
}
