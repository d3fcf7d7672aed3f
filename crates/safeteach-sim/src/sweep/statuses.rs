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
        }
    }
}
