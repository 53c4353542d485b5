//! # tissue-ecs-model
//!
//! The data model of tissue-ecs: the tissue as bevy_ecs components and resources ([`tissue`]),
//! the growth law ([`growth`]), the model's parameters ([`params`]), the observables
//! ([`observe`]) and when they are taken ([`trigger`]), and the run directory they are written
//! to: the Parquet tables ([`output`]) and the typed `manifest.json` ([`manifest`]). The step
//! that moves the tissue is in `tissue-ecs-step`, analysis of its trajectories in
//! `tissue-ecs-analysis`.

pub mod growth;
pub mod manifest;
pub mod observe;
pub mod output;
pub mod params;
pub mod tissue;
pub mod trigger;
