//! The statuses a run went through, as the sweep records them (`runs.csv`, `sweep.json`): a bit
//! set in which bit `i` stands for [`StepStatus::ALL`]`[i]`.

use safeteach::StepStatus;

/// Bits of the statuses that are not faults: `StepStatus::ALL[0]` (nominal) and `[1]` (constrained).
pub(crate) const NON_FAULT_BITS: u32 = 0b11;

/// The bit of a status in [`crate::sweep::RunRowCore::statuses`].
pub(crate) fn status_bit(s: StepStatus) -> u32 {
    StepStatus::ALL
        .iter()
        .position(|x| *x == s)
        .map_or(0, |i| 1 << i)
}

/// `|`-separated names of the statuses in a bit set of [`crate::sweep::RunRowCore::statuses`].
pub fn status_names(bits: u32) -> String {
    StepStatus::ALL
        .iter()
        .enumerate()
        .filter(|(i, _)| bits & (1 << i) != 0)
        .map(|(_, s)| s.as_str())
        .collect::<Vec<_>>()
        .join("|")
}

/// The bit set of `|`-separated status names ([`status_names`] read back); `None` for an
/// unknown name.
pub(crate) fn status_bits(names: &str) -> Option<u32> {
    if names.is_empty() {
        return Some(0);
    }
    names.split('|').try_fold(0, |bits, name| {
        StepStatus::ALL
            .iter()
            .position(|s| s.as_str() == name)
            .map(|i| bits | 1 << i)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_status_has_its_own_bit_and_only_faults_lie_outside_the_non_fault_bits() {
        let mut seen = 0;
        for s in StepStatus::ALL {
            let b = status_bit(s);
            assert_eq!(b.count_ones(), 1, "{}", s.as_str());
            assert_eq!(seen & b, 0, "{} shares a bit", s.as_str());
            seen |= b;
            assert_eq!(
                b & NON_FAULT_BITS == 0,
                matches!(s, StepStatus::Fault(_)),
                "{}",
                s.as_str()
            );
            assert_eq!(status_names(b), s.as_str());
            assert_eq!(status_bits(s.as_str()), Some(b));
        }
    }

    #[test]
    fn status_names_read_back() {
        let all = (1u32 << StepStatus::ALL.len()) - 1;
        for bits in [0, 0b11, 0b101, all] {
            assert_eq!(status_bits(&status_names(bits)), Some(bits));
        }
        assert_eq!(status_bits("nominal|bogus"), None);
    }
}
