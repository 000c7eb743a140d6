//! Fused CPU kernels with their own backward, replacing chains of small candle ops whose
//! per-op overhead and temporaries dominate at RL sizes (see docs/performance.md).
//!
//! One file per kernel; each file's doc says what it computes and from which equation:
//!
//! - `synaptic_drive`: the sigmoid-synapse drive S of the SmODE/LTC neuron (SmODE eq. 12/15);
//! - `adam`: one Adam step per parameter in a single pass, bit-identical to the plain ops;
//! - `polyak`: the soft target update in place, bit-identical to the plain ops;
//! - `gelu`: the exact (erf) GELU with its backward, and its derivative σ′ as an op of its own
//!   (LipsNet's Jacobian);
//! - `linear`: stacked dense layers σ(x·W + b) (the twin critics) in one op each way, with only
//!   the gradients the graph uses;
//! - `smode_ode`: SmODE's whole ODE module (eq. 15 with the eq. 16 sums) as one op, with its
//!   backward; its spec and forward pass are in `smode_ode_fwd`;
//! - `reversal_drive`: the two synaptic sums of the LTC update;
//! - `shared`: what several kernels use: the float traits, the slice helpers, the vectorisable
//!   f32 math with its run-time AVX dispatch, and the plain-path switch [`fused_enabled`].
//!
//! Set `SMODE_PLAIN_KERNELS=1` to run every network with the plain candle ops instead (the
//! reference path; see docs/networks.md).

mod adam;
mod gelu;
mod linear;
mod polyak;
mod reversal_drive;
mod shared;
mod smode_ode;
mod smode_ode_fwd;
mod synaptic_drive;

pub use adam::{AdamConsts, adam_step};
pub use gelu::{gelu, gelu_derivative};
pub use linear::{LinearAct, dense, stacked_linear};
pub use polyak::polyak;
pub use reversal_drive::{reversal_drive, reversal_drive_reference};
pub use shared::{compute_threads, fused_enabled, matmul_kernels, set_compute_threads};
pub use smode_ode::smode_ode;
pub use smode_ode_fwd::{OdeLeak, OdeSpec};
pub use synaptic_drive::{synaptic_drive, synaptic_drive_reference};
