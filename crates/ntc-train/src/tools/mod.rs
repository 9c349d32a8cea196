//! The tooling around the trainer, each behind its feature so that an asset pipeline that
//! links the library compiles none of it: the BC baseline (`baseline`, feature `baseline`),
//! the rate-distortion report (`report`, feature `report`), the library runner (`batch`,
//! feature `batch`) and the training benchmark with its peak loops (`bench`, feature
//! `bench`).

#[cfg(feature = "baseline")]
pub mod baseline;
#[cfg(feature = "batch")]
pub mod batch;
#[cfg(feature = "bench")]
pub mod bench;
#[cfg(feature = "report")]
pub mod report;
