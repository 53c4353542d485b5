//! Analysis of cell trajectories (`docs/model.md` section 6). The functions here work on plain
//! arrays so that in-run probes and `tissue-ecs analyze` on Parquet frames share one code path.

pub mod config;
pub mod contacts;
pub mod distributions;
pub mod msd;
pub mod pipeline;
pub mod rosettes;
pub mod run;
pub mod tissue;
pub mod voronoi;
