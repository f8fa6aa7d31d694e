//! The one error type of the numerical core. The binding layer maps it to Python
//! exceptions in a single `From<Error> for PyErr`.

/// Everything a caller can get wrong. Each message names the argument at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// An argument has a value outside its domain (shape, range, sign, size).
    #[error("{arg}: {msg}")]
    Invalid { arg: &'static str, msg: String },
    /// An argument holds NaN or an infinity.
    #[error("{arg}: contains NaN or inf (first at flat index {index})")]
    NonFinite { arg: &'static str, index: usize },
    /// A request larger than this machine's memory (refused before allocating).
    #[error("{arg}: needs {words} values ({bytes} bytes), more than the memory available")]
    Memory {
        arg: &'static str,
        words: u128,
        bytes: u128,
    },
    /// The user interrupted the computation (Ctrl-C).
    #[error("interrupted")]
    Interrupted,
}

impl Error {
    pub fn invalid(arg: &'static str, msg: impl Into<String>) -> Self {
        Error::Invalid {
            arg,
            msg: msg.into(),
        }
    }

    /// The name of the argument the error is about.
    pub fn arg(&self) -> &'static str {
        match self {
            Error::Invalid { arg, .. }
            | Error::NonFinite { arg, .. }
            | Error::Memory { arg, .. } => arg,
            Error::Interrupted => "",
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Fails with `NonFinite` at the first NaN or inf of `values`.
pub fn check_finite<'a>(
    arg: &'static str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<()> {
    match values.into_iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite { arg, index }),
        None => Ok(()),
    }
}

/// `check_finite` of a slice and its largest `|value|` (`scale::finite_max_abs`) in one
/// vectorised pass, the bad value located only when there is one.
pub fn check_finite_max(arg: &'static str, values: &[f64]) -> Result<f64> {
    match crate::scale::finite_max_abs(values) {
        Some(top) => Ok(top),
        None => {
            check_finite(arg, values)?;
            // (not reached: a value failed the pass)
            Err(Error::invalid(arg, "contains NaN or inf"))
        }
    }
}

/// Whether every value is finite and `>= min` (`> min` when `strict`): read from the facts
/// of a registered slice (`checked`), else by a pass. The error paths then locate the bad
/// value.
pub fn all_finite_from(values: &[f64], min: f64, strict: bool) -> bool {
    match crate::checked::known(values) {
        Some(facts) if strict => facts.min > min,
        Some(facts) => facts.min >= min,
        None => all_finite_from_scan(values, min, strict),
    }
}

simd_dispatch! {
    /// `all_finite_from` by a pass, branch-free within blocks so that it vectorises (the
    /// early-exit `position` scans run at a sample a cycle and cost as much as the estimate
    /// itself).
    fn all_finite_from_scan(values: &[f64], min: f64, strict: bool) -> bool = all_finite_from_generic
}

#[inline(always)]
fn all_finite_from_generic(values: &[f64], min: f64, strict: bool) -> bool {
    // `|v| < inf` is false exactly for inf and NaN; a count of passing values is an
    // integer sum of compares, which LLVM vectorises (a fold of bools it does not)
    values.chunks(512).all(|block| {
        let passing: usize = if strict {
            block
                .iter()
                .map(|&v| ((v.abs() < f64::INFINITY) & (v > min)) as usize)
                .sum()
        } else {
            block
                .iter()
                .map(|&v| ((v.abs() < f64::INFINITY) & (v >= min)) as usize)
                .sum()
        };
        passing == block.len()
    })
}

/// Fails unless every value is finite and > 0.
pub fn check_positive<'a>(
    arg: &'static str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<()> {
    for (index, v) in values.into_iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::NonFinite { arg, index });
        }
        if *v <= 0.0 {
            return Err(Error::invalid(
                arg,
                format!("must be > 0, got {v} at flat index {index}"),
            ));
        }
    }
    Ok(())
}

/// `check_positive` of a slice, its common case (every value finite and > 0) in one
/// vectorised pass.
pub fn check_positive_slice(arg: &'static str, values: &[f64]) -> Result<()> {
    if all_finite_from(values, 0.0, true) {
        return Ok(());
    }
    check_positive(arg, values)
}

/// `check_positive_slice` and the largest value in one vectorised pass (`lanes::max_of`'s
/// value, 0 for none): the interval times' check and their scale.
pub fn check_positive_max(arg: &'static str, values: &[f64]) -> Result<f64> {
    match positive_max(values) {
        Some(top) => Ok(top),
        None => {
            check_positive(arg, values)?;
            // (not reached: a value failed the pass)
            Err(Error::invalid(arg, "must be finite and > 0"))
        }
    }
}

/// The largest value when every one is finite and > 0, else None: read from the facts of a
/// registered slice (`checked`), else by a pass.
fn positive_max(values: &[f64]) -> Option<f64> {
    match crate::checked::known(values) {
        Some(facts) => (facts.min > 0.0).then_some(facts.max),
        None => positive_max_scan(values),
    }
}

simd_dispatch! {
    /// `positive_max` by a pass (positive floats order as their bits: an integer max, and a
    /// count of passing values, which vectorise).
    fn positive_max_scan(values: &[f64]) -> Option<f64> {
        let mut top = 0u64;
        for block in values.chunks(512) {
            let passing: usize = block
                .iter()
                .map(|&v| ((v.abs() < f64::INFINITY) & (v > 0.0)) as usize)
                .sum();
            if passing != block.len() {
                return None;
            }
            top = block.iter().fold(top, |m, v| m.max(v.to_bits()));
        }
        Some(f64::from_bits(top))
    }
}

