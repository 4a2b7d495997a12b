//! The scalar type of the runtime: `f32` on the board (single-precision FPU), `f64` on the host.

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point scalar the runtime solver is generic over (`f32` or `f64`).
///
/// Only the operations the online code needs: arithmetic, comparisons, `sqrt` (used outside the
/// iteration loop) and finiteness checks. Conversions go through `f64`, the design precision.
pub trait Real:
    Copy
    + Debug
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Default
    + crate::qp::dual::Slot
    + 'static
{
    /// Additive identity.
    const ZERO: Self;
    /// Multiplicative identity.
    const ONE: Self;
    /// Machine epsilon of the type.
    const EPSILON: Self;
    /// Rounds an `f64` design value to this type.
    fn from_f64(x: f64) -> Self;
    /// Widens to `f64` (exact).
    fn to_f64(self) -> f64;
    /// Square root (`libm` on no_std targets).
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// `true` unless NaN or ±∞.
    fn is_finite(self) -> bool;

    /// Clamp to `[lo, hi]` with plain comparisons.
    ///
    /// Deliberately not `f32::max`/`min`: those lower to calls to `fmaxf`/`fminf` on the
    /// Cortex-M4 (method §4: +33 % instructions in the FGM loop). Assumes `lo <= hi`.
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        if self < lo {
            lo
        } else if self > hi {
            hi
        } else {
            self
        }
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const EPSILON: Self = f32::EPSILON;
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        // On a hard-float ARM core (the Cortex-M4F) the FPU's VSQRT.F32 ([`vsqrtf`]), where
        // libm's software root takes about forty instructions. Both are IEEE 754's correctly
        // rounded square root: the same bits.
        #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
        {
            vsqrtf(self)
        }
        #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
        {
            libm::sqrtf(self)
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        libm::fabsf(self)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const EPSILON: Self = f64::EPSILON;
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        libm::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        libm::fabs(self)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

/// `true` when every element is finite.
#[inline]
pub fn all_finite<R: Real>(v: &[R]) -> bool {
    v.iter().all(|x| x.is_finite())
}

// VSQRT.F32 as a two-instruction function (the argument and the result in s0, as the hard-float
// ABI passes them). Stable Rust has no square-root intrinsic outside std, and `asm!` with S
// registers needs the `vfp2` target feature, which is unstable; the assembler directive names
// the Cortex-M4F's FPU instead.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
core::arch::global_asm!(
    ".section .text.fgmpc_vsqrtf,\"ax\",%progbits",
    ".globl fgmpc_vsqrtf",
    ".type fgmpc_vsqrtf,%function",
    ".p2align 1",
    ".thumb_func",
    ".fpu fpv4-sp-d16",
    "fgmpc_vsqrtf:",
    "vsqrt.f32 s0, s0",
    "bx lr",
    ".size fgmpc_vsqrtf, . - fgmpc_vsqrtf",
);

/// The square root by the FPU (above).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
fn vsqrtf(x: f32) -> f32 {
    extern "C" {
        fn fgmpc_vsqrtf(x: f32) -> f32;
    }
    // SAFETY: the function reads s0 and writes s0, nothing else (no memory, no stack).
    unsafe { fgmpc_vsqrtf(x) }
}
