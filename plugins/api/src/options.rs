//! The plugin options string: `key=value` items separated by commas or whitespace, e.g.
//! `angle_deg=30, time_budget_ms=150`. Plugins parse it with [`Options`] and refuse keys they
//! do not know, so that a typo is an error instead of a silently ignored setting.

use std::fmt;

/// A malformed options string or an unusable value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OptionError(pub String);

impl fmt::Display for OptionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for OptionError {}

/// Parsed `key=value` options, in the order given.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Options {
    items: Vec<(String, String)>,
}

impl Options {
    /// Parses `text`, accepting only the keys in `known` (a repeated key keeps its last value).
    pub fn parse(text: &str, known: &[&str]) -> Result<Options, OptionError> {
        let mut items: Vec<(String, String)> = Vec::new();
        for item in text
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
        {
            let Some((key, value)) = item.split_once('=') else {
                return Err(OptionError(format!(
                    "option `{item}` is not of the form key=value"
                )));
            };
            if !known.contains(&key) {
                let list = if known.is_empty() {
                    "this plugin takes no options".to_string()
                } else {
                    format!("known options: {}", known.join(", "))
                };
                return Err(OptionError(format!("unknown option `{key}` ({list})")));
            }
            items.retain(|(k, _)| k != key);
            items.push((key.to_string(), value.to_string()));
        }
        Ok(Options { items })
    }

    /// The raw value of `key`, if given.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.items
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// A finite number, if given.
    pub fn f64(&self, key: &str) -> Result<Option<f64>, OptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(v) => match v.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(OptionError(format!(
                    "option {key}={v}: expected a finite number"
                ))),
            },
        }
    }

    /// A non-negative integer, if given.
    pub fn u64(&self, key: &str) -> Result<Option<u64>, OptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(v) => v.parse::<u64>().map(Some).map_err(|_| {
                OptionError(format!("option {key}={v}: expected a non-negative integer"))
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_commas_and_spaces_and_refuses_unknown_keys() {
        let o = Options::parse(" a=1, b=2.5  a=3", &["a", "b"]).unwrap();
        assert_eq!(o.u64("a").unwrap(), Some(3));
        assert_eq!(o.f64("b").unwrap(), Some(2.5));
        assert_eq!(o.f64("c").unwrap(), None);
        assert!(Options::parse("c=1", &["a"])
            .unwrap_err()
            .0
            .contains("unknown option `c`"));
        assert!(Options::parse("a", &["a"]).is_err());
        assert!(Options::parse("a=x", &["a"]).unwrap().f64("a").is_err());
        assert!(Options::parse("a=nan", &["a"]).unwrap().f64("a").is_err());
        assert!(Options::parse("a=-1", &["a"]).unwrap().u64("a").is_err());
    }
}
