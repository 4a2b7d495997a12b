//! Decimal text of an `f32` without core's float formatting: [`Fixed`] prints what `{:.d$}`
//! prints, by integer arithmetic on the value's bits. A no_std image that formats floats with
//! `{}` or `{:.d$}` links core's two float-to-decimal routines (about 14 KB of Cortex-M flash,
//! 20 KB of the QEMU test image); the firmware's bench summaries use this instead.

/// `x` with `digits` (at most 9; more are taken as 9) decimals: the text of `{:.digits$}` for
/// every finite value below 2⁶⁴ and for NaN and ±∞ (the binary value rounded to nearest, ties
/// to even; the sign kept on a negative value that rounds to zero). Finite values of 2⁶⁴ and
/// above are written as significand and power of two, `m·2^e`, with no decimals.
pub struct Fixed(pub f32, pub u32);

impl core::fmt::Display for Fixed {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (x, digits) = (self.0, self.1.min(9));
        if x.is_nan() {
            return f.write_str("NaN");
        }
        let sign = if x.is_sign_negative() { "-" } else { "" };
        if x.is_infinite() {
            return write!(f, "{sign}inf");
        }
        // |x| = m·2^shift: the 24-bit significand (no hidden bit for subnormals, exponent 1).
        let bits = x.to_bits();
        let exp = ((bits >> 23) & 0xff) as i32;
        let m = u64::from(bits & 0x7f_ffff) | if exp == 0 { 0 } else { 1 << 23 };
        let shift = exp.max(1) - 150;
        let (int, frac) = if shift >= 0 {
            // An integer: exact, no fraction.
            if shift > 40 {
                return write!(f, "{sign}{m}·2^{shift}");
            }
            (m << shift, 0)
        } else {
            let scale = 10u64.pow(digits);
            let s = (-shift) as u32;
            // m·10^digits < 2⁵⁴; shifted by up to 149 bits.
            let scaled = u128::from(m) * u128::from(scale);
            let (n, rem, half) = if s >= 128 {
                (0, scaled, None)
            } else {
                (
                    scaled >> s,
                    scaled & ((1u128 << s) - 1),
                    Some(1u128 << (s - 1)),
                )
            };
            let up = match half {
                Some(h) => rem > h || (rem == h && n & 1 == 1),
                None => false,
            };
            let n = (n + u128::from(up)) as u64;
            (n / scale, n % scale)
        };
        if digits == 0 {
            write!(f, "{sign}{int}")
        } else {
            write!(f, "{sign}{int}.{frac:0width$}", width = digits as usize)
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::Fixed;
    use std::format;

    fn check(x: f32, d: u32) {
        let (ours, core) = (format!("{}", Fixed(x, d)), format!("{:.*}", d as usize, x));
        assert_eq!(ours, core, "{x:e} with {d} decimals");
    }

    #[test]
    fn prints_what_core_prints() {
        // Ties at the last decimal (1/128 = 0.0078125), signed zeros, subnormals, the largest
        // integers it prints exactly, NaN and the infinities.
        let edge = [
            0.0f32,
            -0.0,
            1.0 / 128.0,
            -1.0 / 128.0,
            0.5,
            2.5,
            -1e-9,
            f32::MIN_POSITIVE,
            1e-45,
            123_456.79,
            4_294_967_296.0,
            1.8e19,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for x in edge {
            for d in [0, 1, 3, 6, 9] {
                check(x, d);
            }
        }
        // Random bit patterns (every exponent) and random values of the bench's magnitudes.
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let x = f32::from_bits(s as u32);
            if !x.is_finite() || x.abs() < 1.8e19 {
                check(x, [0, 3, 6, 9][(s >> 40) as usize % 4]);
            }
            let y = (s >> 8) as u32 as f32 / 16_777_216.0 * if s & 1 == 0 { 1.0 } else { -1000.0 };
            check(y, 6);
            check(y, 3);
        }
    }

    #[test]
    fn huge_values_as_powers_of_two() {
        assert_eq!(format!("{}", Fixed(f32::MAX, 6)), "16777215·2^104");
        assert_eq!(format!("{}", Fixed(-1.0e20, 3)), "-11368684·2^43");
    }
}
