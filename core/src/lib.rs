//! gonio-core: the numerics and file formats of gonio. No async, no I/O of its own: readers take
//! text, writers take `impl Write`, the caller opens files.

pub mod band;
pub mod component;
pub mod fit;
pub mod gate;
pub mod geom;
pub mod klems;
pub mod measure;
pub mod numbers;
pub mod pabopto;
pub mod peak;
pub mod qa;
pub mod scene;
pub mod ttree;
pub mod window;
pub mod xml;
