//! The ECS systems of afem, one file per concern. Mounted as `afem::systems`.
//!
//! Order per increment (see [`crate::pipeline::Stage`]):
//! `apply_load → solve_equilibrium (Newton schedule, then damage rounds) → measure_response →
//! commit_state → log_history / log_rerun`.

pub mod assemble;
pub mod commit;
pub mod crack;
pub mod damage;
pub mod load;
pub mod measure;
pub mod output;
pub mod solve;
pub mod stress;
