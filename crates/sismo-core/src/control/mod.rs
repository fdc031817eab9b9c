//! Controllers: three-variable control, the feedforward inverse, the disturbance
//! observer, the regularised inverse of the TVC's reference generator, and the
//! limits preview through the TVC's reference generator.
//!
//! Designs are prepared outside the loop; the per-tick objects hold state only and
//! their `step` allocates nothing and never panics.

mod dob;
mod feedforward;
mod generator;
mod limits;
mod observer_kernel;
mod tvc;
pub mod tvc_tune;

pub use dob::{DisturbanceObserver, DobConfig, DobDesign, LoopResponses, QFilter, RobustReport};
pub use feedforward::{FeedforwardInverse, Shaped};
pub use generator::{GeneratorInverse, GeneratorInverseSpec};
pub use limits::{Limit, LimitsPreview, preview_limits};
pub use observer_kernel::{InlineObserver, MAX_INLINE_DELAY, ObserverStep};
pub use tvc::{Gsig, Tvc, TvcConfig, TvcGains, TvcOutput};
