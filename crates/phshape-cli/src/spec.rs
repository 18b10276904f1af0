//! Knot selections on the command line: `all`, `none`, or a 1-based list like `1,2,4` (the
//! paper's P124).

use std::str::FromStr;

/// Which knots' measurements to use.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum KnotSpec {
    /// Every knot.
    All,
    /// No knot.
    None,
    /// These knots, 1-based as in the paper.
    List(Vec<usize>),
}

impl FromStr for KnotSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "all" => Ok(Self::All),
            "none" | "" => Ok(Self::None),
            list => {
                let mut knots = Vec::new();
                for item in list.split(',') {
                    let item = item.trim();
                    let knot: usize = item.parse().map_err(|_| {
                        format!("'{item}' is not a knot number: use all, none or a 1-based list like 1,2,4")
                    })?;
                    if knot == 0 {
                        return Err("knots are numbered from 1 (the base)".into());
                    }
                    knots.push(knot);
                }
                knots.sort_unstable();
                knots.dedup();
                Ok(Self::List(knots))
            }
        }
    }
}

impl KnotSpec {
    /// Whether 0-based knot `k` is selected.
    pub fn contains(&self, k: usize) -> bool {
        match self {
            Self::All => true,
            Self::None => false,
            Self::List(list) => list.contains(&(k + 1)),
        }
    }

    /// The first listed knot past the last of `num_knots`, if any (1-based).
    pub fn out_of_range(&self, num_knots: usize) -> Option<usize> {
        match self {
            Self::List(list) => list.iter().copied().find(|&k| k > num_knots),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_forms() {
        assert_eq!("all".parse(), Ok(KnotSpec::All));
        assert_eq!("none".parse(), Ok(KnotSpec::None));
        assert_eq!("4, 1,2".parse(), Ok(KnotSpec::List(vec![1, 2, 4])));
        assert!("0".parse::<KnotSpec>().is_err());
        assert!("1,x".parse::<KnotSpec>().unwrap_err().contains("'x'"));
        let spec: KnotSpec = "1,5".parse().unwrap();
        assert!(spec.contains(0) && !spec.contains(1));
        assert_eq!(spec.out_of_range(4), Some(5));
    }
}
