use burn::prelude::*;

/// The CPU backend this build trains on, by cargo feature: flex by default,
/// ndarray when the `ndarray` feature is on (for comparing the two).
#[cfg(all(feature = "ndarray", not(feature = "openblas"), not(feature = "tch")))]
pub const BACKEND: &str = "ndarray";
/// The CPU backend this build trains on, by cargo feature: flex by default,
/// ndarray when the `ndarray` feature is on (for comparing the two).
#[cfg(all(feature = "openblas", not(feature = "tch")))]
pub const BACKEND: &str = "ndarray + OpenBLAS";
/// The CPU backend this build trains on, by cargo feature: flex by default,
/// ndarray when the `ndarray` feature is on (for comparing the two).
#[cfg(all(feature = "flex", not(feature = "ndarray"), not(feature = "tch")))]
pub const BACKEND: &str = "flex";
/// The CPU backend this build trains on, by cargo feature: flex by default,
/// LibTorch when the `tch` feature is on (PyTorch's kernels, from an
/// installed PyTorch).
#[cfg(feature = "tch")]
pub const BACKEND: &str = "LibTorch";

/// The CPU device of [`BACKEND`].
pub fn cpu_device() -> Device {
    #[cfg(feature = "tch")]
    {
        // Burn deprecates its LibTorch backend, but it is the one that runs
        // PyTorch's own kernels, so the benchmark compares like with like.
        #[allow(deprecated)]
        Device::libtorch()
    }
    #[cfg(all(feature = "ndarray", not(feature = "tch")))]
    {
        #[allow(deprecated)]
        Device::ndarray()
    }
    #[cfg(all(feature = "flex", not(feature = "ndarray"), not(feature = "tch")))]
    {
        Device::flex()
    }
}
