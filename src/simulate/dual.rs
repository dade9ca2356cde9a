//! Forward-mode dual numbers with a fixed number of seed directions, and the small scalar
//! trait the element formulas of METHOD.md §3 are written against.
//!
//! The bending term needs the Hessian of the per-edge quantity s = θ·(2A/ℓ) (dihedral angle
//! times triangle height). Its gradient is written by hand (see `element.rs`); evaluating that
//! hand-written gradient with `Dual<12>` numbers yields the exact 12×12 Hessian in one pass, at
//! a fraction of the cost of second-order dual numbers.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Scalars the element formulas can be evaluated with: plain `f64`, or [`Dual`] numbers that
/// also carry derivatives along `N` seed directions.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Mul<f64, Output = Self>
{
    /// A constant (zero derivatives).
    fn constant(value: f64) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Four-quadrant arctangent of `self / x`.
    fn atan2(self, x: Self) -> Self;
    /// Sine and cosine.
    fn sin_cos(self) -> (Self, Self);
}

impl Real for f64 {
    #[inline]
    fn constant(value: f64) -> Self {
        value
    }
    #[inline]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline]
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
}

/// A value and its derivatives along `N` directions (first-order forward mode).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const N: usize> {
    /// The value.
    pub re: f64,
    /// Derivatives along each seed direction.
    pub eps: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// The `i`-th independent variable with value `re`.
    #[inline]
    pub fn variable(re: f64, i: usize) -> Self {
        let mut eps = [0.0; N];
        eps[i] = 1.0;
        Dual { re, eps }
    }

    /// Applies a scalar function with value `f` and derivative `df` at `self.re`.
    #[inline]
    fn chain(self, f: f64, df: f64) -> Self {
        let mut eps = self.eps;
        for e in &mut eps {
            *e *= df;
        }
        Dual { re: f, eps }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline]
    fn add(mut self, rhs: Self) -> Self {
        self.re += rhs.re;
        for (a, b) in self.eps.iter_mut().zip(rhs.eps.iter()) {
            *a += b;
        }
        self
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline]
    fn sub(mut self, rhs: Self) -> Self {
        self.re -= rhs.re;
        for (a, b) in self.eps.iter_mut().zip(rhs.eps.iter()) {
            *a -= b;
        }
        self
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline]
    fn mul(self, rhs: Self) -> Self {
        let mut eps = [0.0; N];
        for (i, e) in eps.iter_mut().enumerate() {
            *e = self.eps[i] * rhs.re + self.re * rhs.eps[i];
        }
        Dual {
            re: self.re * rhs.re,
            eps,
        }
    }
}

impl<const N: usize> Mul<f64> for Dual<N> {
    type Output = Self;
    #[inline]
    fn mul(mut self, rhs: f64) -> Self {
        self.re *= rhs;
        for e in &mut self.eps {
            *e *= rhs;
        }
        self
    }
}

impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline]
    fn div(self, rhs: Self) -> Self {
        let inv = 1.0 / rhs.re;
        let re = self.re * inv;
        let mut eps = [0.0; N];
        for (i, e) in eps.iter_mut().enumerate() {
            *e = (self.eps[i] - re * rhs.eps[i]) * inv;
        }
        Dual { re, eps }
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self * -1.0
    }
}

impl<const N: usize> Real for Dual<N> {
    #[inline]
    fn constant(value: f64) -> Self {
        Dual {
            re: value,
            eps: [0.0; N],
        }
    }
    #[inline]
    fn sqrt(self) -> Self {
        let r = self.re.sqrt();
        self.chain(r, 0.5 / r)
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy − y dx) / (x² + y²)
        let y = self;
        let inv = 1.0 / (x.re * x.re + y.re * y.re);
        let mut eps = [0.0; N];
        for (i, e) in eps.iter_mut().enumerate() {
            *e = (x.re * y.eps[i] - y.re * x.eps[i]) * inv;
        }
        Dual {
            re: y.re.atan2(x.re),
            eps,
        }
    }
}

/// A 3-vector of [`Real`] scalars (the element formulas need only these few operations).
pub type V3<T> = [T; 3];

/// `a − b`.
#[inline]
pub fn sub<T: Real>(a: &V3<T>, b: &V3<T>) -> V3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a · b`.
#[inline]
pub fn dot<T: Real>(a: &V3<T>, b: &V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a × b`.
#[inline]
pub fn cross<T: Real>(a: &V3<T>, b: &V3<T>) -> V3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `s · a`.
#[inline]
pub fn scale<T: Real>(a: &V3<T>, s: T) -> V3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dual_derivatives_match_calculus() {
        // f(x, y) = atan2(y, x) · sqrt(x² + y²) / (x·y) · sin x · cos y at (0.7, −1.3)
        let (x0, y0) = (0.7, -1.3);
        let f = |x: Dual<2>, y: Dual<2>| {
            y.atan2(x) * (x * x + y * y).sqrt() / (x * y) * x.sin_cos().0 * y.sin_cos().1
        };
        let d = f(Dual::variable(x0, 0), Dual::variable(y0, 1));
        let fr = |x: f64, y: f64| {
            y.atan2(x) * (x * x + y * y).sqrt() / (x * y) * x.sin_cos().0 * y.sin_cos().1
        };
        let h = 1e-6;
        let dx = (fr(x0 + h, y0) - fr(x0 - h, y0)) / (2.0 * h);
        let dy = (fr(x0, y0 + h) - fr(x0, y0 - h)) / (2.0 * h);
        assert!((d.re - fr(x0, y0)).abs() < 1e-14);
        assert!((d.eps[0] - dx).abs() < 1e-7, "{} vs {dx}", d.eps[0]);
        assert!((d.eps[1] - dy).abs() < 1e-7, "{} vs {dy}", d.eps[1]);
        let n = -Dual::<2>::variable(2.0, 0) - Dual::constant(1.0);
        assert_eq!(n.re, -3.0);
        assert_eq!(n.eps, [-1.0, 0.0]);
    }
}
