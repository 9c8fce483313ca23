//! coop core: everything about the control problem, nothing about threads or sockets.
//!
//! The data path is the layout: a plant ([`models`]) is integrated ([`integration`]) under
//! the control of a pure step function ([`controllers`]) that sees its neighbours through
//! [`sample::Sample`]s on the communication digraph ([`graph`]); samples travel as
//! [`wire`] messages. [`scenario`] describes an experiment and [`sim`] runs it in virtual time.

pub mod controllers;
pub mod disturbance;
pub mod graph;
pub mod integration;
pub mod linalg;
pub mod math;
pub mod metrics;
pub mod models;
pub mod network_report;
pub mod nn;
pub mod node;
pub mod sample;
pub mod scenario;
pub mod seed;
pub mod sim;
pub mod telemetry;
pub mod topology;
pub mod wire;
