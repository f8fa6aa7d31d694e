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
            Error::Invalid { arg, .. } | Error::NonFinite { arg, .. } => arg,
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

avx2_dispatch! {
    /// Whether every value is finite and `>= min` (`> min` when `strict`); branch-free within
    /// blocks so that it vectorises (the early-exit `position` scans run at a sample a cycle
    /// and cost as much as the estimate itself). The error paths then locate the bad value.
    pub fn all_finite_from(values: &[f64], min: f64, strict: bool) -> bool = all_finite_from_generic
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
