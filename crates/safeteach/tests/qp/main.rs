//! Tests of the projection QP (`safeteach::qp`) by independent routes: the interior-point
//! solver Clarabel, the KKT conditions evaluated from the original data, instances with a
//! known solution, invariance under row scaling, and fuzzing.
//!
//! | file | what |
//! |---|---|
//! | `oracle.rs` | Clarabel, the KKT residuals, certificates and the random instances |
//! | `random.rs` | 10 000 random feasible instances against Clarabel |
//! | `degenerate.rs` | duplicate, parallel, zero and vertex rows, extreme norms, equalities, infeasibility, warm starts |
//! | `fuzz.rs` | invalid input, the iteration bound, and property tests on wild values |
//! | `priority.rs` | the two priority levels (`solve_prioritized`): 10 000 random stacks against Clarabel (relaxed levels as its linear programme, then the projection), edge cases |

mod degenerate;
mod fuzz;
mod oracle;
mod priority;
mod random;
