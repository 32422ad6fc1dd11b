//! gonio: the command-line entry to gonio. One subcommand per task (`cli`): QA of any BSDF file,
//! fits of pab-opto scans, Klems and tensor-tree files, through-peak analysis, plots, scene
//! profiles; the scan service (`serve`), its standalone workers (`worker`), tokens, keys and
//! offline verification of certificates; a client of a running service (`scan`); and, with the
//! `sim` feature (on by default), `demo` (the whole chain on the simulated lab) and `bench`
//! (gonio-bench's harness, beside Radiance).

pub mod cli;
