use burn::prelude::*;

/// The CPU backend this build trains on, by cargo feature.
#[cfg(feature = "flex")]
pub const BACKEND: &str = "flex";
/// The CPU backend this build trains on, by cargo feature.
#[cfg(all(feature = "ndarray", not(feature = "flex")))]
pub const BACKEND: &str = "ndarray";

/// The CPU device of [`BACKEND`]: flex unless only the `ndarray` feature is on.
pub fn cpu_device() -> Device {
    #[cfg(feature = "flex")]
    {
        Device::flex()
    }
    #[cfg(all(feature = "ndarray", not(feature = "flex")))]
    {
        #[allow(deprecated)]
        Device::ndarray()
    }
}
