//! Number and duration formatting of the G-code text: fixed decimals with trailing zeros
//! trimmed (as slicers write), never `-0`, and durations as slicers print them.

/// `value` with at most `decimals` decimals, trailing zeros and point removed, `-0` as `0`.
pub fn num(value: f64, decimals: usize) -> String {
    let mut text = String::new();
    push_num(&mut text, value, decimals);
    text
}

/// [`num`] appended to `out` without an intermediate allocation (the writer's hot path).
pub fn push_num(out: &mut String, value: f64, decimals: usize) {
    use std::fmt::Write as _;
    let start = out.len();
    let _ = write!(out, "{value:.decimals$}");
    if out[start..].contains('.') {
        let kept = out[start..]
            .trim_end_matches('0')
            .trim_end_matches('.')
            .len();
        out.truncate(start + kept);
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

/// A duration as PrusaSlicer writes it: `1d 2h 3m 4s`, leading zero units left out.
pub fn duration(seconds: f64) -> String {
    let total = seconds.max(0.0).round() as u64;
    let (d, h, m, s) = (
        total / 86_400,
        (total / 3600) % 24,
        (total / 60) % 60,
        total % 60,
    );
    let mut parts = Vec::new();
    if d > 0 {
        parts.push(format!("{d}d"));
    }
    if d > 0 || h > 0 {
        parts.push(format!("{h}h"));
    }
    if d > 0 || h > 0 || m > 0 {
        parts.push(format!("{m}m"));
    }
    parts.push(format!("{s}s"));
    parts.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_trimmed_and_never_negative_zero() {
        assert_eq!(num(12.5, 3), "12.5");
        assert_eq!(num(190.0, 1), "190");
        assert_eq!(num(0.013_304_2, 5), "0.0133");
        assert_eq!(num(-0.000_001, 5), "0");
        assert_eq!(num(-1.25, 3), "-1.25");
        assert_eq!(num(900.4, 0), "900");
        assert_eq!(num(100.0, 0), "100");
    }

    #[test]
    fn durations_read_like_a_slicer() {
        assert_eq!(duration(59.6), "1m 0s");
        assert_eq!(duration(3723.0), "1h 2m 3s");
        assert_eq!(duration(4.0), "4s");
        assert_eq!(duration(90_061.0), "1d 1h 1m 1s");
    }
}