/// Fails unless `value` is finite and >= 0 (a variance).
pub fn check_variance(arg: &'static str, value: f64) -> Result<()> {
    if !value.is_finite() {
        return Err(Error::NonFinite { arg, index: 0 });
    }
    if value < 0.0 {
        return Err(Error::invalid(
            arg,
            format!("is a variance and must be >= 0, got {value}"),
        ));
    }
    Ok(())
}

/// Bytes a request may take now: the kernel's MemAvailable (free memory plus what can be
/// reclaimed), read from /proc/meminfo; where that cannot be read, the largest allocation
/// Rust allows (the allocation itself then fails cleanly or succeeds).
fn available_bytes() -> u128 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u128>().ok())
        })
        .map_or(isize::MAX as u128, |kb| kb * 1024)
}

/// Requests below this size are not checked against the available memory.
const CHECK_ABOVE: u128 = 64 << 20;

/// Fails with `Memory` unless `count` values of `bytes_each` bytes fit in the memory
/// available now; checked before allocating, so an impossible request is an error, not an
/// abort (or a kill by the kernel when it cannot back what it granted).
pub fn check_alloc(arg: &'static str, count: u128, bytes_each: u128) -> Result<()> {
    let bytes = count.saturating_mul(bytes_each);
    if bytes > isize::MAX as u128 || (bytes > CHECK_ABOVE && bytes > available_bytes()) {
        return Err(Error::Memory {
            arg,
            words: count,
            bytes,
        });
    }
    Ok(())
}

/// `vec![value; len]` after `check_alloc`, with a fallible reservation (an allocation the
/// allocator refuses, e.g. under `ulimit -v`, is an error rather than an abort).
pub fn filled<T: Clone>(arg: &'static str, len: usize, value: T) -> Result<Vec<T>> {
    let bytes_each = std::mem::size_of::<T>().max(1) as u128;
    check_alloc(arg, len as u128, bytes_each)?;
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| Error::Memory {
        arg,
        words: len as u128,
        bytes: len as u128 * bytes_each,
    })?;
    v.resize(len, value);
    Ok(v)
}

/// `len` zeros after `check_alloc`, from the allocator's zeroed pages (untouched pages cost
/// nothing until written, as with `vec![0.0; len]`); a refused allocation is an error.
pub fn zeros(arg: &'static str, len: usize) -> Result<Vec<f64>> {
    check_alloc(arg, len as u128, 8)?;
    let refused = || Error::Memory {
        arg,
        words: len as u128,
        bytes: len as u128 * 8,
    };
    if len == 0 {
        return Ok(Vec::new());
    }
    let layout = std::alloc::Layout::array::<f64>(len).map_err(|_| refused())?;
    // SAFETY: the layout has a non-zero size; a non-null result is `len` zeroed f64 (0.0 is
    // all zero bits) allocated by the global allocator with the layout `Vec<f64>` uses for
    // capacity `len`, so `from_raw_parts` takes ownership of it correctly.
    unsafe {
        let ptr = std::alloc::alloc_zeroed(layout) as *mut f64;
        if ptr.is_null() {
            return Err(refused());
        }
        Ok(Vec::from_raw_parts(ptr, len, len))
    }
}

/// Set by the binding layer when the user interrupts (Ctrl-C); long loops poll it between
/// blocks and return `Error::Interrupted`, so an interrupt reaches Python within a second.
#[derive(Debug, Default)]
pub struct Cancel(std::sync::atomic::AtomicBool);

impl Cancel {
    pub fn new() -> Self {
        Cancel::default()
    }

    pub fn set(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }

    pub fn is_set(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// `Err(Interrupted)` once the work has been cancelled.
    pub fn check(&self) -> Result<()> {
        if self.is_set() {
            Err(Error::Interrupted)
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fused check gives `max_of` of positive values and the errors of
    /// `check_positive_slice` otherwise, a bad value anywhere in or across the blocks.
    #[test]
    fn positive_max_is_the_check_and_the_largest_value() {
        for len in [0usize, 1, 3, 511, 512, 513, 1500] {
            let v: Vec<f64> = (0..len)
                .map(|i| 1e-3 * (((i * 7919) % 97) as f64 + 0.5))
                .collect();
            let got = check_positive_max("tau", &v).expect("positive");
            assert_eq!(got.to_bits(), crate::lanes::max_of(&v).to_bits(), "{len}");
            for at in [0, len / 2, len.saturating_sub(1)] {
                for bad in [0.0, -0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    if len == 0 {
                        continue;
                    }
                    let mut w = v.clone();
                    w[at] = bad;
                    let fused = check_positive_max("tau", &w).map(|_| ());
                    assert!(fused.is_err(), "{len} {at} {bad}");
                    assert_eq!(
                        fused.unwrap_err().to_string(),
                        check_positive_slice("tau", &w).unwrap_err().to_string()
                    );
                }
            }
        }
    }

    /// The fused finite check gives `finite_max_abs` and the error of `check_finite`.
    #[test]
    fn finite_max_is_the_check_and_the_largest_magnitude() {
        let v: Vec<f64> = (0..1500).map(|i| ((i * 7919) % 97) as f64 - 48.5).collect();
        assert_eq!(check_finite_max("x", &v).unwrap(), 48.5);
        for at in [0, 511, 512, 1499] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut w = v.clone();
                w[at] = bad;
                assert_eq!(
                    check_finite_max("x", &w).unwrap_err().to_string(),
                    check_finite("x", &w).unwrap_err().to_string()
                );
            }
        }
    }
}
