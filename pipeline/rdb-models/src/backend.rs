use burn::prelude::*;

/// The CPU backend this build trains on, by cargo feature: flex by default,
/// ndarray when the `ndarray` feature is on (for comparing the two).
#[cfg(all(feature = "ndarray", not(feature = "openblas")))]
pub const BACKEND: &str = "ndarray";
/// The CPU backend this build trains on, by cargo feature: flex by default,
/// ndarray when the `ndarray` feature is on (for comparing the two).
#[cfg(feature = "openblas")]
pub const BACKEND: &str = "ndarray + OpenBLAS";
/// The CPU backend this build trains on, by cargo feature: flex by default,
/// ndarray when the `ndarray` feature is on (for comparing the two).
#[cfg(all(feature = "flex", not(feature = "ndarray")))]
pub const BACKEND: &str = "flex";

/// The CPU device of [`BACKEND`].
pub fn cpu_device() -> Device {
    #[cfg(feature = "ndarray")]
    {
        #[allow(deprecated)]
        Device::ndarray()
    }
    #[cfg(all(feature = "flex", not(feature = "ndarray")))]
    {
        Device::flex()
    }
}
